"""Throughput of `railjax.solve` against batch size, beside the alternatives, all on the same random cases.

    python benchmarks/throughput.py               # batches 10² … 10⁶ (a few minutes on 2 cores)
    python benchmarks/throughput.py --quick       # batches 10² … 10⁴, fewer reference cases (about a minute)
    python benchmarks/throughput.py --devices 2   # two CPU devices (railjax shards its batch over them)

The cases: the default vehicle with radius 150–1500 m, speed 1–25 m/s and friction 0.15–0.45, uniform (seed 0).
Measured, each in this one process:

- railjax float64 and float32 (`dtype="float32"`): cases per second (wall and per CPU-second) for each batch
  size, the first call's extra time (compilation), the process's peak RSS, the convergence rate and, for float32,
  its deviation from float64;
- a per-case `scipy.optimize.root` loop (MINPACK hybrd, finite-difference Jacobian) on the same residual, jitted
  and numpy-converted, from x = 0 — the way a user would do it without railjax;
- `optimistix.Newton` under `vmap` on the same scaled residual, from railjax's first starting point (the leading
  wheelset on the outer rail), with the same tolerances;
- the FLOPs per case (XLA's cost analysis of one Newton iteration times the mean iteration count) and the fraction
  of this machine's float64 matmul rate (a jitted 2048 × 2048 matmul, best of 5) that the solve reaches.

Timings on a shared machine are noisy: the record keeps the load average beside them. Writes
benchmarks/results/throughput-<devices>dev[-quick].json and redraws benchmarks/results/throughput.png from the
full records.
"""

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="batches up to 10⁴ and fewer reference cases")
    ap.add_argument("--devices", type=int, default=1, help="CPU devices for JAX (default 1)")
    args = ap.parse_args(argv)
    if args.devices < 1:
        ap.error("--devices must be at least 1")
    return args


ARGS = parse_args()
if ARGS.devices > 1:  # must precede the first import of jax
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={ARGS.devices}").strip()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402
import scipy.optimize  # noqa: E402

import railjax  # noqa: E402
from railjax._io import atomic_write, save_figure  # noqa: E402

P = railjax.Params()


def cases(n, seed=0):
    rng = np.random.default_rng(seed)
    return dict(radius=rng.uniform(150.0, 1500.0, n), speed=rng.uniform(1.0, 25.0, n),
                friction=rng.uniform(0.15, 0.45, n))


def subset(c, n):
    return {k: v[:n] for k, v in c.items()}


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports kB


def timed(fn, repeats):
    """First call (wall), then the best of `repeats` calls (wall and CPU seconds)."""
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t
    wall, cpu = np.inf, np.inf
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(fn())
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return out, first, wall, cpu


def railjax_run(c, dtype, repeats):
    def call():
        return railjax.solve(P.replace(friction=c["friction"]), radius=c["radius"], speed=c["speed"], dtype=dtype)

    sol, first, wall, cpu = timed(call, repeats)
    n = len(c["radius"])
    converged = np.asarray(sol.converged)
    return sol, dict(batch=n, first_call_s=first, wall_s=wall, cpu_s=cpu, cases_per_s=n / wall,
                     cases_per_cpu_s=n / cpu, compile_s=max(first - wall, 0.0), converged=float(converged.mean()),
                     mean_iterations=float(np.asarray(sol.iterations)[converged].mean()), peak_rss_mb=peak_rss_mb())


@jax.jit
def scaled_residual(z, params, radius, speed):
    """The residual in the solver's scaling (unknowns over their typical size, rows over W or W a)."""
    c, a = params.flange_clearance, params.half_wheelbase
    W = (params.car_body_mass / 4 + params.bogie_mass / 2 + params.wheelset_mass) * params.gravity
    x_scale = jnp.stack([c, c / a, c, c / a, c, c / a, c, c / a, W, W])
    r_scale = jnp.stack([W, W * a, W, W * a, W, W * a, W, W * a, W, W])
    return railjax.residual(z * x_scale, params, radius, speed) / r_scale, x_scale


def scipy_run(c, reference):
    """A Python loop of scipy.optimize.root over the cases, on the jitted public residual."""
    residual = jax.jit(railjax.residual)
    n = len(c["radius"])
    forces, ok = np.full(n, np.nan), np.zeros(n, bool)
    t = time.perf_counter()
    for i in range(n):
        p = P.replace(friction=float(c["friction"][i]))
        radius, speed = float(c["radius"][i]), float(c["speed"][i])
        out = scipy.optimize.root(lambda x: np.asarray(residual(x, p, radius, speed)), np.zeros(10), method="hybr")
        ok[i] = out.success
        forces[i] = np.max(np.abs(out.x[8:]))
    wall = time.perf_counter() - t
    agree = ok & (np.abs(forces - reference[:n]) <= 1e-6 * np.maximum(reference[:n], 1.0))
    return dict(cases=n, wall_s=wall, cases_per_s=n / wall, success=float(ok.mean()),
                agree_with_railjax=float(agree.mean()))


