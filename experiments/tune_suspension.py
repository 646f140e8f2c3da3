"""Gradient tuning of the default vehicle's suspension against a dense grid and derivative-free search.

    python experiments/tune_suspension.py [--quick]

Part A tunes the primary longitudinal and lateral and the secondary lateral stiffness (primary_kx, primary_ky,
secondary_ky) of the default vehicle for four curves, objective = smooth max F/N + mean R/N, with
`railjax.tune` (Adam, implicit gradients), and compares it with
  - a dense grid over the same bounds (vmapped `railjax.solve`): the tuned objective must match the grid optimum
    within the grid's resolution;
  - Nelder–Mead (scipy) and random search on the same bounds: solves and wall time to reach the optimum.
Part C repeats the comparison with Nelder–Mead for 3, 6 and 9 design variables (stiffnesses and geometry).
Part B is the safety–comfort front over conicity and primary_kx (`railjax.trade_off`, vmapped over 16
weightings w ∈ [0, 0.25] of w · safety + (1 − w) · comfort; above 0.25 every design ends on the bounds), beside
the non-dominated points of a grid, nominal and robust (mean + 2 std over 16 tolerance samples of the default
tolerance set, common random numbers).

Writes experiments/out/tune_suspension.json and two figures: tune_cost.png (the objective over kx, ky with the
tuning path; the best objective against solves for the three methods) and tune_front.png. Timings are
wall times on this machine (shared: rerun on a quiet one); solves count every operating point (and sample) solved.
"""

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import optax
from scipy.optimize import minimize

import railjax
from railjax._io import atomic_write, save_figure

OUT = Path(__file__).parent / "out"
P = railjax.Params()
RADIUS = np.array([300.0, 500.0, 800.0, 1200.0])  # m
SPEED = np.array([13.0, 18.0, 22.0, 28.0])  # m/s, cant deficiency growing with the radius
NAMES = ("primary_kx", "primary_ky", "secondary_ky")
FACTORS = {"primary_kx": (0.3, 3.0), "primary_ky": (0.25, 4.0), "secondary_ky": (0.25, 4.0)}
DESIGN = {n: (lo * getattr(P, n), hi * getattr(P, n)) for n, (lo, hi) in FACTORS.items()}
OBJECTIVE = railjax.named_objective({"max_nadal_ratio": 1.0, "mean_creep_ratio": 1.0})
TARGET = 1e-4  # a method has "found" the optimum once within this of the grid optimum


def design_params(values):
    """Params with the design variables of `values` (..., 3) (SI) and a trailing axis for the curves."""
    return P.replace(**{n: values[..., j, None] for j, n in enumerate(NAMES)})


@jax.jit
def objective_of(values):
    """Objective and all-converged flag of a batch of designs (B, 3)."""
    solution = railjax.solve(design_params(values), RADIUS, SPEED)
    return jax.vmap(OBJECTIVE)(solution), jnp.all(solution.converged, axis=-1)


def from_unit(s):
    """Unit-cube coordinates to design values, log scale between the bounds (as `railjax.tune` does)."""
    lo = np.log([DESIGN[n][0] for n in NAMES])
    hi = np.log([DESIGN[n][1] for n in NAMES])
    return np.exp(lo + (hi - lo) * np.asarray(s))


def batched(values, chunk=4096):
    """The objective of many designs in fixed-size chunks (one compiled shape)."""
    out, ok = [], []
    for i in range(0, len(values), chunk):
        part = values[i:i + chunk]
        padded = np.concatenate([part, np.repeat(part[-1:], chunk - len(part), 0)])
        j, c = objective_of(jnp.asarray(padded))
        out.append(np.asarray(j)[:len(part)])
        ok.append(np.asarray(c)[:len(part)])
    return np.concatenate(out), np.concatenate(ok)


