"""Reproduce Table 3 of the paper and map F and R over the 36-case grid of issue 2.

    python experiments/table3.py
writes experiments/out/table3.json (railjax beside the paper, ADAMS and He & McPhee, and the grid) and
experiments/out/grid36.png (F and R against speed for six radii).
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import railjax
from railjax._io import atomic_write, save_figure

OUT = Path(__file__).parent / "out"
RADII = np.linspace(150.0, 1000.0, 6)
SPEEDS = np.linspace(5.0, 25.0, 6)


def main():
    params = railjax.Params()
    ref = railjax.solve(params, radius=280.0, speed=13.0)
    grid = railjax.solve(params, radius=RADII[:, None], speed=SPEEDS[None, :])
    result = {
        "table3": {"railjax": {"derailment_force": float(ref.derailment_force), "creep_force": float(ref.creep_force),
                               "iterations": int(ref.iterations), "converged": bool(ref.converged)},
                   "paper": {"derailment_force": 35.1e3, "creep_force": 12.8e3},
                   "ADAMS": {"derailment_force": 33.5e3, "creep_force": 13.6e3},
                   "He & McPhee": {"derailment_force": 34.2e3}},
        "grid": {"radius [m]": RADII.tolist(), "speed [m/s]": SPEEDS.tolist(),
                 "derailment_force [N]": np.asarray(grid.derailment_force).round(1).tolist(),
                 "creep_force [N]": np.asarray(grid.creep_force).round(1).tolist(),
                 "converged": int(np.sum(grid.converged)), "cases": int(grid.converged.size),
                 "iterations max": int(np.max(grid.iterations))},
    }
    OUT.mkdir(exist_ok=True)
    atomic_write(OUT / "table3.json", json.dumps(result, indent=2) + "\n")

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharex=True)
    for i, radius in enumerate(RADII):
        color = plt.cm.viridis(i / (len(RADII) - 1))
        axes[0].plot(SPEEDS, grid.derailment_force[i] / 1e3, "o-", color=color, label=f"{radius:.0f} m")
        axes[1].plot(SPEEDS, grid.creep_force[i] / 1e3, "o-", color=color)
    axes[0].plot(13, 35.1, "k*", ms=11, label="Table 3 (paper)")
    axes[1].plot(13, 12.8, "k*", ms=11)
    axes[0].set(xlabel="speed V [m/s]", ylabel="derailment force F [kN]", title="Safety: F = max |F1i| (Eq. 12)")
    axes[1].set(xlabel="speed V [m/s]", ylabel="creep force R [kN]", title="Comfort/wear: R (Eq. 20)")
    axes[0].legend(title="radius Rc", fontsize=7, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, OUT / "grid36.png", dpi=100)
    print(json.dumps(result["table3"], indent=2))
    print(f"grid: {result['grid']['converged']}/{result['grid']['cases']} converged")


if __name__ == "__main__":
    main()
