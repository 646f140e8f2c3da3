"""Vehicle and track parameters of the quarter-vehicle model, in SI units.

Every field carries its unit, the paper's symbol, its meaning and the source of its default in the field
metadata; the CLI (`railjax params`), the file readers and the plots read them from there.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import numpy as np

__all__ = ["Params", "PARAMETERS", "check_params", "parameter_info"]


def _field(default, unit, symbol, meaning, source, low=None, high=None, low_open=False, high_open=False):
    meta = dict(unit=unit, symbol=symbol, meaning=meaning, source=source, low=low, high=high,
                low_open=low_open, high_open=high_open)
    return dataclasses.field(default=default, metadata=meta)


_T2 = "Table 2 of the paper (He & McPhee's vehicle)"
_HK = ("Hertz contact + Kalker's linear theory (Kalker 1990, Table E.3) for the default vehicle: N = W/2 = 53.6 kN, "
       "r0, R, R′, E, ν as here (railjax.creep_coefficients; experiments/creep_coefficients.py), 3 digits")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Params:
    """Design parameters of one vehicle on one track. Any field may hold an array (a batch of designs).

    Defaults are the paper's Table 2 plus a documented value for every input the paper does not give
    (`railjax params` lists them with their sources; `docs/model.md` explains each choice).
    """

    car_body_mass: Any = _field(32820.0, "kg", "M̄", "car body mass", _T2, 0.0, None, True)
    bogie_mass: Any = _field(3072.0, "kg", "M", "bogie frame mass", _T2, 0.0, None, True)
    wheelset_mass: Any = _field(1190.0, "kg", "m + m̂", "wheelset mass with its axle boxes", _T2, 0.0, None, True)
    primary_kx: Any = _field(3.15e7, "N/m", "K_x", "primary suspension longitudinal stiffness (per spring)", _T2,
                             0.0, None)
    primary_ky: Any = _field(3.96e6, "N/m", "K_y", "primary suspension lateral stiffness (per spring)", _T2,
                             0.0, None, True)
    primary_kz: Any = _field(2.1e6, "N/m", "K_z", "primary suspension vertical stiffness (per spring); "
                             "does not enter the lateral quasi-static model", _T2, 0.0, None)
    secondary_kx: Any = _field(0.0, "N/m", "K̄_x", "secondary suspension longitudinal stiffness (per spring)", _T2,
                               0.0, None)
    secondary_ky: Any = _field(1.97e5, "N/m", "K̄_y", "secondary suspension lateral stiffness (per spring)", _T2,
                               0.0, None, True)
    secondary_kz: Any = _field(6.87e5, "N/m", "K̄_z", "secondary suspension vertical stiffness (per spring); "
                               "does not enter the lateral quasi-static model", _T2, 0.0, None)
    half_gauge: Any = _field(0.75, "m", "e0", "half the distance between the wheel–rail contact points", _T2,
                             0.0, None, True)
    wheel_radius: Any = _field(0.356, "m", "r0", "nominal wheel rolling radius", _T2, 0.0, None, True)
    conicity: Any = _field(0.1, "-", "γe", "effective conicity of the wheel–rail pair", _T2, 0.0, 1.0, True)
    cone_angle: Any = _field(0.05, "rad", "γ0", "contact angle (cone angle) of the wheel tread in the "
                             "centred position", "assumption: the 1:20 conical tread (UIC 510-2)", 0.0, 0.5, True)
    wheel_profile_radius: Any = _field(
        0.6281384043465827, "m", "R", "transverse radius of the (concave) wheel tread profile",
        "computed from γe = 0.1, γ0 = 0.05 and R′ = 0.30 m by the formula under Eq. 2", 0.0, None, True)
    rail_profile_radius: Any = _field(0.30, "m", "R′", "transverse radius of the (convex) rail crown",
                                      "the 300 mm crown radius of the UIC 60 rail head (EN 13674-1)", 0.0, None, True)
    half_wheelbase: Any = _field(1.04, "m", "a", "half the bogie wheelbase", _T2, 0.0, None, True)
    bogie_half_spacing: Any = _field(8.23, "m", "Ā", "half the distance between the bogie centres", _T2,
                                     0.0, None, True)
    primary_half_spacing: Any = _field(0.813, "m", "d", "half the lateral spacing of the primary springs", _T2,
                                       0.0, None, True)
    secondary_half_spacing: Any = _field(0.58, "m", "d̄", "half the lateral spacing of the secondary springs", _T2,
                                         0.0, None, True)
    c11: Any = _field(9.42e6, "N", "C11", "Kalker longitudinal creep coefficient", _HK, 0.0, None, True)
    c22: Any = _field(7.86e6, "N", "C22", "Kalker lateral creep coefficient", _HK, 0.0, None, True)
    c23: Any = _field(1.51e4, "N·m", "C23", "Kalker spin creep coefficient", _HK, 0.0, None)
    friction: Any = _field(0.2275, "-", "μ", "wheel–rail friction coefficient",
                           "calibrated with flange_clearance against Table 3 (experiments/calibrate_table3.py)",
                           0.0, 1.0, True, True)
    flange_clearance: Any = _field(0.00725, "m", "c", "lateral flangeway clearance per side, centred wheelset",
                                   "calibrated with friction against Table 3 (experiments/calibrate_table3.py)",
                                   0.0, 0.05, True)
    flange_angle: Any = _field(math.radians(70.0), "rad", "θmax", "maximum flange contact angle (Nadal, Eq. 16)",
                               "the usual 70° flange (EN 14363; Nadal limit with μ)", 0.0, math.pi / 2, True, True)
    cant: Any = _field(0.0615, "rad", "δ", "track cant (superelevation angle)",
                       "assumption: balance cant V²/(g Rc) of Table 3's operating point (13 m/s, 280 m), ≈ 92 mm "
                       "on standard gauge", -0.25, 0.25)
    gravity: Any = _field(9.81, "m/s²", "g", "gravitational acceleration", "standard value", 0.0, None, True)
    youngs_modulus: Any = _field(2.1e11, "Pa", "E", "Young's modulus of wheel and rail steel",
                                 "rail steel, EN 13674-1", 0.0, None, True)
    poisson_ratio: Any = _field(0.3, "-", "ν", "Poisson's ratio of wheel and rail steel", "steel", 0.0, 0.5,
                                False, True)

    def replace(self, **changes) -> Params:
        """A copy with some fields changed (names are checked)."""
        unknown = set(changes) - set(PARAMETERS)
        if unknown:
            raise ValueError(f"unknown parameter {sorted(unknown)[0]!r}; known: {', '.join(PARAMETERS)}")
        return dataclasses.replace(self, **changes)


PARAMETERS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Params))


def parameter_info(name: str) -> dict:
    """The metadata (unit, symbol, meaning, source, bounds) and default of one `Params` field."""
    for f in dataclasses.fields(Params):
        if f.name == name:
            return dict(f.metadata, name=name, default=f.default)
    raise ValueError(f"unknown parameter {name!r}; known: {', '.join(PARAMETERS)}")


def accepted_range(name: str) -> str:
    """The accepted range of a field, written as an interval with its unit."""
    info = parameter_info(name)
    lo = "-inf" if info["low"] is None else f"{info['low']:g}"
    hi = "inf" if info["high"] is None else f"{info['high']:g}"
    left = "(" if info["low_open"] or info["low"] is None else "["
    right = ")" if info["high_open"] or info["high"] is None else "]"
    unit = "" if info["unit"] == "-" else f" {info['unit']}"
    return f"{left}{lo}, {hi}{right}{unit}"


def real_array(value) -> np.ndarray:
    """`value` as a float array; `TypeError` unless it holds real numbers (not strings, booleans, dates, complex)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{arr.dtype} is not a real number type")
    return arr.astype(float)