def part_a(quick):
    n = (15, 15, 3) if quick else (41, 41, 9)
    axes = [np.linspace(0, 1, k) for k in n]
    unit = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    t0 = time.perf_counter()
    batched(unit[:1])  # compile
    t1 = time.perf_counter()
    grid, ok = batched(from_unit(unit))
    t_grid = time.perf_counter() - t1
    compile_forward = t1 - t0
    grid = np.where(ok, grid, np.inf).reshape(n)
    best = np.unravel_index(np.argmin(grid), n)
    # Resolution: how much the objective changes from the grid optimum to its neighbours.
    offsets = np.concatenate([np.eye(3, dtype=int), -np.eye(3, dtype=int)])
    neighbours = [grid[tuple(np.clip(np.add(best, d), 0, np.subtract(n, 1)))] for d in offsets]
    resolution = float(np.max(np.abs(np.array(neighbours) - grid[best])))

    steps = 100 if quick else 200
    t0 = time.perf_counter()
    tuned = railjax.tune(P, design=DESIGN, objective=OBJECTIVE, radius=RADIUS, speed=SPEED,
                         optimizer=optax.adam(0.05), steps=steps)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    tuned = railjax.tune(P, design=DESIGN, objective=OBJECTIVE, radius=RADIUS, speed=SPEED,
                         optimizer=optax.adam(0.05), steps=steps)
    t_tune = time.perf_counter() - t0
    grid_min = float(grid[best])
    running = np.minimum.accumulate(np.where(tuned.converged == tuned.cases, tuned.history, np.inf))
    reached = np.flatnonzero(running <= grid_min + TARGET)
    tune_steps = int(reached[0]) + 1 if reached.size else None

    # Derivative-free baselines on the unit cube (same log scaling), from the same start.
    s0 = np.array([np.log(getattr(P, nm) / DESIGN[nm][0]) / np.log(DESIGN[nm][1] / DESIGN[nm][0]) for nm in NAMES])
    single = jax.jit(lambda v: objective_of(v[None])[0][0])
    single(jnp.asarray(from_unit(s0)))
    trace = []

    def f(s):
        value = float(single(jnp.asarray(from_unit(np.clip(s, 0, 1)))))
        trace.append(value)
        return value

    t0 = time.perf_counter()
    nm = minimize(f, s0, method="Nelder-Mead", bounds=[(0, 1)] * 3,
                  options=dict(xatol=1e-6, fatol=1e-9, maxfev=2000))
    t_nm = time.perf_counter() - t0
    nm_best = np.minimum.accumulate(trace)
    nm_reached = np.flatnonzero(nm_best <= grid_min + TARGET)

    rng = np.random.default_rng(0)
    draws = 4096 * (4 if quick else 16)
    t0 = time.perf_counter()
    random_values, random_ok = batched(from_unit(rng.uniform(size=(draws, 3))))
    t_random = time.perf_counter() - t0
    random_best = np.minimum.accumulate(np.where(random_ok, random_values, np.inf))
    random_reached = np.flatnonzero(random_best <= grid_min + TARGET)

    cases = RADIUS.size
    result = {
        "design": {nm: list(DESIGN[nm]) for nm in NAMES}, "radius": RADIUS.tolist(), "speed": SPEED.tolist(),
        "objective": "smooth max F/N (T = 0.01) + mean R/N over the curves",
        "grid": {"points": list(n), "solves": int(grid.size * cases), "wall_s": t_grid,
                 "compile_s": compile_forward, "optimum": grid_min, "resolution": resolution,
                 "at": {nm: float(from_unit(unit.reshape(*n, 3)[best])[j]) for j, nm in enumerate(NAMES)}},
        "tune": {"steps": steps, "loss": float(tuned.loss), "start": float(tuned.history[0]),
                 "best_step": int(tuned.best_step), "minus_grid_optimum": float(tuned.loss) - grid_min,
                 "steps_to_grid_optimum": tune_steps,
                 "solves_to_grid_optimum": None if tune_steps is None else tune_steps * cases,
                 "solves": (steps + 1) * cases, "wall_s": t_tune, "first_call_wall_s": t_first,
                 "at": {nm: float(np.asarray(getattr(tuned.params, nm))) for nm in NAMES}},
        "nelder_mead": {"evaluations": int(nm.nfev), "solves": int(nm.nfev * cases), "loss": float(nm.fun),
                        "minus_grid_optimum": float(nm.fun) - grid_min, "wall_s": t_nm,
                        "solves_to_grid_optimum": int(nm_reached[0] + 1) * cases if nm_reached.size else None},
        "random_search": {"draws": draws, "solves": draws * cases, "loss": float(random_best[-1]),
                          "minus_grid_optimum": float(random_best[-1]) - grid_min, "wall_s": t_random,
                          "solves_to_grid_optimum": int(random_reached[0] + 1) * cases if random_reached.size
                          else None},
    }

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=100)
    k_sec = best[2]
    kx = from_unit(np.c_[axes[0], np.zeros(n[0]), np.zeros(n[0])])[:, 0] / P.primary_kx
    ky = from_unit(np.c_[np.zeros(n[1]), axes[1], np.zeros(n[1])])[:, 1] / P.primary_ky
    levels = np.quantile(grid[np.isfinite(grid)], np.linspace(0, 1, 15))
    cs = ax.contourf(kx, ky, grid[:, :, k_sec].T, levels=np.unique(levels), cmap="viridis")
    fig.colorbar(cs, ax=ax, label="objective")
    ax.plot(tuned.path[:, 0] / P.primary_kx, tuned.path[:, 1] / P.primary_ky, "w.-", ms=2, lw=0.8,
            label="Adam path")
    ax.plot(1, 1, "r^", label="default vehicle")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xticks([0.3, 0.5, 1, 2, 3])
    ax.set_yticks([0.25, 0.5, 1, 2, 4])
    ax.set_xlabel("primary_kx / default")
    ax.set_ylabel("primary_ky / default")
    ax.set_title("objective (it does not depend on secondary_ky)", fontsize=8)
    ax.legend(fontsize=7)
    bx.plot(np.arange(1, running.size + 1) * cases, running - grid_min, label="railjax.tune (Adam)")
    bx.plot(np.arange(1, nm_best.size + 1) * cases, nm_best - grid_min, label="Nelder–Mead")
    bx.plot(np.arange(1, random_best.size + 1) * cases, random_best - grid_min, label="random search")
    bx.axhline(TARGET, color="0.5", lw=0.8, ls=":")
    bx.set_xscale("log")
    bx.set_yscale("symlog", linthresh=1e-6)
    bx.set_ylim(0, None)
    bx.set_xlabel("solves")
    bx.set_ylabel("best objective − grid optimum")
    bx.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, OUT / "tune_cost.png", dpi=100)
    plt.close(fig)
    return result