def optimistix_run(c, reference, repeats):
    """optimistix.Newton under vmap, from the leading-wheelset-on-the-outer-rail guess."""
    solver = optx.Newton(rtol=1e-10, atol=1e-10)

    @jax.jit
    def batch(friction, radius, speed):
        def one(friction, radius, speed):
            p = P.replace(friction=friction)
            y0 = p.half_gauge * p.wheel_radius / (p.conicity * radius)  # Eq. 2
            z0 = jnp.zeros(10).at[4].set((p.flange_clearance - y0) / p.flange_clearance).at[8].set(0.3)
            sol = optx.root_find(lambda z, _: scaled_residual(z, p, radius, speed)[0], solver, z0, throw=False,
                                 max_steps=100)
            x = sol.value * scaled_residual(z0, p, radius, speed)[1]
            return jnp.max(jnp.abs(x[8:])), sol.result == optx.RESULTS.successful

        return jax.vmap(one)(friction, radius, speed)

    (forces, ok), first, wall, cpu = timed(lambda: batch(c["friction"], c["radius"], c["speed"]), repeats)
    n = len(c["radius"])
    forces, ok = np.asarray(forces), np.asarray(ok)
    agree = ok & (np.abs(forces - reference[:n]) <= 1e-6 * np.maximum(reference[:n], 1.0))
    return dict(batch=n, first_call_s=first, wall_s=wall, cpu_s=cpu, cases_per_s=n / wall, cases_per_cpu_s=n / cpu,
                compile_s=max(first - wall, 0.0), converged=float(ok.mean()), agree_with_railjax=float(agree.mean()))


def matmul_peak(size=2048):
    """float64 FLOP/s of a jitted size × size matmul on this machine (all its cores), best of 5."""
    a = jnp.asarray(np.random.default_rng(0).normal(size=(size, size)))
    f = jax.jit(lambda a: a @ a)
    jax.block_until_ready(f(a))
    best = np.inf
    for _ in range(5):
        t = time.perf_counter()
        jax.block_until_ready(f(a))
        best = min(best, time.perf_counter() - t)
    return 2 * size**3 / best


def flops_per_iteration(c, n=2048):
    """XLA's FLOP count of railjax's batch-last Newton pass for n cases, divided by n. XLA counts a while loop's
    body once, so this is the FLOPs of one Newton iteration of one case (plus the starting point and scales). The
    pass is an internal of `railjax.solve` (its first stage, which solves every case of these benchmark cases):
    the solve's own program also holds the globalised solver's loop, which XLA would count once too."""
    from railjax import _solve

    c = subset(c, n)

    def newton_pass(f, r, v):
        return _solve._equilibrium(P.replace(friction=f), r, v, stages=("plain",), model="paper", method="newton",
                                   rtol=1e-10, atol=1e-10, max_steps=100)[0]

    fn = jax.jit(newton_pass)
    analysis = fn.lower(c["friction"], c["radius"], c["speed"]).compile().cost_analysis()
    analysis = analysis[0] if isinstance(analysis, list) else analysis
    return analysis["flops"] / n


