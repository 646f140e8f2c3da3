"""Tolerance study of the default vehicle: how the scatter of the default tolerance set spreads F, R and F/N at
Table 3's operating point (280 m, 13 m/s) and over a few curve radii, how often Nadal's limit is exceeded, and which
tolerances matter (Sobol indices and gradient × std).

    python experiments/tolerance_study.py                  # 10^6 samples at 280 m (about a minute or two)
    python experiments/tolerance_study.py --samples 1e5    # quicker

Writes experiments/out/tolerance_study.json, tolerance_study.png (the 280 m study with its Sobol indices) and
tolerance_study_radii.png.
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

import railjax
from railjax._io import atomic_write, save_figure

OUT = Path(__file__).parent / "out"
RADII = np.array([150.0, 200.0, 280.0, 400.0, 600.0])
SPEED = 13.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=float, default=1e6, help="samples at 280 m (default 1e6)")
    parser.add_argument("--radius-samples", type=float, default=2e5, help="samples per radius (default 2e5)")
    parser.add_argument("--sensitivity-samples", type=int, default=8192, help="Saltelli rows (default 8192)")
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    params, tolerances = railjax.Params(), railjax.default_tolerances()
    record = dict(tolerances={n: {k: v for k, v in vars(t).items() if v is not None} for n, t in tolerances.items()},
                  load_average_start=os.getloadavg()[0])

    t = time.perf_counter()
    table3 = railjax.monte_carlo(params, tolerances, int(args.samples), 280.0, SPEED, seed=0)
    record["table3"] = dict(table3.as_dict(), radius=280.0, speed=SPEED, wall_s=time.perf_counter() - t,
                            out_of_range=table3.out_of_range)
    nominal = railjax.solve(params, 280.0, SPEED)
    record["nominal"] = {k: float(getattr(nominal, k)) for k in ("derailment_force", "creep_force", "nadal_ratio",
                                                                  "nadal_limit")}
    t = time.perf_counter()
    sens = railjax.sensitivity(params, tolerances, args.sensitivity_samples, 280.0, SPEED, seed=0)
    record["sensitivity"] = dict(sens.as_dict(), wall_s=time.perf_counter() - t)
    railjax.plot_monte_carlo(table3, OUT / "tolerance_study.png", sens)

    t = time.perf_counter()
    radii = railjax.monte_carlo(params, tolerances, int(args.radius_samples), RADII, SPEED, seed=1)
    record["radii"] = dict(radii.as_dict(), wall_s=time.perf_counter() - t)
    record["load_average_end"] = os.getloadavg()[0]
    plot_radii(radii, OUT / "tolerance_study_radii.png")
    atomic_write(OUT / "tolerance_study.json", json.dumps(record, indent=2, allow_nan=False) + "\n")

    d = record["table3"]
    print(f"280 m, 13 m/s: {d['samples']} samples in {d['wall_s']:.1f} s, {d['failed']} failed; F/N p50 "
          f"{d['nadal_ratio']['p50']:.3f}, p99 {d['nadal_ratio']['p99']:.3f}; P(F/N ≥ Nadal) = "
          f"{d['p_unsafe']['estimate']:.2e} [{d['p_unsafe']['low']:.2e}, {d['p_unsafe']['high']:.2e}]")
    for j in np.argsort(-np.nan_to_num(sens.total["derailment_force"]))[:4]:
        print(f"  {sens.names[j]:<18} S1(F) {sens.first_order['derailment_force'][j]:.3f}  "
              f"ST(F) {sens.total['derailment_force'][j]:.3f}  local(F) {sens.local['derailment_force'][j]:.0f} N")
    for r, p, lo, hi in zip(RADII, *(radii.p_unsafe[k] for k in ("estimate", "low", "high")), strict=True):
        print(f"  Rc = {r:>4.0f} m: P(F/N ≥ Nadal) = {p:.2e} [{lo:.2e}, {hi:.2e}]")


def plot_radii(result, path) -> None:
    """F percentiles and P(F/N ≥ Nadal) with their 95 % intervals against the curve radius."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.6), dpi=100)
    ax, bx = fig.subplots(1, 2)
    f = result.derailment_force
    ax.fill_between(RADII, f["p05"] / 1e3, f["p95"] / 1e3, alpha=0.3, label="p05–p95")
    ax.plot(RADII, f["p50"] / 1e3, "o-", label="median")
    ax.plot(RADII, f["p99"] / 1e3, "s--", label="p99")
    ax.set_xlabel("curve radius Rc (m)")
    ax.set_ylabel("derailment force F (kN)")
    ax.set_title(f"F at {SPEED:g} m/s, {result.samples} samples per radius", fontsize=10)
    ax.legend(fontsize=8)
    p = result.p_unsafe
    seen = p["estimate"] > 0
    floor = 0.3 * p["high"].min()  # where an interval reaching 0 ends on the log scale
    bx.vlines(RADII, np.maximum(p["low"], floor), p["high"], color="C0")
    bx.plot(RADII[seen], p["estimate"][seen], "o", color="C0", label="estimate (unsafe / converged)")
    bx.plot(RADII[~seen], p["high"][~seen], "v", color="C0", label="none seen: 95 % upper bound")
    bx.set_yscale("log")
    bx.legend(fontsize=8)
    bx.set_xlabel("curve radius Rc (m)")
    bx.set_ylabel("P(F/N ≥ Nadal limit)")
    bx.set_title("probability of exceeding Nadal's limit (95 % Wilson)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


if __name__ == "__main__":
    main()
