"""The curving chart engineers read: F/N against Nadal's limit (Eq. 16) and the creep force R (Eq. 20) over the
(radius, speed) plane, and the highest safe speed of each curve radius."""

import math

import numpy as np

from ._io import save_figure
from ._params import Params
from ._solve import solve
from ._sweep import SweepResult


def safe_speed(params: Params | None = None, radius=280.0, *, limit: float | None = None,
               speeds: tuple[float, float] = (1.0, 40.0), tol: float = 1e-3, points: int = 33,
               model: str = "paper", creep_coefficients: str = "table"):
    """Highest safe speed for each curve radius: the speed at which F/N first reaches the limit on the way up
    from `speeds[0]` (every lower speed is safe), in m/s.

    **Arguments:**
    - `params`: the vehicle (scalar fields); `radius`: curve radii in m (scalar or 1-d).
    - `limit`: the F/N limit; Nadal's limit (Eq. 16) when None, or a criterion such as 0.8 (EN 14363).
    - `speeds`: the range searched; `tol`: width in m/s of the final bracket.
    - `points`: speeds per radius solved at once in each pass: the first pass scans the range, every later pass
      the bracket around the first unsafe speed, so each pass shrinks it by `points − 1` in one batched solve of
      the same size (one compilation).

    **Returns:** speeds of the shape of `radius`: the highest speed found safe, within `tol` below the crossing;
    `inf` where the whole range is safe, NaN where the lowest speed is already unsafe. A case that does not
    converge counts as unsafe.
    """
    params = Params() if params is None else params
    radius = np.asarray(radius, dtype=float)
    low, high = (float(s) for s in speeds)
    if not 0.0 <= low < high < math.inf:
        raise ValueError(f"speeds must be a range (low, high) with 0 <= low < high < inf m/s, got {speeds!r}")
    if limit is not None and not 0.0 < limit < math.inf:
        raise ValueError(f"limit must be a positive F/N ratio, got {limit!r}")
    if tol <= 0.0 or points < 3:
        raise ValueError(f"tol must be > 0 m/s and points >= 3, got tol={tol!r}, points={points!r}")
    r = radius.reshape(-1)
    lo, hi = np.full(r.shape, low), np.full(r.shape, high)
    fractions = np.linspace(0.0, 1.0, points)
    passes = 1 + max(0, math.ceil(math.log((high - low) / (points - 1) / tol) / math.log(points - 1)))
    for k in range(passes):
        grid = lo[:, None] + (hi - lo)[:, None] * fractions
        sol = solve(params, r[:, None], grid, model=model, creep_coefficients=creep_coefficients)
        bound = np.asarray(sol.nadal_limit) if limit is None else limit
        unsafe = ~(np.asarray(sol.nadal_ratio) <= bound)  # NaN (not converged) is unsafe
        first = np.where(unsafe.any(axis=1), unsafe.argmax(axis=1), points)
        if k == 0:
            result = np.where(first == 0, np.nan, np.where(first == points, np.inf, 0.0))
        j = np.clip(first, 1, points - 1)
        rows = np.arange(len(r))
        lo, hi = grid[rows, j - 1], grid[rows, j]
    result = np.where(result == 0.0, lo, result)
    return result.reshape(radius.shape)


def _plane(result: SweepResult, name: str) -> np.ndarray:
    """A field over (speed, radius), the layout of `pcolormesh`."""
    value = getattr(result.solution, name)
    if value is None:
        raise ValueError(f"the plot needs the sweep's {name} (left out by outputs=)")
    value = np.asarray(value, dtype=float)
    return value if list(result.axes) == ["speed", "radius"] else value.T


def plot_sweep(result: SweepResult, path=None, *, limit: float | None = None, speed_limit: bool = True):
    """Heat maps over the (radius, speed) plane: F/N coloured against Nadal's limit (Eq. 16) with the limit
    contour, and the largest creep resultant R (Eq. 20). Grey cells did not converge.

    **Arguments:**
    - `result`: a `sweep` over `radius` and `speed` alone (at least two values each).
    - `path`: where to save the figure (atomically; PNG, PDF or SVG by suffix), or None.
    - `limit`: an F/N criterion such as 0.8 (EN 14363), drawn dashed; the safe speed then refers to it.
    - `speed_limit`: also draw the highest safe speed per radius (`safe_speed`, solved at every radius of the
      sweep over its speed range), which needs the fixed inputs that a CSV file does not keep.

    **Returns:** the `matplotlib.figure.Figure`.
    """
    from matplotlib import colormaps
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure

    if sorted(result.axes) != ["radius", "speed"] or min(result.shape) < 2:
        raise ValueError(f"the plot needs a sweep over radius and speed alone, with at least two values each; got "
                         f"axes {', '.join(f'{k} ({len(v)})' for k, v in result.axes.items())}")
    radius, speed = result.axes["radius"], result.axes["speed"]
    ratio, creep = _plane(result, "nadal_ratio"), _plane(result, "creep_force") / 1e3
    nadal = float(np.nanmax(_plane(result, "nadal_limit")))
    fig = Figure(figsize=(11, 4.2), dpi=100, layout="constrained")
    left, right = fig.subplots(1, 2)
    top = max(np.nanmax(ratio, initial=0.0), 2.0 * nadal)  # linear colour scale up to twice the limit
    mesh = left.pcolormesh(radius, speed, ratio, cmap=colormaps["RdBu_r"].with_extremes(bad="0.75"),
                           shading="nearest", norm=TwoSlopeNorm(vmin=0.0, vcenter=nadal, vmax=top))
    fig.colorbar(mesh, ax=left, label="F/N [-]")
    right_mesh = right.pcolormesh(radius, speed, creep, cmap=colormaps["viridis"].with_extremes(bad="0.75"),
                                  shading="nearest")
    fig.colorbar(right_mesh, ax=right, label="R [kN]")
    for ax in (left, right):
        ax.contour(radius, speed, ratio, levels=[nadal], colors="k", linewidths=1.5)
        if limit is not None:
            ax.contour(radius, speed, ratio, levels=[limit], colors="k", linewidths=1.2, linestyles="--")
        ax.set_xlabel("curve radius Rc [m]")
        ax.set_ylabel("speed V [m/s]")
    left.plot([], [], "k-", label=f"Nadal limit F/N = {nadal:.3g}")
    if limit is not None:
        left.plot([], [], "k--", label=f"limit F/N = {limit:g}")
    if speed_limit:
        v = safe_speed(result.params, radius, limit=limit, speeds=(float(speed.min()), float(speed.max())),
                       model=result.options.get("model", "paper"),
                       creep_coefficients=result.options.get("creep_coefficients", "table"))
        left.plot(radius, np.where(np.isfinite(v), v, np.nan), "o-", color="gold", ms=3, lw=1.5,
                  label="highest safe speed")
        if np.isinf(v).any():
            left.plot(radius[np.isinf(v)], np.full(np.isinf(v).sum(), speed.max()), "^", color="gold", ms=5,
                      clip_on=False, label="safe over the whole speed range")
    left.legend(loc="lower right", fontsize=8)
    left.set_title("derailment quotient F/N (Eq. 16)")
    right.set_title("largest creep resultant R (Eq. 20)")
    if path is not None:
        save_figure(fig, path)
    return fig
