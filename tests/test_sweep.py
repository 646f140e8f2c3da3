"""Labelled sweeps (`railjax.sweep`). Grids of at most 8 cases, or chunks of 8, share one compiled program."""

import dataclasses
import functools
import pickle

import numpy as np
import pytest

import railjax
from railjax import _batching
from railjax._solve import _solve_flat
from railjax._sweep import OUTPUTS, _GridCases, _keep

RADIUS, SPEED, FRICTION = np.array([180.0, 900.0]), np.array([8.0, 21.0]), np.array([0.2, 0.35])


@pytest.fixture(scope="module")
def grid():
    return railjax.sweep(radius=RADIUS, speed=SPEED, friction=FRICTION)


def _same(a, b):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_axes_are_named_in_order_and_match_solve(grid):
    assert list(grid.axes) == ["radius", "speed", "friction"] and grid.shape == (2, 2, 2)
    _same(grid.axes["friction"], FRICTION)
    assert "friction" not in grid.fixed and grid.fixed["cant"] == railjax.Params().cant
    assert grid.options["model"] == "paper"
    ref = railjax.solve(railjax.Params().replace(friction=FRICTION[None, None, :]), RADIUS[:, None, None],
                        SPEED[None, :, None])
    for name in OUTPUTS:
        value = getattr(grid.solution, name)
        assert isinstance(value, np.ndarray) and value.shape == np.shape(getattr(ref, name)), name
        _same(value, getattr(ref, name))
    assert grid.solution.converged.all()


def test_grid_index_survives_chunk_boundaries(grid):
    """12 cases in chunks of 8: each grid point holds its own case, as solved alone."""
    radius, speed = np.array([150.0, 400.0, 1400.0]), np.array([2.0, 9.0, 16.0, 24.0])
    result = railjax.sweep(radius=radius, speed=speed, chunk_size=8, outputs=("derailment_force", "nadal_ratio"))
    assert result.solution.q is None and result.solution.converged is None
    for i, r in enumerate(radius):
        for j, v in enumerate(speed):
            alone = railjax.solve(radius=r, speed=v)
            _same(result.solution.derailment_force[i, j], alone.derailment_force)
            _same(result.solution.nadal_ratio[i, j], alone.nadal_ratio)


def test_options_default_as_in_solve(grid):
    """The sweep's options are `solve`'s float64 defaults (tolerances None there mean 1e-10 in float64)."""
    expected = {k: v for k, v in railjax.solve.__kwdefaults__.items() if k != "dtype"}
    expected.update({k: 1e-10 for k in ("rtol", "atol") if expected[k] is None})
    assert {k: grid.options[k] for k in expected} == expected


def test_scalars_are_fixed_values_not_axes(grid):
    result = railjax.sweep(radius=RADIUS, speed=13.0, friction=0.35, outputs="nadal_ratio")
    assert list(result.axes) == ["radius"] and result.fixed["speed"] == 13.0 and result.fixed["friction"] == 0.35
    _same(result.solution.nadal_ratio, railjax.solve(railjax.Params().replace(friction=0.35), RADIUS,
                                                     13.0).nadal_ratio)
    assert result.params.friction == 0.35


def test_physics_tighter_curve_higher_flange_force(grid):
    """On the outer rail, a tighter curve needs a larger flange force to steer the bogie (Eq. 12)."""
    F = grid.solution.derailment_force
    assert (F[0] > F[1]).all()
    assert (grid.solution.nadal_limit[..., 0] > grid.solution.nadal_limit[..., 1]).all()  # Eq. 16: μ lowers it


def test_hertz_kalker_coefficients_go_through_the_grid(grid):
    result = railjax.sweep(radius=RADIUS, speed=SPEED, creep_coefficients="hertz-kalker", outputs="creep_force")
    ref = railjax.solve(radius=RADIUS[:, None], speed=SPEED[None, :], creep_coefficients="hertz-kalker")
    _same(result.solution.creep_force, ref.creep_force)
    assert result.options["creep_coefficients"] == "hertz-kalker"


@pytest.mark.parametrize("kwargs, match", [
    (dict(frction=[0.2, 0.3]), "unknown parameter 'frction'"),
    (dict(friction=[0.2, 1.5]), "friction"),
    (dict(radius=[100.0, -5.0]), "radius"),
    (dict(speed=[[1.0, 2.0]]), "speed must be a number or a non-empty 1-d"),
    (dict(primary_ky=[]), "primary_ky"),
    (dict(outputs=("nadal_ratio", "bogus")), "unknown output 'bogus'"),
    (dict(model="nope"), "model must be one of"),
    (dict(chunk_size=0), "chunk_size"),
    (dict(params=railjax.Params().replace(friction=np.array([0.2, 0.3]))), "params.friction is an array"),
])
def test_bad_input_names_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        railjax.sweep(**kwargs)


def test_to_xarray_names_dimensions_and_units(grid):
    pytest.importorskip("xarray")
    ds = grid.to_xarray()
    assert ds["nadal_ratio"].dims == ("radius", "speed", "friction")
    assert ds["flange_forces"].dims == ("radius", "speed", "friction", "wheelset")
    assert ds["radius"].attrs["units"] == "m" and ds["speed"].attrs["units"] == "m/s"
    assert ds["derailment_force"].attrs["units"] == "N"
    _same(ds["creep_force"].sel(radius=900.0, speed=8.0, friction=0.35), grid.solution.creep_force[1, 0, 1])
    assert ds.attrs["fixed_cant"] == railjax.Params().cant


def test_a_chunk_pickles_with_its_kernel_by_reference():
    """A Dask worker must get the very kernel function, so that it compiles it once and not per chunk."""
    cases = _GridCases((("radius", RADIUS),), (("speed", 10.0),) + tuple(
        (n, float(getattr(railjax.Params(), n))) for n in railjax.PARAMETERS), False)
    task = _batching._ChunkTask(_solve_flat, (("model", "paper"),), cases,
                                functools.partial(_keep, names=("nadal_ratio",)), 2, 8)
    back = pickle.loads(pickle.dumps(task))
    assert back.fn is _solve_flat and back.select.func is _keep
    params, radius, speed = back.make_inputs(0, 2)
    _same(radius, RADIUS)
    _same(speed, [10.0, 10.0])
    assert dataclasses.asdict(params)["cant"].shape == ()  # a fixed value stays a scalar shared by the chunk