def front(quick, tolerances):
    weights = np.linspace(0.0, 0.25, 16)  # R/N varies 4× less than F/N over the design space
    design = {"primary_kx": DESIGN["primary_kx"], "conicity": (0.06, 0.3)}
    safety, comfort = (railjax.Criterion("nadal_ratio", "max", k=2.0 if tolerances else 0.0),
                       railjax.Criterion("creep_ratio", "mean", k=2.0 if tolerances else 0.0))
    t0 = time.perf_counter()
    result = railjax.trade_off(P, design=design, weights=weights, safety=safety, comfort=comfort, radius=RADIUS,
                               speed=SPEED, optimizer=optax.adam(0.05), steps=60 if quick else 150,
                               tolerances=tolerances, samples=16)
    return result, time.perf_counter() - t0


def grid_front(quick):
    """Safety and comfort (nominal) on a grid over (primary_kx, conicity), inf where some curve did not converge."""
    kx = np.geomspace(*DESIGN["primary_kx"], 21 if quick else 41)
    conicity = np.linspace(0.06, 0.3, 25 if quick else 61)
    solution = railjax.solve(P.replace(primary_kx=kx[:, None, None], conicity=conicity[None, :, None]), RADIUS,
                             SPEED)
    flat = jax.tree_util.tree_map(lambda a: a.reshape(-1, *a.shape[2:]), solution)
    ok = np.asarray(flat.converged).all(-1)
    s, c = (np.where(ok, np.asarray(jax.vmap(railjax.Criterion(q, r))(flat)), np.inf).reshape(kx.size, -1)
            for q, r in (("nadal_ratio", "max"), ("creep_ratio", "mean")))
    return s, c


