"""Monte Carlo throughput: the default tolerance study (default vehicle, default tolerance set, Table 3's operating
point 280 m / 13 m/s) on one CPU device and on two (the solve shards its chunks), every sample accounted for.

    python benchmarks/monte_carlo.py                         # 10^6 samples, one and two devices
    python benchmarks/monte_carlo.py --samples 1e5 --runs one

Each configuration runs in its own process (the device count is fixed when JAX starts) and first runs one chunk
to compile. Wall and CPU time are both recorded, with the load average: on a shared machine the wall time of a
loaded run says little, its CPU time more. Writes benchmarks/results/monte_carlo-<samples>.json.
"""

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

from railjax._io import atomic_write

RUNS = {"one": "one CPU device", "two": "two CPU devices (--xla_force_host_platform_device_count=2)"}


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def child(run: str, samples: int, chunk_size: int) -> dict:
    import jax

    import railjax

    t = time.perf_counter()
    railjax.monte_carlo(samples=chunk_size, chunk_size=chunk_size, seed=1)
    first = time.perf_counter() - t
    load0, t, c = os.getloadavg()[0], time.perf_counter(), cpu_s()
    result = railjax.monte_carlo(samples=samples, chunk_size=chunk_size, seed=0)
    wall, cpu = time.perf_counter() - t, cpu_s() - c
    assert int(result.converged) + int(result.failed) == samples
    return dict(run=run, description=RUNS[run], devices=jax.local_device_count(), samples=samples,
                chunk_size=chunk_size, first_call_s=first, wall_s=wall, cpu_s=cpu, samples_per_s=samples / wall,
                samples_per_cpu_s=samples / cpu, converged=int(result.converged), failed=int(result.failed),
                load_average_before=load0, load_average_after=os.getloadavg()[0],
                peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                p_unsafe=result.p_unsafe["estimate"].item(), nadal_ratio=result.as_dict()["nadal_ratio"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=float, default=1e6)
    parser.add_argument("--chunk-size", type=int, default=16384)
    parser.add_argument("--runs", default="one,two", help=f"comma list of {', '.join(RUNS)}")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    samples = int(args.samples)
    if args.child:
        print(json.dumps(child(args.child, samples, args.chunk_size)))
        return
    records = []
    for run in args.runs.split(","):
        env = dict(os.environ)
        if run == "two":
            env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
        out = subprocess.run([sys.executable, __file__, "--child", run, "--samples", str(samples), "--chunk-size",
                              str(args.chunk_size)], env=env, capture_output=True, text=True)
        if out.returncode != 0:
            lines = [ln for ln in out.stderr.splitlines() if ln.strip() and not ln.lstrip().startswith(("@", "***"))]
            error = (lines or [f"exit status {out.returncode}"])[-1].strip()
            records.append(dict(run=run, description=RUNS[run], error=error))
            print(f"{run}: failed ({error})")
            continue
        records.append(json.loads(out.stdout.splitlines()[-1]))
        r = records[-1]
        print(f"{run}: {r['samples']} samples in {r['wall_s']:.1f} s wall ({r['samples_per_s']:,.0f}/s), "
              f"{r['cpu_s']:.1f} s CPU, {r['failed']} failed, load {r['load_average_before']:.1f}")
    path = Path(__file__).parent / "results" / f"monte_carlo-{samples:.0e}.json".replace("+0", "")
    path.parent.mkdir(exist_ok=True)
    atomic_write(path, json.dumps(dict(machine=platform.processor() or platform.machine(), cores=os.cpu_count(),
                                    records=records), indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
