"""Calibrate the two inputs the paper does not give and Table 3 pins down: friction μ and flange clearance c.

Every other default is taken from Table 2 or from a cited source (docs/model.md). μ and c are chosen on a grid
to minimise the larger of the relative errors of F and R against the paper's analytical model (Table 3:
F = 35.1 kN, R = 12.8 kN at V = 13 m/s, Rc = 280 m). The whole grid is one vmapped solve.

    python experiments/calibrate_table3.py
writes experiments/out/calibration.json and experiments/out/calibration.png.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import railjax
from railjax._io import atomic_write, save_figure

F_PAPER, R_PAPER = 35.1e3, 12.8e3
OUT = Path(__file__).parent / "out"


def main():
    friction = np.round(np.arange(0.18, 0.3001, 0.0025), 4)
    clearance = np.round(np.arange(0.004, 0.0100001, 0.000125), 6)
    mu, c = np.meshgrid(friction, clearance, indexing="ij")
    sol = railjax.solve(railjax.Params().replace(friction=mu, flange_clearance=c), radius=280.0, speed=13.0)
    error_F = np.asarray(sol.derailment_force) / F_PAPER - 1
    error_R = np.asarray(sol.creep_force) / R_PAPER - 1
    worst = np.where(np.asarray(sol.converged), np.maximum(abs(error_F), abs(error_R)), np.inf)
    i, j = np.unravel_index(np.argmin(worst), worst.shape)
    result = dict(
        friction=float(friction[i]), flange_clearance=float(clearance[j]),
        derailment_force=float(sol.derailment_force[i, j]), creep_force=float(sol.creep_force[i, j]),
        relative_error_F=float(error_F[i, j]), relative_error_R=float(error_R[i, j]),
        converged_cases=int(np.sum(sol.converged)), cases=int(worst.size),
        grid=dict(friction=[float(friction[0]), float(friction[-1]), len(friction)],
                  flange_clearance=[float(clearance[0]), float(clearance[-1]), len(clearance)]),
    )
    OUT.mkdir(exist_ok=True)
    atomic_write(OUT / "calibration.json", json.dumps(result, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(5.5, 4))
    m = ax.contourf(clearance * 1e3, friction, np.minimum(worst, 0.3) * 100, levels=np.arange(0, 31, 2.5))
    ax.contour(clearance * 1e3, friction, worst * 100, levels=[5], colors="w", linewidths=1.5)
    ax.plot(clearance[j] * 1e3, friction[i], "r*", ms=12, label="calibrated")
    fig.colorbar(m, label="max(|ΔF|, |ΔR|) vs Table 3 [%]")
    ax.set(xlabel="flange clearance c [mm]", ylabel="friction μ [-]", title="Calibration against Table 3 (white: 5 %)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    save_figure(fig, OUT / "calibration.png", dpi=100)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