def plot(path: Path):
    """Cases per second against batch size, from the full (not --quick) records present."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for record in sorted(RESULTS.glob("throughput-*dev.json")):
        r = json.loads(record.read_text())
        dev = r["machine"]["jax_devices"]
        for key, label, style in (("railjax_float64", "railjax float64", "o-"),
                                  ("railjax_float32", "railjax float32", "s--"),
                                  ("optimistix", "optimistix Newton (vmap)", "^-.")):
            rows = r[key]
            ax.loglog([row["batch"] for row in rows], [row["cases_per_s"] for row in rows], style,
                      label=f"{label}, {dev} device{'s' if dev > 1 else ''}")
        if dev == 1:
            ax.axhline(r["scipy_loop"]["cases_per_s"], color="grey", ls=":", label="scipy.optimize.root loop")
    ax.axhline(1e6, color="k", lw=0.8, alpha=0.4)
    ax.text(1.2e2, 1.15e6, "target 10⁶ cases/s", fontsize=8, alpha=0.6)
    ax.set_xlabel("batch size [cases]")
    ax.set_ylabel("cases per second (wall)")
    ax.set_title("railjax.solve throughput, 2 CPU cores", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def main():
    quick = ARGS.quick
    sizes = [10**k for k in range(2, 5 if quick else 7)]
    optimistix_sizes = [s for s in sizes if s <= (10**4 if quick else 10**5)]
    n_scipy = 30 if quick else 300
    c = cases(sizes[-1])
    started = time.time()

    rows64, rows32, accuracy = [], [], []
    for n in sizes:
        repeats = 1 if n >= 10**6 else 3
        sol64, row = railjax_run(subset(c, n), "float64", repeats)
        rows64.append(row)
        sol32, row = railjax_run(subset(c, n), "float32", repeats)
        rows32.append(row)
        W = 2 * float(np.asarray(sol64.wheel_load).ravel()[0])
        ok = np.asarray(sol64.converged) & np.asarray(sol32.converged)
        dF = np.abs(np.asarray(sol32.derailment_force, float) - np.asarray(sol64.derailment_force))[ok]
        dR = np.abs(np.asarray(sol32.creep_force, float) - np.asarray(sol64.creep_force))[ok]
        accuracy.append(dict(batch=n, max_abs_dF_over_W=float(dF.max() / W), max_abs_dR_over_W=float(dR.max() / W),
                             same_contact=float(np.mean(np.all(np.asarray(sol32.contact) == np.asarray(sol64.contact),
                                                               axis=-1)))))
        print(f"railjax {n:>8} cases: float64 {rows64[-1]['cases_per_s']:>10,.0f}/s  "
              f"float32 {rows32[-1]['cases_per_s']:>10,.0f}/s  (first call {rows64[-1]['first_call_s']:.1f} s)",
              flush=True)
    reference = np.asarray(sol64.derailment_force)

    scipy_row = scipy_run(subset(c, n_scipy), reference)
    print(f"scipy loop: {scipy_row['cases_per_s']:,.0f} cases/s, success {scipy_row['success']:.3f}", flush=True)
    optimistix_rows = []
    for n in optimistix_sizes:
        optimistix_rows.append(optimistix_run(subset(c, n), reference, 1 if n >= 10**5 else 3))
        print(f"optimistix {n:>8} cases: {optimistix_rows[-1]['cases_per_s']:>10,.0f}/s, converged "
              f"{optimistix_rows[-1]['converged']:.4f}", flush=True)

    peak = matmul_peak()
    per_iteration = flops_per_iteration(c)
    best64 = max(rows64, key=lambda r: r["cases_per_s"])
    flops_case = per_iteration * best64["mean_iterations"]
    common = max(s for s in optimistix_sizes)
    rj = next(r for r in rows64 if r["batch"] == common)
    om = optimistix_rows[-1]
    record = dict(
        description="railjax.solve throughput against batch size, with scipy and optimistix references on the same "
                    "cases (benchmarks/throughput.py doc)",
        machine=dict(platform=platform.platform(), processor=platform.processor() or platform.machine(),
                     cpu_count=os.cpu_count(), load_average_at_start=os.getloadavg(), jax_version=jax.__version__,
                     jax_devices=len(jax.devices()), jax_backend=jax.default_backend(), python=sys.version.split()[0]),
        cases="default vehicle; radius U(150, 1500) m, speed U(1, 25) m/s, friction U(0.15, 0.45); seed 0",
        quick=quick, dtype_default="float64",
        railjax_float64=rows64, railjax_float32=rows32, float32_vs_float64=accuracy,
        scipy_loop=scipy_row, optimistix=optimistix_rows,
        flops=dict(per_case_iteration=per_iteration, mean_iterations=best64["mean_iterations"], per_case=flops_case,
                   matmul_peak_flops_per_s=peak, achieved_flops_per_s=flops_case * best64["cases_per_s"],
                   fraction_of_matmul_peak=flops_case * best64["cases_per_s"] / peak),
        ratios=dict(railjax_over_scipy=best64["cases_per_s"] / scipy_row["cases_per_s"],
                    railjax_over_optimistix_at_batch=common,
                    railjax_over_optimistix=rj["cases_per_s"] / om["cases_per_s"],
                    float32_over_float64=max(r["cases_per_s"] for r in rows32) / best64["cases_per_s"]),
        load_average_at_end=os.getloadavg(), duration_s=time.time() - started,
    )
    RESULTS.mkdir(exist_ok=True)
    name = f"throughput-{len(jax.devices())}dev{'-quick' if quick else ''}.json"
    atomic_write(RESULTS / name, json.dumps(record, indent=1) + "\n")
    if not quick:
        plot(RESULTS / "throughput.png")
    r = record["ratios"]
    print(f"best float64 {best64['cases_per_s']:,.0f} cases/s (batch {best64['batch']}); "
          f"×{r['railjax_over_scipy']:.0f} scipy, ×{r['railjax_over_optimistix']:.1f} optimistix at {common}; "
          f"float32 ×{r['float32_over_float64']:.2f}; {flops_case:.0f} FLOP/case, "
          f"{100 * record['flops']['fraction_of_matmul_peak']:.2f} % of matmul peak; wrote {RESULTS / name}")


if __name__ == "__main__":
    main()
