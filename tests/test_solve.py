"""The public solve: Table 3, the 36-case grid, solver cross-checks, batching, closed-form limits, bad input."""

import jax
import numpy as np
import pytest
import scipy.optimize
from helpers import assert_close

import railjax
from railjax._validation import TABLE3, table3

P = railjax.Params()
RADII = np.linspace(150.0, 1000.0, 6)
SPEEDS = np.linspace(5.0, 25.0, 6)


@pytest.fixture(scope="module")
def grid():
    """The 36-case grid of issue 2 (radius 150–1000 m × speed 5–25 m/s), batched by broadcasting."""
    return railjax.solve(P, radius=RADII[:, None], speed=SPEEDS[None, :])


X_SCALE = np.array([1e-2, 1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e5, 1e5])  # m, rad, N


def unknowns(sol):
    return np.concatenate([np.asarray(sol.q), np.asarray(sol.flange_forces)], axis=-1)


def test_table3_within_five_percent():
    result = table3()
    assert result["converged"] and result["within_tolerance"]
    assert abs(result["railjax"]["derailment_force"] / TABLE3["paper"]["derailment_force"] - 1) < 0.05
    assert abs(result["railjax"]["creep_force"] / TABLE3["paper"]["creep_force"] - 1) < 0.05


def test_grid_converges_everywhere(grid):
    assert grid.derailment_force.shape == (6, 6)
    assert np.all(grid.converged), np.asarray(grid.status)
    assert np.all(np.isfinite(grid.derailment_force)) and np.all(np.isfinite(grid.creep_force))
    assert np.all(grid.residual_norm < 1e-10)


def test_flange_force_falls_with_radius(grid):
    """Tighter curves need more flange force: F decreases monotonically with Rc at every speed."""
    assert np.all(np.diff(np.asarray(grid.derailment_force), axis=0) < 0)


def test_complementarity(grid):
    F = np.asarray(grid.flange_forces)
    gap = np.asarray(grid.flange_gap)
    contact = np.asarray(grid.contact)
    assert np.all(gap >= 0)
    assert np.all(np.abs(F * gap) < 1e-6)  # N·m: force only where the gap is closed
    assert np.all(np.where(contact == 1, F > 0, True)) and np.all(np.where(contact == -1, F < 0, True))
    assert np.all(np.where(contact == 0, np.abs(F) < 1e-6, True))
    assert np.all(contact[:, :, 0] == 1)  # the leading wheelset flanges on the outer rail in every case


def test_newton_matches_broyden(grid):
    broyden = railjax.solve(P, radius=RADII[:, None], speed=SPEEDS[None, :], method="broyden")
    assert np.all(broyden.converged)
    np.testing.assert_allclose(broyden.derailment_force, grid.derailment_force, rtol=1e-8)
    np.testing.assert_allclose(broyden.creep_force, grid.creep_force, rtol=1e-8)


def test_newton_matches_scipy(grid):
    """scipy's MINPACK hybrid method on the same residual, one case at a time from q = 0."""
    residual = jax.jit(railjax.residual)
    jacobian = jax.jit(jax.jacfwd(railjax.residual))
    x_scale = X_SCALE
    for i in (0, 2, 5):
        for j in (0, 3, 5):
            r, v = RADII[i], SPEEDS[j]
            ref = scipy.optimize.root(
                lambda z: np.asarray(residual(z * x_scale, P, r, v)) / 1e5, np.zeros(10),
                jac=lambda z: np.asarray(jacobian(z * x_scale, P, r, v)) * x_scale / 1e5, method="hybr",
                options=dict(xtol=1e-13))
            assert ref.success
            assert_close(ref.x * x_scale, unknowns(grid)[i, j], rtol=1e-7, atol=1e-10 * x_scale)


def test_batch_equals_loop(grid):
    for i, j in ((0, 0), (3, 4), (5, 5)):
        one = railjax.solve(P, radius=RADII[i], speed=SPEEDS[j])
        assert_close(unknowns(one), unknowns(grid)[i, j], rtol=1e-12, atol=1e-14 * X_SCALE)
        assert one.derailment_force.shape == ()


def test_parameter_arrays_broadcast(grid):
    """A Params field may be a batch too: the friction array broadcasts against radius."""
    friction = np.full(6, P.friction)
    sol = railjax.solve(P.replace(friction=friction), radius=RADII[:, None], speed=SPEEDS[None, :])
    np.testing.assert_allclose(sol.derailment_force, grid.derailment_force, rtol=1e-12)


def test_straight_uncanted_track_has_no_flange_force():
    sol = railjax.solve(P.replace(cant=0.0), radius=np.inf, speed=20.0)
    assert bool(sol.converged)
    assert abs(float(sol.derailment_force)) <= 1e-12 * float(sol.wheel_load)  # zero to the solver's tolerance
    np.testing.assert_allclose(sol.q, 0.0, atol=1e-15)
    assert float(sol.pure_rolling_offset) == 0.0


def test_iteration_cap_is_reported_not_hidden():
    sol = railjax.solve(P, radius=280.0, speed=13.0, max_steps=2)
    assert not bool(sol.converged) and int(sol.status) == railjax.Status.MAX_STEPS
    assert np.isnan(sol.derailment_force) and np.isnan(sol.creep_force) and not bool(sol.safe)


@pytest.mark.parametrize("kwargs, match", [
    (dict(radius=0.0), "radius"),
    (dict(radius=-280.0), "radius"),
    (dict(speed=-1.0), "speed"),
    (dict(speed=np.nan), "speed"),
    (dict(speed=np.inf), "speed"),
    (dict(params=P.replace(friction=1.2)), "friction"),
    (dict(params=P.replace(friction=0.0)), "friction"),
    (dict(params=P.replace(primary_ky=-1.0)), "primary_ky"),
    (dict(params=P.replace(flange_clearance=-0.001)), "flange_clearance"),
    (dict(params=P.replace(wheelset_mass=np.array([1190.0, np.nan]))), "wheelset_mass"),
    (dict(model="nope"), "model"),
    (dict(method="nope"), "method"),
])
def test_bad_input_names_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        railjax.solve(**{"radius": 280.0, "speed": 13.0, **kwargs})


def test_unknown_parameter_name():
    with pytest.raises(ValueError, match="unknown parameter 'frction'"):
        P.replace(frction=0.3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(rtol=0.0), "rtol"), (dict(atol=np.inf), "atol"), (dict(atol=2.0), "atol"),
    (dict(max_steps=0), "max_steps"), (dict(max_steps=2.5), "max_steps"),
])
def test_bad_solver_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        railjax.solve(P, **kwargs)