def out_of_range(values: np.ndarray, info: dict) -> np.ndarray:
    bad = ~np.isfinite(values)
    if info["low"] is not None:
        bad |= values <= info["low"] if info["low_open"] else values < info["low"]
    if info["high"] is not None:
        bad |= values >= info["high"] if info["high_open"] else values > info["high"]
    return bad


def check_vehicle(params: Params | None, hint: str = "") -> Params:
    """One vehicle: `params` (the default vehicle when None) checked, with every field a scalar; `hint` ends the
    message for an array field (how the caller batches instead)."""
    params = Params() if params is None else params
    check_params(params)
    shaped = [name for name in PARAMETERS if np.ndim(getattr(params, name))]
    if shaped:
        raise ValueError(f"params must be one vehicle, but params.{shaped[0]} is an array of shape "
                         f"{np.shape(getattr(params, shaped[0]))}{hint}")
    return params


def check_params(params: Params) -> None:
    """Raise `ValueError` naming the first field outside its accepted range (or not a real number).

    Leaves that are JAX tracers (inside `jit`/`grad`) are not checked: the solver reports such cases through
    its status instead.
    """
    if not isinstance(params, Params):
        raise ValueError(f"params must be a railjax.Params, got {type(params).__name__}")
    for f in dataclasses.fields(Params):
        value = getattr(params, f.name)
        if isinstance(value, jax.core.Tracer):
            continue
        try:
            arr = real_array(value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"parameter {f.name} must be a real number in {accepted_range(f.name)}, "
                             f"got {value!r}") from None
        bad = out_of_range(arr, f.metadata)
        if bad.any():
            first = arr[bad].flat[0] if arr.ndim else arr
            raise ValueError(f"parameter {f.name} = {first:g} is outside its accepted range "
                             f"{accepted_range(f.name)}")
    R, Rp = (getattr(params, n) for n in ("wheel_profile_radius", "rail_profile_radius"))
    if not any(isinstance(v, jax.core.Tracer) for v in (R, Rp)) and np.any(np.asarray(R) <= np.asarray(Rp)):
        raise ValueError("parameter wheel_profile_radius must exceed rail_profile_radius (R > R′, a concave "
                         "tread on a convex rail crown)")
    e0, r0, g0 = (getattr(params, n) for n in ("half_gauge", "wheel_radius", "cone_angle"))
    if not any(isinstance(v, jax.core.Tracer) for v in (e0, r0, g0)) and np.any(
            np.asarray(e0) <= np.asarray(r0) * np.asarray(g0)):
        raise ValueError("parameter cone_angle must satisfy half_gauge > wheel_radius · cone_angle (χ of Eq. 10 "
                         "is finite)")
