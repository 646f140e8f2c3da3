"""Design objectives: scalar functions of a batched `Solution` built from the criteria of Sect. 4.

An objective is any JAX function `objective(solution) -> scalar` of the `Solution` over the cases of a tuning run:
shape (cases,) for the operating points, or (samples, cases) when the design is scored over tolerance samples.
The built-in ones are small frozen dataclasses (pytrees, so that weights can be traced and vmapped) that ignore
the cases that did not converge:

- `Criterion(quantity, reduction)`: the mean or the (smooth) maximum over the operating points of a dimensionless
  output; over tolerance samples each operating point is first scored by mean + k · std;
- `NadalPenalty(fraction)`: the squared excess of F/N over `fraction` · Nadal's limit (Eq. 16), the constraint
  "F/N ≤ fraction · limit at every operating point" as a penalty;
- `WeightedSum(terms, weights)`.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp

from ._solution import Solution

__all__ = ["Criterion", "NadalPenalty", "WeightedSum", "QUANTITIES", "OBJECTIVES", "named_objective"]


# Outputs of cases that did not converge are NaN: they are zeroed before they meet a finite field (N, the limit),
# since the zero cotangent of a masked entry times the NaN partial derivative of a quotient is NaN.
def _valid(v, s: Solution):
    return jnp.where(s.converged, v, 0.0)


def _nadal_ratio(s: Solution):
    return _valid(s.nadal_ratio, s)


def _creep_ratio(s: Solution):
    return _valid(s.creep_force, s) / s.wheel_load


def _nadal_usage(s: Solution):
    return _valid(s.nadal_ratio, s) / s.nadal_limit


QUANTITIES: dict[str, Callable] = {
    "nadal_ratio": _nadal_ratio,  # F/N, safety against flange climb (Eq. 12, 16)
    "creep_ratio": _creep_ratio,  # R/N, creep force over the wheel load: wear and noise (Eq. 20)
    "nadal_usage": _nadal_usage,  # (F/N) / Nadal's limit: 1 at the limit (Eq. 16)
}
REDUCTIONS = ("mean", "max")


def _static(default=dataclasses.MISSING):
    return dataclasses.field(default=default, metadata=dict(static=True))


def _masked_mean(values, mask, axis=None):
    """Mean of `values` where `mask`; 0 where nothing is left. `where` keeps NaNs of masked entries out of both
    the value and the gradient."""
    count = jnp.sum(mask, axis=axis)
    return jnp.sum(jnp.where(mask, values, 0.0), axis=axis) / jnp.maximum(count, 1)


def _masked_std(values, mask, axis):
    mean = _masked_mean(values, mask, axis)
    var = _masked_mean((values - jnp.expand_dims(mean, axis)) ** 2, mask, axis)
    positive = var > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, var, 1.0)), 0.0)  # √ has no derivative at 0


def _masked_max(values, mask, temperature):
    """max over the entries where `mask`: exact for temperature 0, else the smooth T · log Σ exp(v / T), which
    exceeds the maximum by at most T · log(count)."""
    some = jnp.any(mask)
    mask = mask | ~some  # with nothing left, reduce the zeros below and return 0 (finite gradients)
    values = jnp.where(mask & some, values, 0.0)
    if temperature == 0:
        return jnp.max(jnp.where(mask, values, -jnp.inf))
    return temperature * jax.nn.logsumexp(values / temperature, where=mask) * some


def _check_choice(name, value, accepted):
    if value not in accepted:
        raise ValueError(f"{name} must be one of {', '.join(accepted)}, got {value!r}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Criterion:
    """One dimensionless output reduced over the operating points, over the converged cases only.

    **Arguments:**
    - `quantity`: `"nadal_ratio"` (F/N), `"creep_ratio"` (R/N) or `"nadal_usage"` ((F/N) / Nadal's limit).
    - `reduction`: `"mean"` or `"max"` over the operating points.
    - `temperature`: of the smooth maximum T · log Σ exp(q / T) (in units of the quantity; it overestimates the
      maximum by at most T · log(cases)); 0 takes the exact maximum (a subgradient at ties).
    - `k`: over tolerance samples (a solution of shape (samples, cases)) each operating point is scored by
      mean + k · std of the quantity across the samples before the reduction.
    """

    quantity: str = _static()
    reduction: str = _static("mean")
    temperature: float = _static(0.01)
    k: float = _static(0.0)

    def __post_init__(self):
        _check_choice("quantity", self.quantity, QUANTITIES)
        _check_choice("reduction", self.reduction, REDUCTIONS)
        if not self.temperature >= 0:
            raise ValueError(f"temperature must be ≥ 0, got {self.temperature!r}")
        if not self.k >= 0:
            raise ValueError(f"k must be ≥ 0, got {self.k!r}")

    def __call__(self, solution: Solution):
        values, mask = QUANTITIES[self.quantity](solution), solution.converged
        if values.ndim == 2:  # (samples, cases): robust score of each operating point
            score = _masked_mean(values, mask, axis=0)
            if self.k:
                score = score + self.k * _masked_std(values, mask, axis=0)
            values, mask = score, jnp.any(mask, axis=0)
        elif self.k:
            raise ValueError("Criterion with k > 0 needs tolerance samples (a solution of shape (samples, cases))")
        if self.reduction == "mean":
            return _masked_mean(values, mask)
        return _masked_max(values, mask, self.temperature)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class NadalPenalty:
    """Penalty for F/N above `fraction` · Nadal's limit (Eq. 16): the mean over the converged cases of
    max(0, (F/N) / (fraction · limit) − 1)², zero where the constraint holds at every case."""

    fraction: float = _static(0.8)

    def __post_init__(self):
        if not 0 < self.fraction <= 1:
            raise ValueError(f"fraction must be in (0, 1], got {self.fraction!r}")

    def __call__(self, solution: Solution):
        excess = jnp.maximum(_nadal_usage(solution) / self.fraction - 1.0, 0.0)
        return _masked_mean(excess**2, solution.converged)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class WeightedSum:
    """Σ_i weights[i] · terms[i](solution). The terms are static, the weights data (so a batch of weightings
    can be vmapped)."""

    terms: tuple = _static()
    weights: Any

    def __post_init__(self):
        if not isinstance(self.terms, tuple) or not self.terms or not all(callable(t) for t in self.terms):
            raise ValueError("WeightedSum needs a non-empty tuple of objectives as terms")

    def __call__(self, solution: Solution):
        w = jnp.asarray(self.weights)
        return sum(w[..., i] * term(solution) for i, term in enumerate(self.terms))


OBJECTIVES: dict[str, Callable[..., Any]] = {
    "mean_nadal_ratio": lambda temperature, fraction, k: Criterion("nadal_ratio", "mean", temperature, k),
    "max_nadal_ratio": lambda temperature, fraction, k: Criterion("nadal_ratio", "max", temperature, k),
    "mean_creep_ratio": lambda temperature, fraction, k: Criterion("creep_ratio", "mean", temperature, k),
    "max_creep_ratio": lambda temperature, fraction, k: Criterion("creep_ratio", "max", temperature, k),
    "max_nadal_usage": lambda temperature, fraction, k: Criterion("nadal_usage", "max", temperature, k),
    "nadal_penalty": lambda temperature, fraction, k: NadalPenalty(fraction),
}
"""Named objective terms (the `[objective] weights` of `railjax tune --config`)."""


def named_objective(weights: Mapping[str, float], *, temperature: float = 0.01, fraction: float = 0.8,
                    k: float = 0.0) -> WeightedSum:
    """The weighted sum of named terms (`OBJECTIVES`), e.g. `{"max_nadal_ratio": 1, "nadal_penalty": 100}`.

    `temperature` and `k` apply to every `Criterion` term, `fraction` to the `NadalPenalty`.
    """
    if not isinstance(weights, Mapping) or not weights:
        raise ValueError(f"objective weights must be a non-empty table of {', '.join(OBJECTIVES)}")
    for name, w in weights.items():
        if name not in OBJECTIVES:
            raise ValueError(f"unknown objective {name!r}; known: {', '.join(OBJECTIVES)}")
        # w <= float max also rejects integers beyond the float range (an exact int/float comparison)
        if isinstance(w, bool) or not isinstance(w, int | float) or not 0 <= w <= sys.float_info.max:
            raise ValueError(f"weight of objective {name} must be a finite number ≥ 0, got {w!r}")
    terms = tuple(OBJECTIVES[n](temperature, fraction, k) for n in weights)
    return WeightedSum(terms, jnp.asarray([float(w) for w in weights.values()]))
