"""Figures of a Monte Carlo study: F/N against Nadal's limit (Eq. 16), R (Eq. 20), which tolerances matter, and F
against the most influential one."""

from __future__ import annotations

import numpy as np

from ._io import save_figure
from ._monte_carlo import MonteCarloResult
from ._params import parameter_info
from ._sensitivity import SensitivityResult

__all__ = ["plot_monte_carlo"]

_BINS = 60


def _label(result: MonteCarloResult, p: int) -> str:
    r, v = np.ravel(result.radius)[p], np.ravel(result.speed)[p]
    return f"Rc = {r:g} m, V = {v:g} m/s"


def _histogram(ax, sketch, scale, label):
    values, counts = sketch.values() * scale, sketch.counts
    if counts.sum() == 0:
        return
    ax.hist(values, bins=_BINS, weights=counts / counts.sum(), histtype="step", label=label)


def _correlations(result: MonteCarloResult, p: int) -> np.ndarray:
    """|Spearman rank correlation| of F with each toleranced field over the kept samples (point p)."""
    f = result.kept["derailment_force"][:, p]
    ok = np.isfinite(f)

    def ranks(x):
        return np.argsort(np.argsort(x[ok]))

    out = []
    for name in result.names:
        x = result.kept["values"][name]
        out.append(abs(np.corrcoef(ranks(x), ranks(f))[0, 1]) if ok.sum() > 2 and np.ptp(x[ok]) > 0 else 0.0)
    return np.nan_to_num(np.array(out))


def plot_monte_carlo(result: MonteCarloResult, path, sensitivity: SensitivityResult | None = None,
                     point: int = 0) -> None:
    """Write a 2 × 2 figure to `path` (format from the suffix; written atomically): histograms of F/N with Nadal's
    limit and of R (every operating point), a bar chart of the Sobol indices of F (or, without `sensitivity`, of
    |Spearman correlation| of F with each field over the kept samples) and F against the most influential field
    (at operating point `point`)."""
    from matplotlib.figure import Figure

    n_points = np.size(result.radius)
    if not 0 <= point < n_points:
        raise ValueError(f"point must be in [0, {n_points - 1}], got {point}")
    fig = Figure(figsize=(10, 7.5), dpi=100)
    axes = fig.subplots(2, 2)
    ax = axes[0, 0]
    for p in range(n_points):
        _histogram(ax, result.sketches["nadal_ratio"][p], 1.0, _label(result, p))
    limit = result.kept["nadal_limit"][:, point]
    limit = limit[np.isfinite(limit)]
    ax.axvline(result.nominal_nadal_limit, color="k", ls="--", label=f"Nadal limit, nominal vehicle "
               f"({result.nominal_nadal_limit:.3f})")
    if limit.size and np.ptp(limit) > 0:
        lo, hi = np.percentile(limit, [5, 95])
        ax.axvspan(lo, hi, color="0.85", zorder=0, label="Nadal limit, 5–95 % of the samples")
    estimate = np.ravel(result.p_unsafe["estimate"])[point]
    high = np.ravel(result.p_unsafe["high"])[point]
    ax.set_title(f"F/N: P(F/N ≥ limit) = {estimate:.2e} (95 % ≤ {high:.2e})", fontsize=10)
    ax.set_xlabel("derailment ratio F/N (-)")
    ax.set_ylabel("fraction of the converged samples")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for p in range(n_points):
        _histogram(ax, result.sketches["creep_force"][p], 1e-3, _label(result, p))
    ax.set_title("largest creep force R (Eq. 20)", fontsize=10)
    ax.set_xlabel("R (kN)")
    ax.set_ylabel("fraction of the converged samples")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    x = np.arange(len(result.names))
    if sensitivity is not None:
        total = sensitivity.total["derailment_force"].reshape(len(x), -1)[:, point]
        first = sensitivity.first_order["derailment_force"].reshape(len(x), -1)[:, point]
        t_ci = sensitivity.total_ci["derailment_force"].reshape(2, len(x), -1)[:, :, point]
        f_ci = sensitivity.first_order_ci["derailment_force"].reshape(2, len(x), -1)[:, :, point]
        for offset, value, ci, label in ((-0.2, first, f_ci, "first order"), (0.2, total, t_ci, "total")):
            err = np.abs(np.nan_to_num(ci - value))
            ax.bar(x + offset, value, 0.4, yerr=err, capsize=2, label=label)
        ax.set_ylabel("Sobol index of F")
        ax.legend(fontsize=7)
        influence = np.nan_to_num(total)
        ax.set_title("Sobol indices of F (95 % bootstrap intervals)", fontsize=10)
    else:
        influence = _correlations(result, point)
        ax.bar(x, influence, 0.6)
        ax.set_ylabel("|Spearman correlation| with F")
        ax.set_title(f"rank correlation of F with each tolerance ({len(result.kept['derailment_force'])} "
                     "samples)", fontsize=10)
    ax.set_xticks(x, result.names, rotation=60, ha="right", fontsize=7)
    ax = axes[1, 1]
    name = result.names[int(np.argmax(influence))]
    values = result.kept["values"][name]
    f = result.kept["derailment_force"][:, point] * 1e-3
    ok = np.isfinite(f)
    ax.scatter(values[ok], f[ok], s=3, alpha=0.4)
    unit = parameter_info(name)["unit"]
    ax.set_xlabel(f"{name} ({unit})")
    ax.set_ylabel("F (kN)")
    ax.set_title(f"F against the most influential tolerance, {_label(result, point)}", fontsize=9)
    fig.suptitle(f"railjax Monte Carlo: {result.samples} samples, {int(np.sum(result.failed))} failed", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path)