def pareto_points(s, c):
    """Indices of the non-dominated points of finite (safety, comfort) pairs."""
    order = np.argsort(c)
    order = order[np.isfinite(s[order])]
    return order[s[order] < np.minimum.accumulate(np.r_[np.inf, s[order]])[:-1]]


def grid_optimum(values):
    """Minimum of a 2-d grid and the largest change from it to a neighbouring grid point (the resolution)."""
    best = np.unravel_index(np.argmin(values), values.shape)
    neighbours = [values[tuple(np.clip(np.add(best, d), 0, np.subtract(values.shape, 1)))]
                  for d in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    finite = [v for v in neighbours if np.isfinite(v)]
    return float(values[best]), float(np.max(np.abs(np.array(finite) - values[best])))


def part_b(quick):
    nominal, t_nominal = front(quick, None)
    robust, t_robust = front(quick, railjax.default_tolerances())
    grid_s, grid_c = grid_front(quick)
    s, c = grid_s.ravel(), grid_c.ravel()
    pareto = pareto_points(s, c)
    fig, ax = plt.subplots(figsize=(4.8, 3.6), dpi=100)
    ax.plot(c[np.isfinite(c)], s[np.isfinite(s)], ".", color="0.8", ms=2, label="grid designs (nominal)")
    ax.plot(c[pareto], s[pareto], "-", color="0.3", lw=1, label="grid front")
    for res, marker, label in ((nominal, "o", "trade_off, nominal"), (robust, "s", "trade_off, mean + 2 std")):
        ax.scatter(res.comfort, res.safety, c=res.weights, cmap="viridis", marker=marker, s=16, zorder=3,
                   label=label)
    ax.set_xlabel("comfort: mean R/N")
    ax.set_ylabel("safety: smooth max F/N")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, OUT / "tune_front.png", dpi=100)
    plt.close(fig)
    # Distance of the tuned nominal front from the grid front: for each tuned point, the grid front's safety
    # at the same comfort (interpolated) minus the tuned safety (> 0: the tuned design is better than the grid).
    gc, gs = c[pareto][np.argsort(c[pareto])], s[pareto][np.argsort(c[pareto])]
    inside = (nominal.comfort >= gc[0]) & (nominal.comfort <= gc[-1])
    gap = np.interp(nominal.comfort[inside], gc, gs) - nominal.safety[inside]
    # Each weighting's tuned objective against the optimum of the same objective over the grid.
    per_weight = []
    for w, loss in zip(nominal.weights, nominal.tuned.loss, strict=True):
        ok = np.isfinite(grid_s) & np.isfinite(grid_c)
        weighted = w * np.where(ok, grid_s, 0) + (1 - w) * np.where(ok, grid_c, 0)
        optimum, resolution = grid_optimum(np.where(ok, weighted, np.inf))
        per_weight.append({"weight": float(w), "tuned": float(loss), "grid": optimum, "resolution": resolution,
                           "tuned_minus_grid": float(loss) - optimum})
    return {
        "weights": nominal.weights.tolist(), "wall_s": t_nominal, "robust_wall_s": t_robust,
        "nominal": {"safety": nominal.safety.tolist(), "comfort": nominal.comfort.tolist(),
                    "pareto": nominal.pareto.tolist(),
                    "conicity": np.asarray(nominal.tuned.params.conicity).tolist(),
                    "primary_kx": np.asarray(nominal.tuned.params.primary_kx).tolist()},
        "robust": {"safety": robust.safety.tolist(), "comfort": robust.comfort.tolist(),
                   "conicity": np.asarray(robust.tuned.params.conicity).tolist(),
                   "samples": 16, "tolerances": "railjax.default_tolerances()"},
        "grid_front_minus_tuned_safety": {"min": float(gap.min()), "max": float(gap.max())} if gap.size else None,
        "tuned_vs_grid_optimum": per_weight,
    }


SCALING = {  # design variables of Part C, in the order they are added, with their bounds (SI)
    "primary_kx": DESIGN["primary_kx"], "primary_ky": DESIGN["primary_ky"], "conicity": (0.06, 0.3),
    "half_wheelbase": (0.8, 1.4), "primary_half_spacing": (0.6, 1.0), "wheel_radius": (0.3, 0.5),
    "bogie_half_spacing": (6.0, 10.0), "secondary_half_spacing": (0.4, 0.9), "secondary_ky": DESIGN["secondary_ky"],
}


