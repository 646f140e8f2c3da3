"""`sweep`: the equilibrium over a labelled grid of radii, speeds and `Params` fields, in chunks of bounded
memory, on every local device or on a Dask cluster."""

import dataclasses
import functools
from typing import Any

import jax.numpy as jnp
import numpy as np

from ._batching import map_cases
from ._contact_mechanics import contact_parameters
from ._params import PARAMETERS, Params, check_params, check_vehicle, parameter_info
from ._solution import Solution
from ._solve import _TOLERANCE, _check_operating_point, _check_options, kernel_for, solve

OPERATING_POINT = {"radius": ("m", "curve radius Rc (inf: straight track)"), "speed": ("m/s", "vehicle speed V")}
"""The inputs of a case besides the `Params` fields: name -> (unit, meaning)."""

INPUTS: tuple[str, ...] = (*OPERATING_POINT, *PARAMETERS)


def input_unit(name: str) -> str:
    """The SI unit of an input (`radius`, `speed` or a `Params` field)."""
    return OPERATING_POINT[name][0] if name in OPERATING_POINT else parameter_info(name)["unit"]


OUTPUTS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Solution))

_TRAILING_DIMS = {"q": ("coordinate",), "flange_forces": ("wheelset",), "creep_forces": ("component", "wheelset",
                  "wheel"), "contact": ("wheelset",), "flange_gap": ("wheelset",)}


def output_dims(name: str, ndim: int) -> tuple[str, ...]:
    """Names of the per-case dimensions of a `Solution` field (e.g. `wheelset` for the flange forces)."""
    return _TRAILING_DIMS.get(name, tuple(f"{name}_dim{k}" for k in range(ndim)))[:ndim]


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """A `Solution` over a labelled grid.

    - `axes`: swept input name (`radius`, `speed` or a `Params` field) -> its values, in the order of the
      solution's leading dimensions.
    - `fixed`: every other input -> its scalar value (SI units), so the result says which vehicle it holds.
    - `solution`: the `Solution`, numpy arrays of shape `shape` + the field's own dimensions; fields left out by
      `sweep(outputs=...)` are None.
    - `options`: the keyword options of the solve (`model`, `method`, `rtol`, `atol`, `max_steps`,
      `creep_coefficients`); empty when read from a CSV file, which does not record them.
    """

    axes: dict[str, np.ndarray]
    fixed: dict[str, float]
    solution: Solution
    options: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def params(self) -> Params:
        """The fixed vehicle (swept fields at their `Params` default); needs every field in `fixed`."""
        missing = [n for n in PARAMETERS if n not in self.fixed and n not in self.axes]
        if missing:
            raise ValueError(f"this sweep does not record parameter {missing[0]} (read from CSV?)")
        return Params(**{n: self.fixed[n] for n in PARAMETERS if n in self.fixed})

    def to_xarray(self):
        """An `xarray.Dataset`: one variable per kept `Solution` field over the named axes, units and meanings
        as attributes, the fixed inputs as attributes `fixed_<name>`. Needs the `xarray` extra."""
        import xarray as xr

        coords = {name: (name, values, dict(units=input_unit(name))) for name, values in self.axes.items()}
        data = {}
        for f in dataclasses.fields(Solution):
            value = getattr(self.solution, f.name)
            if value is not None:
                dims = (*self.axes, *output_dims(f.name, value.ndim - len(self.axes)))
                data[f.name] = (dims, value, dict(units=f.metadata["unit"], long_name=f.metadata["meaning"]))
        attrs = {f"fixed_{name}": value for name, value in self.fixed.items()}
        attrs.update({f"option_{name}": value for name, value in self.options.items()})
        attrs.update(axes=" ".join(self.axes), source="railjax.sweep")
        return xr.Dataset(data, coords=coords, attrs=attrs)


@dataclasses.dataclass(frozen=True)
class _GridCases:
    """The inputs of cases `start … stop − 1` of the grid, in C order (the last axis fastest)."""

    axes: tuple[tuple[str, np.ndarray], ...]
    fixed: tuple[tuple[str, float], ...]
    hertz_kalker: bool

    def __call__(self, start: int, stop: int):
        shape = tuple(len(v) for _, v in self.axes)
        index = np.unravel_index(np.arange(start, stop), shape)
        dtype = jnp.result_type(float)
        columns = {name: np.asarray(value, dtype) for name, value in self.fixed}  # scalars: shared by the chunk
        columns.update({name: values.astype(dtype)[i] for (name, values), i in zip(self.axes, index, strict=True)})
        columns.update({name: np.broadcast_to(columns[name], stop - start) for name in OPERATING_POINT})
        params = Params(**{name: columns[name] for name in PARAMETERS})
        if self.hertz_kalker:
            params = contact_parameters(params)
        return params, columns["radius"], columns["speed"]


