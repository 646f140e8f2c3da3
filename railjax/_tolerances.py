"""Tolerances: the scatter of `Params` fields (manufacturing, wear, load, friction) as probability distributions.

A tolerance set is a mapping `{field name: Tolerance}`. In a file it is a `[tolerances.<field>]` table per field:

    [tolerances.primary_ky]
    dist = "normal"        # normal | truncnormal | lognormal | uniform
    cov = 0.10             # or std = ... (SI units)
    [tolerances.friction]
    dist = "uniform"
    low = 0.18
    high = 0.40

The distributions are centred on the nominal vehicle (the `Params` the study is run for):
- `normal`: mean = nominal value, standard deviation `std` or `cov` · |nominal|;
- `truncnormal`: that normal truncated to [`low`, `high`] (SI values, the nominal value inside);
- `lognormal`: positive, mean = nominal value and standard deviation `std` or `cov` · nominal;
- `uniform`: on [`low`, `high`] (SI values; the nominal value is not used).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from collections.abc import Mapping
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri

from ._io import read_toml
from ._params import PARAMETERS, Params, accepted_range, out_of_range, parameter_info

__all__ = ["Tolerance", "read_tolerances", "default_tolerances", "BoundTolerances", "bind"]

DISTRIBUTIONS = ("normal", "truncnormal", "lognormal", "uniform")
_KEYS = {"normal": ("cov", "std"), "truncnormal": ("cov", "std", "low", "high"), "lognormal": ("cov", "std"),
         "uniform": ("low", "high")}
# A normal or lognormal tolerance must keep 6 standard deviations (P ≈ 1e-9 per side) inside the field's accepted
# range; the few draws that still fall outside are not solved and are counted as failed samples.
TAIL_SIGMAS = 6.0


def _number(name: str, value) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not abs(value) <= sys.float_info.max:  # also an integer beyond the float range
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """The distribution of one `Params` field about its nominal value (see the module docstring).

    **Arguments:** `dist` (`"normal"`, `"truncnormal"`, `"lognormal"` or `"uniform"`); `cov` (standard deviation over
    |nominal|) or `std` (SI units) for the normal family; `low` < `high` (SI units) for `uniform` and `truncnormal`.
    """

    dist: str
    cov: float | None = None
    std: float | None = None
    low: float | None = None
    high: float | None = None

    def __post_init__(self):
        if self.dist not in DISTRIBUTIONS:
            raise ValueError(f"dist must be one of {', '.join(DISTRIBUTIONS)}, got {self.dist!r}")
        for key in ("cov", "std", "low", "high"):
            object.__setattr__(self, key, _number(key, getattr(self, key)))
        allowed = _KEYS[self.dist]
        given = [k for k in ("cov", "std", "low", "high") if getattr(self, k) is not None]
        extra = [k for k in given if k not in allowed]
        if extra:
            raise ValueError(f"{self.dist} takes {' / '.join(allowed)}, not {extra[0]}")
        if "cov" in allowed:
            if self.cov is None and self.std is None:
                raise ValueError(f"{self.dist} needs cov or std")
            if self.cov is not None and self.std is not None:
                raise ValueError(f"{self.dist} takes cov or std, not both")
            spread = "cov" if self.cov is not None else "std"
            if getattr(self, spread) <= 0:
                raise ValueError(f"{spread} must be > 0, got {getattr(self, spread):g}")
        if "low" in allowed:
            missing = [k for k in ("low", "high") if getattr(self, k) is None]
            if missing:
                raise ValueError(f"{self.dist} needs low and high (missing {missing[0]})")
            if not self.low < self.high:
                raise ValueError(f"low must be < high, got low = {self.low:g}, high = {self.high:g}")


def tolerances_from_mapping(table, where: str) -> dict[str, Tolerance]:
    """Tolerances from the `[tolerances]` table of a file (or any nested mapping); names and keys are checked."""
    if not isinstance(table, Mapping):
        raise ValueError(f"{where}: [tolerances] must be a table of [tolerances.<parameter>] tables")
    out = {}
    for name, entry in table.items():
        if name not in PARAMETERS:
            raise ValueError(f"{where}: unknown parameter {name!r} in [tolerances]; known: {', '.join(PARAMETERS)}")
        if not isinstance(entry, Mapping):
            raise ValueError(f"{where}: tolerances.{name} must be a table with dist = one of "
                             f"{', '.join(DISTRIBUTIONS)}")
        unknown = sorted(set(entry) - {"dist", "cov", "std", "low", "high"})
        if unknown:
            raise ValueError(f"{where}: tolerances.{name}: unknown key {unknown[0]!r}; known: dist, cov, std, "
                             f"low, high")
        if "dist" not in entry:
            raise ValueError(f"{where}: tolerances.{name}: missing key 'dist' (one of {', '.join(DISTRIBUTIONS)})")
        try:
            out[name] = Tolerance(**entry)
        except ValueError as e:
            raise ValueError(f"{where}: tolerances.{name}: {e}") from None
    if not out:
        raise ValueError(f"{where}: [tolerances] is empty")
    return out


def read_tolerances(path) -> dict[str, Tolerance]:
    """Read a tolerance file: one `[tolerances.<parameter>]` table per toleranced `Params` field."""
    data = read_toml(path)
    if set(data) != {"tolerances"}:
        raise ValueError(f"{path} must hold exactly one [tolerances] table of [tolerances.<parameter>] tables"
                         + (f"; found {', '.join(sorted(set(data) - {'tolerances'}))}" if data else ""))
    return tolerances_from_mapping(data["tolerances"], str(path))


DEFAULT_TOLERANCES = resources.files("railjax") / "data" / "tolerances.toml"


@functools.cache
def default_tolerances() -> dict[str, Tolerance]:
    """The documented default tolerance set of the default vehicle (`railjax/data/tolerances.toml`)."""
    with resources.as_file(DEFAULT_TOLERANCES) as path:
        return read_tolerances(path)


def _phi(x):
    return math.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)


def _cdf(x):
    return 0.5 * math.erfc(-x / math.sqrt(2))


def _describe(name: str, tol: Tolerance, nominal: float) -> tuple[np.ndarray, float, float]:
    """Inverse-CDF parameters θ (4,), mean and standard deviation; the support is checked against the range."""
    where = f"tolerance of {name}"
    std = None
    if tol.cov is not None:
        if nominal == 0:
            raise ValueError(f"{where}: cov needs a nonzero nominal value ({name} = 0); give std instead")
        std = tol.cov * abs(nominal)
    elif tol.std is not None:
        std = tol.std
    if tol.dist == "normal":
        theta, mean = (nominal, std, 0.0, 0.0), nominal
        lo, hi = nominal - TAIL_SIGMAS * std, nominal + TAIL_SIGMAS * std
    elif tol.dist == "lognormal":
        if nominal <= 0:
            raise ValueError(f"{where}: lognormal needs a positive nominal value, got {name} = {nominal:g}")
        s2 = math.log1p((std / nominal) ** 2)
        mu, s = math.log(nominal) - s2 / 2, math.sqrt(s2)
        theta, mean = (mu, s, 0.0, 0.0), nominal
        lo, hi = math.exp(mu - TAIL_SIGMAS * s), math.exp(mu + TAIL_SIGMAS * s)
    elif tol.dist == "truncnormal":
        if not tol.low <= nominal <= tol.high:
            raise ValueError(f"{where}: the nominal value {nominal:g} must lie in [low, high] = "
                             f"[{tol.low:g}, {tol.high:g}]")
        theta, lo, hi = (nominal, std, tol.low, tol.high), tol.low, tol.high
        a, b = (tol.low - nominal) / std, (tol.high - nominal) / std
        z = _cdf(b) - _cdf(a)
        shift = (_phi(a) - _phi(b)) / z
        mean = nominal + std * shift  # moments of the truncated normal
        std = std * math.sqrt(max(1 + (a * _phi(a) - b * _phi(b)) / z - shift**2, 0.0))
    else:  # uniform
        theta, lo, hi = (tol.low, tol.high, 0.0, 0.0), tol.low, tol.high
        mean, std = (lo + hi) / 2, (hi - lo) / math.sqrt(12)
    info = parameter_info(name)
    if out_of_range(np.array([lo, hi]), info).any():
        reach = (f"reaches [{lo:g}, {hi:g}] within {TAIL_SIGMAS:g} standard deviations"
                 if tol.dist in ("normal", "lognormal") else f"spans [{lo:g}, {hi:g}]")
        hint = "; use truncnormal with low/high inside it" if tol.dist in ("normal", "lognormal") else ""
        raise ValueError(f"{where}: the {tol.dist} distribution {reach}, outside the accepted range "
                         f"{accepted_range(name)}{hint}")
    return np.asarray(theta, float), mean, std


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BoundTolerances:
    """A tolerance set bound to a nominal vehicle: the toleranced fields in `PARAMETERS` order, their distributions
    (`kinds`, static) with inverse-CDF parameters `theta` (d, 4), nominal values, means and standard deviations."""

    names: tuple[str, ...] = dataclasses.field(metadata=dict(static=True))
    kinds: tuple[str, ...] = dataclasses.field(metadata=dict(static=True))
    theta: np.ndarray
    nominal: np.ndarray
    mean: np.ndarray
    std: np.ndarray

    @property
    def dim(self) -> int:
        return len(self.names)


def bind(tolerances: Mapping[str, Tolerance], params: Params) -> BoundTolerances:
    """Check `tolerances` against the nominal vehicle `params` and prepare them for sampling.

    Raises `ValueError` naming the field for an unknown field, a non-scalar nominal value, a cov on a zero nominal
    value, or a distribution whose support leaves the field's accepted range (6σ for normal and lognormal).
    """
    if not isinstance(tolerances, Mapping) or not tolerances:
        raise ValueError("tolerances must be a non-empty mapping of parameter names to railjax.Tolerance")
    for name, tol in tolerances.items():
        if name not in PARAMETERS:
            raise ValueError(f"unknown parameter {name!r} in tolerances; known: {', '.join(PARAMETERS)}")
        if not isinstance(tol, Tolerance):
            raise ValueError(f"tolerance of {name} must be a railjax.Tolerance, got {type(tol).__name__}")
    names = tuple(n for n in PARAMETERS if n in tolerances)
    rows = []
    for name in names:
        value = np.asarray(getattr(params, name), dtype=float)
        if value.ndim:
            raise ValueError(f"parameter {name} must be a scalar nominal value to carry a tolerance, got shape "
                             f"{value.shape}")
        rows.append((*_describe(name, tolerances[name], float(value)), float(value)))
    theta, mean, std, nominal = (np.array(c) for c in zip(*rows, strict=True))
    return BoundTolerances(names, tuple(tolerances[n].dist for n in names), theta, nominal, mean, std)


def _ppf(kind: str, theta, u):
    """Inverse CDF of one distribution at u ∈ (0, 1)."""
    p0, p1, p2, p3 = theta
    if kind == "normal":
        return p0 + p1 * ndtri(u)
    if kind == "lognormal":
        return jnp.exp(p0 + p1 * ndtri(u))
    if kind == "truncnormal":
        lo, hi = ndtr((p2 - p0) / p1), ndtr((p3 - p0) / p1)
        return jnp.clip(p0 + p1 * ndtri(lo + u * (hi - lo)), p2, p3)
    return p0 + u * (p1 - p0)  # uniform


@jax.jit
def values(bound: BoundTolerances, u) -> jax.Array:
    """The field values (n, d) of the points u (n, d) of the unit cube, column j distributed as field j."""
    return jnp.stack([_ppf(k, bound.theta[j], u[:, j]) for j, k in enumerate(bound.kinds)], axis=1)
