"""Chunked sweeps: throughput and peak memory of `railjax.sweep` on one CPU device, on two (sharded), and on a Dask
LocalCluster of two worker processes, over the same grid (radius 150–1500 m × speed 1–25 m/s × friction
0.15–0.45), with the numbers of every run compared to the one-device run.

    python benchmarks/sweep.py                      # 10^7 cases (tens of minutes on 2 cores)
    python benchmarks/sweep.py --cases 1e6 --runs one,two

Each configuration runs in its own process (the device count is fixed when JAX starts): peak RSS is that of the
process (and of the Dask workers). Memory is bounded by the chunk size, not the sweep: each configuration also
runs a sweep a tenth the size, and the record shows both peaks next to the bytes of the kept outputs. The
`chunks` run measures throughput against the chunk size (to choose railjax's default). Writes
benchmarks/results/sweep-<cases>.json.
"""

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from railjax._io import atomic_write

RUNS = {
    "one": "one CPU device",
    "two": "two CPU devices (--xla_force_host_platform_device_count=2), sharded by railjax",
    "dask": "Dask LocalCluster, 2 worker processes × 1 thread, one CPU device each",
    "chunks": "one CPU device, throughput against chunk size (the same 2^17-case grid)",
}
CHUNK_SIZES = [2**k for k in range(8, 17, 2)]
OUTPUTS = ("nadal_ratio", "creep_force", "converged")


def grid(cases: int) -> dict:
    """Radius × speed × friction axes with at least `cases` points, proportions 5 : 4 : 4."""
    k = (cases / 80) ** (1 / 3)
    return dict(radius=np.linspace(150.0, 1500.0, max(2, math.ceil(5 * k))),
                speed=np.linspace(1.0, 25.0, max(2, math.ceil(4 * k))),
                friction=np.linspace(0.15, 0.45, max(2, math.ceil(4 * k))))


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def chunk_scan() -> dict:
    """Cases per second for each chunk size, after a compiling sweep of one chunk."""
    import railjax

    axes, out = grid(2**17), {}
    for chunk in CHUNK_SIZES:
        railjax.sweep(**grid(chunk), chunk_size=chunk, outputs="nadal_ratio")
        t = time.perf_counter()
        result = railjax.sweep(**axes, chunk_size=chunk, outputs="nadal_ratio")
        out[chunk] = int(np.prod(result.shape)) / (time.perf_counter() - t)
        print(f"chunk {chunk:>6}: {out[chunk]:9,.0f} cases/s", file=sys.stderr, flush=True)
    return dict(run="chunks", description=RUNS["chunks"], cases_per_s_by_chunk_size=out)


def child(run: str, cases: int, chunk_size: int, save: str) -> dict:
    """One configuration, in this process."""
    import jax

    import railjax

    if run == "chunks":
        return chunk_scan()

    client = cluster = None
    if run == "dask":
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=40)
        client = Client(cluster)
    record = dict(run=run, description=RUNS[run], devices=jax.local_device_count(), chunk_size=chunk_size)
    t = time.perf_counter()
    # One sweep of at least a chunk (on each worker) compiles the one program that every later chunk reuses.
    railjax.sweep(**grid(chunk_size * (2 if client else 1)), chunk_size=chunk_size, outputs=OUTPUTS, client=client)
    record["first_call_s"] = time.perf_counter() - t
    for label, n in (("small", max(cases // 10, chunk_size)), ("full", max(cases, chunk_size))):
        axes = grid(n)
        t = time.perf_counter()
        result = railjax.sweep(**axes, chunk_size=chunk_size, outputs=OUTPUTS, client=client)
        wall = time.perf_counter() - t
        total = int(np.prod(result.shape))
        kept = sum(getattr(result.solution, name).nbytes for name in OUTPUTS)
        record[label] = dict(cases=total, wall_s=wall, cases_per_s=total / wall, output_mb=kept / 2**20,
                             peak_rss_mb=peak_rss_mb(),
                             converged=float(np.mean(result.solution.converged)))
        if client is not None:
            workers = client.run(peak_rss_mb)
            record[label]["worker_peak_rss_mb"] = sorted(workers.values())
    np.save(save, result.solution.nadal_ratio)
    if client is not None:
        client.close()
        cluster.close()
    return record


def machine() -> dict:
    import jax

    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else ""
    return dict(cpu=cpu, cores=os.cpu_count(), python=platform.python_version(), jax=jax.__version__,
                platform=platform.platform(), dtype="float64",
                load_average=os.getloadavg(), note="the 2 cores were shared with other jobs: timings are noisy")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=float, default=1e7)
    parser.add_argument("--chunk-size", type=int, default=None, help="default: railjax's")
    parser.add_argument("--runs", default="one,two,dask,chunks", help=f"comma list of {', '.join(RUNS)}")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--save", help=argparse.SUPPRESS)
    args = parser.parse_args()
    cases = int(args.cases)
    if args.chunk_size is None:
        from railjax._batching import DEFAULT_CHUNK_SIZE

        args.chunk_size = DEFAULT_CHUNK_SIZE
    if args.child:
        print(json.dumps(child(args.child, cases, args.chunk_size, args.save)))
        return
    records, reference = [], None
    with tempfile.TemporaryDirectory() as tmp:
        for run in args.runs.split(","):
            env = dict(os.environ, JAX_PLATFORMS="cpu")
            if run == "two":
                env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
            save = os.path.join(tmp, f"{run}.npy")
            out = subprocess.run([sys.executable, __file__, "--child", run, "--cases", str(cases), "--chunk-size",
                                  str(args.chunk_size), "--save", save], env=env, check=True, stdout=subprocess.PIPE,
                                 text=True)
            record = json.loads(out.stdout.strip().splitlines()[-1])
            records.append(record)
            if run == "chunks":
                continue
            ratio = np.load(save)
            if reference is None:
                reference = ratio
            record["max_abs_diff_nadal_ratio_vs_first_run"] = float(np.nanmax(np.abs(ratio - reference)))
            record["bitwise_equal_to_first_run"] = bool(np.array_equal(ratio, reference, equal_nan=True))
            full = record["full"]
            print(f"{run:>4}: {full['cases']:>10,} cases in {full['wall_s']:7.1f} s = {full['cases_per_s']:9,.0f}/s; "
                  f"peak RSS {record['small']['peak_rss_mb']:.0f} MB at {record['small']['cases']:,} cases, "
                  f"{full['peak_rss_mb']:.0f} MB at {full['cases']:,} (outputs {full['output_mb']:.0f} MB); "
                  f"first call {record['first_call_s']:.1f} s; max |ΔF/N| vs the first run "
                  f"{record['max_abs_diff_nadal_ratio_vs_first_run']:.1e}", flush=True)
    results = Path(__file__).parent / "results"
    results.mkdir(exist_ok=True)
    path = results / f"sweep-{cases:.0e}.json".replace("+", "")
    atomic_write(path, json.dumps(dict(benchmark="sweep", machine=machine(), runs=records), indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
