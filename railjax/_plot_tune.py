"""Figures of tuning runs: the convergence history of `tune` and the safety–comfort front of `trade_off`."""


import numpy as np

from ._io import save_figure
from ._tune import TradeOff, TuneResult


def _figure(ncols: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(1, ncols, figsize=(4.2 * ncols, 3.4), dpi=100, squeeze=False)


def _save(fig, path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    save_figure(fig, path, format="png", dpi=100)
    plt.close(fig)


def plot_history(result: TuneResult, path) -> None:
    """Objective per step (steps where some case did not converge marked in red, the best accepted iterate
    circled) and each design variable relative to its start, as a PNG."""
    fig, ((ax_loss, ax_path),) = _figure(2)
    steps = np.arange(result.history.size)
    failed = np.asarray(result.converged) < result.cases
    ax_loss.plot(steps, result.history, color="C0", lw=1.2, label="objective")
    if failed.any():
        ax_loss.plot(steps[failed], result.history[failed], "x", color="C3", ms=4,
                     label="some case not converged")
    ax_loss.plot(result.best_step, result.loss, "o", mfc="none", color="k", label="best converged iterate")
    ax_loss.set_xlabel("step")
    ax_loss.set_ylabel("objective")
    ax_loss.legend(fontsize=7)
    path_values = np.asarray(result.path)
    for j, name in enumerate(result.design):
        ax_path.plot(steps, path_values[:, j] / path_values[0, j], lw=1.2, label=name)
    ax_path.set_yscale("log")
    ax_path.set_xlabel("step")
    ax_path.set_ylabel("value / start value")
    ax_path.legend(fontsize=7)
    _save(fig, path)


def plot_front(front: TradeOff, path, *, safety_label: str = "safety: smooth max F/N",
               comfort_label: str = "comfort: mean R/N") -> None:
    """The tuned designs of each weighting in the (comfort, safety) plane, coloured by the safety weight w,
    with the Pareto-optimal ones joined, as a PNG."""
    fig, ((ax,),) = _figure(1)
    points = ax.scatter(front.comfort, front.safety, c=front.weights, cmap="viridis", s=22, zorder=3)
    order = np.argsort(front.comfort[front.pareto])
    ax.plot(front.comfort[front.pareto][order], front.safety[front.pareto][order], "-", color="0.4", lw=1,
            zorder=2, label="Pareto front")
    fig.colorbar(points, ax=ax, label="safety weight w")
    ax.set_xlabel(comfort_label)
    ax.set_ylabel(safety_label)
    ax.legend(fontsize=7)
    _save(fig, path)