def _keep(solution: Solution, names: tuple[str, ...]) -> Solution:
    return dataclasses.replace(solution, **{name: None for name in OUTPUTS if name not in names})


def _split_inputs(params: Params, values: dict[str, Any]):
    """Swept axes (1-d values) and fixed scalars of every input, checked."""
    axes, fixed = {}, {name: float(np.asarray(getattr(params, name))) for name in PARAMETERS}
    for name, value in values.items():
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number or a 1-d sequence of numbers, got {value!r}") from None
        if arr.ndim > 1 or arr.size == 0:
            raise ValueError(f"{name} must be a number or a non-empty 1-d sequence, got shape {arr.shape}")
        if name in OPERATING_POINT:
            _check_operating_point(**{"radius": 1.0, "speed": 0.0, name: arr})
        else:
            check_params(params.replace(**{name: arr}))
        if arr.ndim:
            axes[name] = arr
            fixed.pop(name, None)
        else:
            fixed[name] = float(arr)
    return axes, fixed


_SOLVE = solve.__kwdefaults__  # the options default as in `railjax.solve`, so that both share a compiled program


def sweep(params: Params | None = None, *, radius=280.0, speed=13.0, model: str = _SOLVE["model"],
          method: str = _SOLVE["method"], rtol: float = _SOLVE["rtol"], atol: float = _SOLVE["atol"],
          max_steps: int = _SOLVE["max_steps"], creep_coefficients: str = _SOLVE["creep_coefficients"],
          outputs: tuple[str, ...] | None = None, chunk_size: int | None = None, progress: bool = False,
          client=None, **axes) -> SweepResult:
    """The equilibrium (`railjax.solve`) on every point of a grid over `radius`, `speed` and any `Params` fields.

    **Arguments:**
    - `params`: the vehicle (default when None); its fields must be scalars.
    - `radius`, `speed` and keyword arguments named after `Params` fields (`friction=np.linspace(0.15, 0.45, 7)`):
      a 1-d sequence makes an axis of the grid, a scalar a fixed value. Axes are ordered radius, speed, then
      the fields in the order given.
    - `model`, `method`, `rtol`, `atol`, `max_steps`, `creep_coefficients`: as for `railjax.solve`.
    - `outputs`: the `Solution` fields to keep (all when None); for 10⁸ cases keep a few scalars.
    - `chunk_size`: cases per compiled call (memory is bounded by it, not by the grid size).
    - `progress`: draw a progress bar on stderr.
    - `client`: a `dask.distributed.Client` to run the chunks on its workers (the `dask` extra).

    **Returns:** a `SweepResult`; `result.solution.nadal_ratio[i, j]` belongs to `radius[i]`, `speed[j]`.
    The numbers do not depend on the chunk size, the device count or the workers.
    """
    params = check_vehicle(params, "; pass the field's values as a keyword to sweep it")
    _check_options(model, method, creep_coefficients)
    keep = OUTPUTS if outputs is None else (outputs,) if isinstance(outputs, str) else tuple(outputs)
    unknown = [name for name in keep if name not in OUTPUTS]
    if unknown:
        raise ValueError(f"unknown output {unknown[0]!r}; known: {', '.join(OUTPUTS)}")
    for name in axes:
        if name not in PARAMETERS:
            raise ValueError(f"unknown parameter {name!r}; known: radius, speed, {', '.join(PARAMETERS)}")
    grid, fixed = _split_inputs(params, {"radius": radius, "speed": speed, **axes})
    cases = _GridCases(tuple(grid.items()), tuple(fixed.items()), creep_coefficients == "hertz-kalker")
    shape = tuple(len(v) for v in grid.values())
    rtol = _TOLERANCE["float64"] if rtol is None else rtol  # the defaults of `railjax.solve` in float64
    atol = _TOLERANCE["float64"] if atol is None else atol
    static = dict(model=model, method=method, rtol=rtol, atol=atol, max_steps=max_steps)
    kernel, fallback = kernel_for(method)
    flat = map_cases(kernel, cases, int(np.prod(shape)), static=static, chunk_size=chunk_size, fallback=fallback,
                     select=functools.partial(_keep, names=keep), client=client, progress=progress)
    solution = Solution(**{name: None if (v := getattr(flat, name)) is None else v.reshape(shape + v.shape[1:])
                           for name in OUTPUTS})
    return SweepResult(axes=grid, fixed=fixed, solution=solution,
                       options=dict(static, creep_coefficients=creep_coefficients))
