"""The paper's model beside the consistent variant: F and R against speed and radius, global lateral balance,
Table 3 and convergence on a grid.

Run: python experiments/compare_models.py. Writes experiments/out/compare_models_{forces,balance}.png and
experiments/out/compare_models.json (the numbers quoted in docs/model.md, "The consistent model").
"""

import json
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import railjax  # noqa: E402
from railjax._io import atomic_write, save_figure  # noqa: E402

OUT = pathlib.Path(__file__).parent / "out"
MODELS = ("paper", "consistent")
STYLE = {"paper": dict(color="tab:blue", ls="--"), "consistent": dict(color="tab:red", ls="-")}
SPEEDS = np.linspace(5.0, 25.0, 41)  # m/s, at 280 m (Table 2)
RADII = np.geomspace(150.0, 1000.0, 41)  # m, at 13 m/s (Sect. 5.2)
GRID_RADII = np.array([150.0, 200.0, 280.0, 400.0, 600.0, 800.0, 1000.0, np.inf])
GRID_SPEEDS = np.linspace(5.0, 25.0, 9)


def curves(params, radius, speed):
    """Solution and force balance of both models along one sweep (one batched solve per model)."""
    out = {}
    for model in MODELS:
        sol = railjax.solve(params, radius, speed, model=model)
        if not np.all(sol.converged):
            raise RuntimeError(f"{model}: {int(np.sum(~sol.converged))} cases did not converge")
        out[model] = (sol, railjax.force_balance(sol, params, radius, speed))
    return out


def plot_forces(by_speed, by_radius, path):
    fig, axes = plt.subplots(2, 2, figsize=(8, 5.5), sharex="col")
    for col, (x, data, label) in enumerate(((SPEEDS, by_speed, "speed V (m/s), Rc = 280 m"),
                                            (RADII, by_radius, "curve radius Rc (m), V = 13 m/s"))):
        for model in MODELS:
            sol = data[model][0]
            axes[0, col].plot(x, np.asarray(sol.derailment_force) / 1e3, label=model, **STYLE[model])
            axes[1, col].plot(x, np.asarray(sol.creep_force) / 1e3, label=model, **STYLE[model])
        axes[1, col].set_xlabel(label)
    axes[0, 0].axvline(np.sqrt(railjax.Params().gravity * railjax.Params().cant * 280.0), color="0.6", lw=0.8)
    axes[0, 0].annotate("balance speed", (13.2, 0.02), xycoords=("data", "axes fraction"), fontsize=8, color="0.4")
    for col in range(2):
        axes[0, col].plot([13.0 if col == 0 else 280.0], [35.1], "ko", ms=4, label="Table 3 (paper)")
        axes[1, col].plot([13.0 if col == 0 else 280.0], [12.8], "ko", ms=4)
    axes[0, 0].set_ylabel("derailment force F (kN)")
    axes[1, 0].set_ylabel("creep force R (kN)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def plot_balance(by_speed, path):
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4), sharey=True)
    for ax, model in zip(axes, MODELS):
        bal = by_speed[model][1]
        for name, color in (("creep", "tab:green"), ("flange", "tab:purple"), ("gravity", "tab:brown")):
            ax.plot(SPEEDS, np.asarray(getattr(bal, name)) / 1e3, color=color, lw=1, label=name)
        wheel_rail = np.asarray(bal.creep) + np.asarray(bal.flange) + np.asarray(bal.gravity)
        ax.plot(SPEEDS, wheel_rail / 1e3, "k-", lw=2, label="sum of wheel–rail forces")
        ax.plot(SPEEDS, -np.asarray(bal.load) / 1e3, color="tab:orange", ls=":", lw=2.5, zorder=3,
                label="−(centrifugal load)")
        ax.set_title(f"{model} model", fontsize=10)
        ax.set_xlabel("speed V (m/s), Rc = 280 m")
    axes[0].set_ylabel("lateral force on one bogie's wheelsets (kN)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def grid_convergence(params):
    r, v = np.meshgrid(GRID_RADII, GRID_SPEEDS, indexing="ij")
    out = {}
    for model in MODELS:
        sol = railjax.solve(params, r, v, model=model)
        bal = railjax.force_balance(sol, params, r, v)
        out[model] = {
            "cases": int(sol.converged.size), "converged": int(np.sum(sol.converged)),
            "iterations_max": int(np.max(sol.iterations)), "iterations_mean": float(np.mean(sol.iterations)),
            "residual_norm_max": float(np.max(sol.residual_norm)),
            "lateral_imbalance_max_N": float(np.nanmax(np.abs(bal.lateral_imbalance))),
            "yaw_moment_max_Nm": float(np.nanmax(np.abs(bal.yaw_moment))),
            "derailment_force_kN": np.round(np.asarray(sol.derailment_force) / 1e3, 2).tolist(),
        }
    return {"radii_m": [float(x) for x in GRID_RADII], "speeds_m_s": GRID_SPEEDS.tolist(), **out}


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    p = railjax.Params()
    by_speed = curves(p, 280.0, SPEEDS)
    by_radius = curves(p, RADII, 13.0)
    plot_forces(by_speed, by_radius, OUT / "compare_models_forces.png")
    plot_balance(by_speed, OUT / "compare_models_balance.png")
    i13, i25 = int(np.argmin(np.abs(SPEEDS - 13.0))), len(SPEEDS) - 1
    summary = {
        "table3": {m: {"derailment_force_N": float(by_speed[m][0].derailment_force[i13]),
                       "creep_force_N": float(by_speed[m][0].creep_force[i13])} for m in MODELS},
        "table3_reference_N": {"derailment_force": 3.51e4, "creep_force": 1.28e4},
        "at_280m": {m: {f"{SPEEDS[i]:g} m/s": {k: float(getattr(by_speed[m][j], k)[i]) for j, k in
                                              ((0, "derailment_force"), (0, "creep_force"), (1, "load"),
                                               (1, "lateral_imbalance"))} for i in (0, i13, i25)}
                    for m in MODELS},
        "grid": grid_convergence(p),
    }
    atomic_write(OUT / "compare_models.json", json.dumps(summary, indent=1))
    for m in MODELS:
        t = summary["table3"][m]
        print(f"{m:10s} Table 3 point: F = {t['derailment_force_N'] / 1e3:.2f} kN, R = {t['creep_force_N'] / 1e3:.2f}"
              f" kN; grid {summary['grid'][m]['converged']}/{summary['grid'][m]['cases']} converged, "
              f"max |lateral imbalance| {summary['grid'][m]['lateral_imbalance_max_N']:.3g} N")


if __name__ == "__main__":
    main()
