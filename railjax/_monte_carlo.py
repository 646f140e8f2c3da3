"""`monte_carlo`: distributions of F, R and F/N and the probability of exceeding Nadal's limit (Eq. 12, 16, 20)
for a vehicle whose parameters scatter, streamed through `railjax.solve` in chunks of bounded memory."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ._io import atomic_write
from ._params import PARAMETERS, Params, check_vehicle, out_of_range, parameter_info
from ._quantiles import Sketch
from ._sampling import MAX_POINTS, METHODS, points
from ._solution import nadal_limit
from ._solve import solve
from ._tolerances import BoundTolerances, Tolerance, bind, default_tolerances, values

__all__ = ["monte_carlo", "MonteCarloResult", "OUTPUTS", "PERCENTILES"]

OUTPUTS = ("derailment_force", "creep_force", "nadal_ratio")
PERCENTILES = {"p05": 0.05, "p50": 0.50, "p95": 0.95, "p99": 0.99}
KEEP = 4096  # the first samples are kept whole (parameters and outputs) for scatter plots
_Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def evaluate(bound: BoundTolerances, u, params: Params, radius: np.ndarray, speed: np.ndarray, model: str) -> dict:
    """Solve the cases drawn at the unit-cube points u (n, d) at every operating point (P,).

    Returns numpy arrays: `values` (n, d) of the toleranced fields, `in_range` (n,) (False where a draw left its
    field's accepted range: that case is solved at the nominal values instead and must be counted as failed), and
    per case and point (n, P) `derailment_force`, `creep_force`, `nadal_ratio`, `nadal_limit`, `converged` (and in
    range), `unsafe` (converged and F/N ≥ the Nadal limit, Eq. 16).
    """
    drawn = np.asarray(values(bound, u))
    bad = np.zeros(drawn.shape[0], bool)
    for j, name in enumerate(bound.names):
        bad |= out_of_range(drawn[:, j], parameter_info(name))
    drawn = np.where(bad[:, None], bound.nominal, drawn)
    sol = solve(params.replace(**{name: drawn[:, j, None] for j, name in enumerate(bound.names)}), radius, speed,
                model=model)
    converged = np.asarray(sol.converged) & ~bad[:, None]
    out = {k: np.asarray(getattr(sol, k)) for k in (*OUTPUTS, "nadal_limit")}
    return dict(out, values=drawn, in_range=~bad, converged=converged, unsafe=converged & ~np.asarray(sol.safe))


def wilson_interval(k, n, z: float = _Z95):
    """Wilson score interval of a binomial proportion k/n (E. B. Wilson, JASA 22, 1927)."""
    k, n = np.asarray(k, float), np.asarray(n, float)
    p = k / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return np.clip(centre - half, 0, 1), np.clip(centre + half, 0, 1)


@dataclasses.dataclass(frozen=True)
class _State:
    """Everything a run has accumulated after its first `done` samples (what a checkpoint holds).

    Per operating point: converged and unsafe counts, Welford/Chan mean and sum of squared deviations (3, P) of the
    outputs over the converged samples, their quantile sketches; the first `KEEP` samples whole."""

    done: int
    converged: np.ndarray
    unsafe: np.ndarray
    out_of_range: int
    mean: np.ndarray
    m2: np.ndarray
    sketches: tuple[tuple[Sketch, ...], ...]
    kept: dict

    @classmethod
    def empty(cls, n_points: int, dim: int, keep: int) -> _State:
        kept = dict(values=np.full((keep, dim), np.nan), converged=np.zeros((keep, n_points), bool),
                    **{k: np.full((keep, n_points), np.nan) for k in (*OUTPUTS, "nadal_limit")})
        zeros = np.zeros((len(OUTPUTS), n_points))
        return cls(0, np.zeros(n_points, np.int64), np.zeros(n_points, np.int64), 0, zeros, zeros.copy(),
                   tuple(tuple(Sketch() for _ in range(n_points)) for _ in OUTPUTS), kept)

    def update(self, chunk: dict, n: int) -> _State:
        """The state after the first n cases of an evaluated chunk (the rest is padding)."""
        chunk = {k: v[:n] for k, v in chunk.items()}
        ok = chunk["converged"]
        count = ok.sum(axis=0)
        x = np.stack([np.where(ok, chunk[k], 0.0) for k in OUTPUTS])  # (3, n, P)
        total = self.converged + count
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_c = np.where(count > 0, x.sum(axis=1) / np.maximum(count, 1), 0.0)
            m2_c = np.where(ok, (x - mean_c[:, None]) ** 2, 0.0).sum(axis=1)
            delta = mean_c - self.mean
            mean = self.mean + delta * np.where(total > 0, count / np.maximum(total, 1), 0.0)
            m2 = self.m2 + m2_c + delta**2 * np.where(total > 0, self.converged * count / np.maximum(total, 1), 0.0)
        sketches = tuple(tuple(s.add(chunk[k][ok[:, p], p]) for p, s in enumerate(row))
                         for k, row in zip(OUTPUTS, self.sketches, strict=True))
        kept = dict(self.kept)
        rows = slice(self.done, min(self.done + n, len(self.kept["values"])))
        m = rows.stop - rows.start
        if m > 0:
            kept = {k: v.copy() for k, v in kept.items()}
            for k in kept:
                kept[k][rows] = chunk[k][:m]
        return _State(self.done + n, total, self.unsafe + chunk["unsafe"].sum(axis=0),
                      self.out_of_range + int((~chunk["in_range"]).sum()), mean, m2, sketches, kept)

    def to_npz(self, fingerprint: str) -> bytes:
        flat = [s for row in self.sketches for s in row]
        arrays = dict(fingerprint=np.array(fingerprint), done=np.array(self.done), converged=self.converged,
                      unsafe=self.unsafe, out_of_range=np.array(self.out_of_range), mean=self.mean, m2=self.m2,
                      sketch_sizes=np.array([s.keys.size for s in flat]),
                      sketch_keys=np.concatenate([s.keys for s in flat]),
                      sketch_counts=np.concatenate([s.counts for s in flat]),
                      **{f"kept_{k}": v for k, v in self.kept.items()})
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        return buffer.getvalue()

    @classmethod
    def from_npz(cls, path, fingerprint: str) -> _State:
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise ValueError(f"{path} is not a railjax Monte Carlo checkpoint ({e})") from None
        if "fingerprint" not in data or str(data["fingerprint"]) != fingerprint:
            raise ValueError(f"{path} holds a run with other arguments (vehicle, tolerances, samples, operating "
                             "points, seed, method or model); remove it or choose another --out file")
        bounds = np.cumsum(data["sketch_sizes"])[:-1]
        flat = [Sketch(k, c) for k, c in zip(np.split(data["sketch_keys"], bounds),
                                            np.split(data["sketch_counts"], bounds), strict=True)]
        n_points = data["converged"].size
        sketches = tuple(tuple(flat[i * n_points:(i + 1) * n_points]) for i in range(len(OUTPUTS)))
        kept = {k[5:]: v for k, v in data.items() if k.startswith("kept_")}
        return cls(int(data["done"]), data["converged"], data["unsafe"], int(data["out_of_range"]), data["mean"],
                   data["m2"], sketches, kept)


@dataclasses.dataclass(frozen=True)
class MonteCarloResult:
    """Statistics of a Monte Carlo study. Arrays have the broadcast shape of (radius, speed) (scalars for one point).

    - `samples`: cases drawn; `converged`: solved (and drawn inside every field's accepted range); `failed`:
      `samples − converged`, never dropped silently. Statistics are over the converged samples.
    - `derailment_force`, `creep_force` (N), `nadal_ratio` (-): dicts of `mean`, `std` (ddof = 1), `p05`, `p50`,
      `p95`, `p99`; percentiles are order statistics of rank ⌊p (n − 1)⌋ to within relative `railjax._quantiles.ALPHA`
      (1e-5).
    - `p_unsafe`: dict of `estimate` (unsafe / converged, F/N ≥ Nadal's limit, Eq. 16), `low`, `high` (95 % Wilson
      interval over all samples, counting failed samples as safe for `low` and as unsafe for `high`) and
      `confidence`.
    - `out_of_range`: samples (among the failed) whose draw left a field's accepted range.
    - `names`: the toleranced fields; `kept`: the first samples whole (`values` (k, d) and per point outputs);
      `sketches`: the quantile sketch of each output per point (for histograms).
    """

    samples: int
    radius: np.ndarray
    speed: np.ndarray
    converged: np.ndarray
    failed: np.ndarray
    derailment_force: dict
    creep_force: dict
    nadal_ratio: dict
    p_unsafe: dict
    out_of_range: int
    nominal_nadal_limit: float
    names: tuple[str, ...]
    kept: dict
    sketches: dict

    def as_dict(self) -> dict:
        """The JSON form: exactly `samples`, `converged`, `failed`, the three outputs and `p_unsafe` for one
        operating point; with several, the same keys over the points (nested lists) plus `radius` and `speed`."""

        def plain(v):
            a = np.asarray(v)
            if a.dtype.kind == "f":
                a = a.astype(object)
                a[np.isnan(np.asarray(v, float))] = None
            return a.tolist()

        out = dict(samples=self.samples, converged=plain(self.converged), failed=plain(self.failed),
                   **{k: {s: plain(v) for s, v in getattr(self, k).items()} for k in OUTPUTS},
                   p_unsafe={k: plain(v) for k, v in self.p_unsafe.items()})
        if np.ndim(self.radius):
            out.update(radius=plain(self.radius), speed=plain(self.speed))
        return out


def _result(state: _State, samples: int, shape, radius, speed, params, bound) -> MonteCarloResult:
    n = state.converged
    with np.errstate(invalid="ignore", divide="ignore"):
        std = np.sqrt(state.m2 / (n - 1))
    stats = {}
    for i, k in enumerate(OUTPUTS):
        q = np.array([[s.quantile(p) for p in PERCENTILES.values()] for s in state.sketches[i]])  # (P, 4)
        stats[k] = dict(mean=np.where(n > 0, state.mean[i], np.nan), std=np.where(n > 1, std[i], np.nan),
                        **{name: q[:, j] for j, name in enumerate(PERCENTILES)})
        stats[k] = {s: v.reshape(shape) for s, v in stats[k].items()}
    failed = samples - n
    low, _ = wilson_interval(state.unsafe, samples)
    _, high = wilson_interval(state.unsafe + failed, samples)
    with np.errstate(invalid="ignore", divide="ignore"):
        estimate = np.where(n > 0, state.unsafe / np.maximum(n, 1), np.nan)
    p_unsafe = dict(estimate=estimate.reshape(shape), low=low.reshape(shape), high=high.reshape(shape),
                    confidence=0.95)
    kept = dict(state.kept, values={nm: state.kept["values"][:, j] for j, nm in enumerate(bound.names)})
    sketches = {k: state.sketches[i] for i, k in enumerate(OUTPUTS)}
    return MonteCarloResult(samples, radius.reshape(shape), speed.reshape(shape), n.reshape(shape),
                            failed.reshape(shape), *(stats[k] for k in OUTPUTS), p_unsafe, state.out_of_range,
                            float(nadal_limit(params)), bound.names, kept, sketches)


def _fingerprint(params, tolerances, samples, radius, speed, seed, method, model) -> str:
    spec = dict(params={n: float(getattr(params, n)) for n in PARAMETERS},
                tolerances={n: dataclasses.asdict(t) for n, t in sorted(tolerances.items())},
                samples=samples, radius=radius.tolist(), speed=speed.tolist(), seed=seed, method=method, model=model)
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def _positive_int(name, value, upper=None):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1 or (upper and value > upper):
        raise ValueError(f"{name} must be an integer in [1, {upper or 'inf'}], got {value!r}")
    return int(value)


def check_run(params, tolerances, samples, radius, speed, seed, chunk_size, method):
    """Validated arguments of a study: the vehicle, the bound tolerances and the flat operating points."""
    params = check_vehicle(params, "; the tolerances make the batch")
    tolerances = default_tolerances() if tolerances is None else tolerances
    bound = bind(tolerances, params)
    samples = _positive_int("samples", samples, MAX_POINTS)
    chunk_size = _positive_int("chunk_size", chunk_size)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**63:
        raise ValueError(f"seed must be an integer in [0, 2^63), got {seed!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    try:
        radius, speed = (np.asarray(v, float) for v in (radius, speed))
        shape = np.broadcast_shapes(radius.shape, speed.shape)
    except (TypeError, ValueError):
        raise ValueError(f"radius and speed must be numbers or arrays that broadcast, got {radius!r}, "
                         f"{speed!r}") from None
    radius, speed = (np.broadcast_to(v, shape).ravel() for v in (radius, speed))
    return params, tolerances, bound, samples, chunk_size, int(seed), radius, speed, shape


def monte_carlo(params: Params | None = None, tolerances: Mapping[str, Tolerance] | None = None,
                samples: int = 100_000, radius=280.0, speed=13.0, *, seed: int = 0, chunk_size: int = 16384,
                method: str = "mc", model: str = "paper", out=None,
                progress: Callable[[int, int], None] | None = None) -> MonteCarloResult:
    """Monte Carlo study of a vehicle whose parameters scatter: F (Eq. 12), R (Eq. 20), F/N and Nadal (Eq. 16).

    **Arguments:**
    - `params`: the nominal vehicle (default `railjax.Params()`); `tolerances`: `{field: railjax.Tolerance}`
      (default: `railjax.default_tolerances()`, the documented set in `railjax/data/tolerances.toml`).
    - `samples`: number of cases; `radius` (m), `speed` (m/s): one operating point or arrays that broadcast: every
      sample is solved at every point (common random numbers), the result has their broadcast shape.
    - `seed`; `method`: `"mc"` (`jax.random`) or `"sobol"` (scrambled Sobol; use a power of two of samples).
      Sample i depends only on (seed, i): the result does not depend on `chunk_size` beyond rounding in the
      mean and std (percentiles and counts are exact integers of the samples).
    - `chunk_size`: samples per call of `railjax.solve` (the last chunk padded with further draws, so every call has
      the same shape); memory is O(chunk_size × points) plus the quantile sketches; progress is reported and the
      checkpoint written per chunk.
    - `model`: the model variant of `railjax.solve`.
    - `out`: a checkpoint file (.npz) written atomically after every chunk. A run started again with the same
      arguments continues after the last completed chunk (a finished one returns at once) and gives the same result
      as an uninterrupted run; a file from a run with other arguments is refused.
    - `progress`: called as `progress(done, samples)` after every chunk.

    **Returns:** a `railjax.MonteCarloResult` (`.as_dict()` is its JSON form).
    """
    params, tolerances, bound, samples, chunk_size, seed, radius, speed, shape = check_run(
        params, tolerances, samples, radius, speed, seed, chunk_size, method)
    fingerprint = _fingerprint(params, tolerances, samples, radius, speed, seed, method, model)
    if out is not None and Path(out).exists():
        state = _State.from_npz(out, fingerprint)
    else:
        state = _State.empty(radius.size, bound.dim, min(KEEP, samples))
    chunk_size = min(chunk_size, samples)
    while state.done < samples:
        n = min(chunk_size, samples - state.done)
        u = points(method, seed, state.done, chunk_size, bound.dim)
        state = state.update(evaluate(bound, u, params, radius, speed, model), n)
        if out is not None:
            atomic_write(out, state.to_npz(fingerprint))
        if progress is not None:
            progress(state.done, samples)
    return _result(state, samples, shape, radius, speed, params, bound)