def part_c(quick):
    """Solves to reach the best objective found, gradient tuning against Nelder–Mead, for 3, 6 and 9 variables."""
    rows = []
    for d in (3, 6, 9):
        names = tuple(SCALING)[:d]
        lo = np.array([SCALING[n][0] for n in names])
        hi = np.array([SCALING[n][1] for n in names])
        log = hi / lo >= 10  # the scaling railjax.tune uses

        def values(u):
            u = np.clip(u, 0, 1)
            return np.where(log, lo ** (1 - u) * hi**u, lo + (hi - lo) * u)
        design = {n: SCALING[n] for n in names}
        t0 = time.perf_counter()
        tuned = railjax.tune(P, design=design, objective=OBJECTIVE, radius=RADIUS, speed=SPEED,
                             optimizer=optax.adam(0.05), steps=100 if quick else 300)
        t_tune = time.perf_counter() - t0

        @jax.jit
        def forward(values, names=names):
            solution = railjax.solve(P.replace(**{n: values[j] for j, n in enumerate(names)}), RADIUS, SPEED)
            return jnp.where(jnp.all(solution.converged), OBJECTIVE(solution), jnp.inf)

        trace = []

        def f(u):
            trace.append(float(forward(jnp.asarray(values(u)))))
            return trace[-1]

        x0 = np.array([float(getattr(P, n)) for n in names])
        u0 = np.where(log, np.log(x0 / lo) / np.log(hi / lo), (x0 - lo) / (hi - lo))
        t0 = time.perf_counter()
        minimize(f, u0, method="Nelder-Mead", bounds=[(0, 1)] * d,
                 options=dict(xatol=1e-8, fatol=1e-10, maxfev=4000 if quick else 20000))
        t_nm = time.perf_counter() - t0
        accepted = np.where(tuned.converged == tuned.cases, tuned.history, np.inf)
        target = min(accepted.min(), min(trace)) + TARGET
        hit_tune = np.flatnonzero(np.minimum.accumulate(accepted) <= target)
        hit_nm = np.flatnonzero(np.minimum.accumulate(trace) <= target)
        cases = RADIUS.size
        rows.append({"variables": list(names), "best_tune": float(accepted.min()), "best_nelder_mead": min(trace),
                     "solves_tune": int(hit_tune[0] + 1) * cases if hit_tune.size else None,
                     "solves_nelder_mead": int(hit_nm[0] + 1) * cases if hit_nm.size else None,
                     "evaluations_nelder_mead": len(trace), "wall_s_tune_incl_compile": t_tune,
                     "wall_s_nelder_mead_incl_compile": t_nm})
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarser grids and fewer steps (a smoke run)")
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    result = {"part_a": part_a(args.quick), "part_b": part_b(args.quick), "part_c": part_c(args.quick),
              "quick": args.quick, "device": str(jax.devices()[0])}
    atomic_write(OUT / "tune_suspension.json", json.dumps(result, indent=1) + "\n")
    a = result["part_a"]
    print(f"grid optimum {a['grid']['optimum']:.6f} (resolution {a['grid']['resolution']:.1e}); tuned "
          f"{a['tune']['loss']:.6f} ({a['tune']['minus_grid_optimum']:+.1e}); solves: grid {a['grid']['solves']}, "
          f"tune {a['tune']['solves_to_grid_optimum']}, Nelder–Mead {a['nelder_mead']['solves_to_grid_optimum']}, "
          f"random {a['random_search']['solves_to_grid_optimum']}")
    for row in result["part_c"]:
        print(f"{len(row['variables'])} variables: solves to the best objective (+{TARGET:g}): tune "
              f"{row['solves_tune']}, Nelder–Mead {row['solves_nelder_mead']} (best {row['best_tune']:.6f} vs "
              f"{row['best_nelder_mead']:.6f})")


if __name__ == "__main__":
    main()
