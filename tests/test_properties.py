"""Property tests of the solve over the wide design space of issue 6 (experiments/convergence_map.py samples the
same space): equilibrium and complementarity at converged solutions, mirror symmetry of left- and right-hand
curves, no flange force on straight uncanted track, finite outputs, batched = unbatched, and a non-finite input
that stays in its own case.

Every solve runs one compiled program of B cases (`jax.jit(railjax.solve)`, traced parameters) so that hypothesis
examples reuse it.
"""

import math

import hypothesis.extra.numpy as hnp
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import railjax

B = 16
DEFAULT = railjax.Params()
STIFFNESSES = ("primary_kx", "primary_ky", "secondary_ky", "c11", "c22", "c23")
SETTINGS = settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])

solve_batch = jax.jit(railjax.solve)
residual_batch = jax.jit(jax.vmap(railjax.residual))


def _full(params):
    """Every field as a (B,) array, so that all calls share one compiled program."""
    return jax.tree_util.tree_map(lambda v: np.broadcast_to(np.asarray(v, float), (B,)).copy(), params)


def _column(lo, hi):
    return hnp.arrays(np.float64, B, elements=st.floats(lo, hi))


@st.composite
def designs(draw, straight_uncanted=False):
    """B cases: stiffnesses ×0.3–×3 of Table 2 (K̄x = 0 or up to 3 K̄y), μ 0.1–0.6, cant −0.02–0.15 rad,
    clearance 3–12 mm, radius 100–5000 m or straight, speed 0–35 m/s. Returns (params, radius, speed)."""
    fields = {name: getattr(DEFAULT, name) * np.exp(draw(_column(math.log(0.3), math.log(3.0))))
              for name in STIFFNESSES}
    fields["secondary_kx"] = np.where(draw(hnp.arrays(bool, B)), 0.0,
                                      DEFAULT.secondary_ky * draw(_column(0.3, 3.0)))
    fields["friction"] = draw(_column(0.1, 0.6))
    fields["flange_clearance"] = draw(_column(0.003, 0.012))
    fields["cant"] = np.zeros(B) if straight_uncanted else draw(_column(-0.02, 0.15))
    radius = np.where(draw(_column(0.0, 1.0)) < 0.1, np.inf, draw(_column(100.0, 5000.0)))
    if straight_uncanted:
        radius = np.full(B, np.inf)
    return _full(DEFAULT.replace(**fields)), radius, draw(_column(0.0, 35.0))


def _unknowns(sol):
    return jnp.concatenate([sol.q, sol.flange_forces], axis=-1)


def _scales(params):
    """Residual row scales: forces by the axle load W, moments by W a (the solver's own tolerance units)."""
    W = (params.car_body_mass / 4 + params.bogie_mass / 2 + params.wheelset_mass) * params.gravity
    a = params.half_wheelbase
    return np.stack([W, W * a, W, W * a, W, W * a, W, W * a, W, W], axis=-1) * np.ones((B, 1)), W


def _case(params, i):
    return jax.tree_util.tree_map(lambda v: np.asarray(v)[i] if np.ndim(v) else v, params)


@SETTINGS
@given(designs())
def test_converged_results_are_equilibria_with_complementarity(design):
    params, radius, speed = design
    sol = solve_batch(params, radius, speed)
    ok = np.asarray(sol.converged)
    scale, W = _scales(params)
    r = np.asarray(residual_batch(_unknowns(sol), params, radius, speed)) / scale
    assert np.all(np.abs(r[ok]) < 1e-8)
    # Sect. 4.1 on each rail: gap ≥ 0, force ≥ 0 (outer: F > 0, inner: F < 0), gap · force = 0.
    c = np.asarray(params.flange_clearance)[:, None]
    position = np.asarray(sol.q)[:, [4, 6]] + np.asarray(sol.pure_rolling_offset)[:, None]
    F = np.asarray(sol.flange_forces)
    gap_outer, gap_inner = c - position, position + c
    assert np.all(gap_outer[ok] >= -1e-9 * c[ok]) and np.all(gap_inner[ok] >= -1e-9 * c[ok])
    assert np.all((gap_outer * np.maximum(F, 0))[ok] <= 1e-9 * (c * W[:, None])[ok])
    assert np.all((gap_inner * np.maximum(-F, 0))[ok] <= 1e-9 * (c * W[:, None])[ok])
    # The reported contact state and flange gap describe the same solution.
    contact = np.asarray(sol.contact)
    assert np.all(F[ok][contact[ok] == 1] >= 0) and np.all(F[ok][contact[ok] == -1] <= 0)
    assert np.allclose(np.asarray(sol.flange_gap)[ok], np.maximum(np.minimum(gap_outer, gap_inner), 0)[ok],
                       atol=1e-12)
    # F and R finite whenever converged; NaN (not a plausible number) whenever not.
    for out in (sol.derailment_force, sol.creep_force, sol.nadal_ratio):
        out = np.asarray(out)
        assert np.all(np.isfinite(out[ok])) and np.all(np.isnan(out[~ok]))
    assert np.all(np.asarray(sol.status)[ok] == railjax.Status.CONVERGED)
    assert not np.any(np.asarray(sol.safe)[~ok])


def _mirror(x):
    """M: every lateral coordinate, yaw angle and flange force changes sign."""
    return -x


@SETTINGS
@given(designs(), hnp.arrays(np.float64, (B, 10), elements=st.floats(-3.0, 3.0)))
def test_residual_of_the_mirrored_curve_is_the_mirrored_residual(design, z):
    """A left-hand curve is the right-hand one with the curvature and the cant negated (radius < 0 in `residual`):
    the force rows change sign exactly; the complementarity rows (a box Fischer–Burmeister function, not odd)
    change sign wherever they are not zero, so their zero set, the contact law, is mirrored too."""
    params, radius, speed = design
    mirrored = params.replace(cant=-params.cant)
    scale, _ = _scales(params)
    c = np.asarray(params.flange_clearance)[:, None]
    x = z * np.concatenate([np.broadcast_to(c, (B, 8)), scale[:, 8:]], axis=1)  # within a few clearances
    r = np.asarray(residual_batch(x, params, radius, speed)) / scale
    rm = np.asarray(residual_batch(_mirror(x), mirrored, -radius, speed)) / scale
    np.testing.assert_allclose(rm[:, :8], -r[:, :8], rtol=1e-10, atol=1e-12)
    clear = np.abs(r[:, 8:]) > 1e-9
    assert np.all(np.sign(rm[:, 8:])[clear] == -np.sign(r[:, 8:])[clear])


residual_one = jax.jit(railjax.residual)
jacobian_one = jax.jit(jax.jacfwd(railjax.residual))


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(designs())
def test_mirrored_problem_solved_independently_gives_the_mirrored_solution(design):
    """Solve the left-hand curve with scipy's Levenberg–Marquardt on `railjax.residual` from x = 0: it finds M x*,
    the same derailment and creep forces."""
    params, radius, speed = design
    sol = solve_batch(params, radius, speed)
    scale, W = _scales(params)
    for i in np.flatnonzero(np.asarray(sol.converged))[:6]:
        p = _case(params, i)
        pm, rm = p.replace(cant=-p.cant), -radius[i]
        c = float(p.flange_clearance)
        xs = np.array([c] * 8 + [W[i]] * 2)
        found = scipy.optimize.root(
            lambda z: np.asarray(residual_one(z * xs, pm, rm, speed[i])) / scale[i], np.zeros(10),
            jac=lambda z: np.asarray(jacobian_one(z * xs, pm, rm, speed[i])) * xs / scale[i][:, None],
            method="lm", options=dict(xtol=1e-14, ftol=1e-14))
        x_star = np.asarray(_unknowns(sol)[i])
        # The mirrored solution solves the mirrored problem ...
        mirrored_root = np.asarray(residual_one(_mirror(x_star), pm, rm, speed[i])) / scale[i]
        assert np.max(np.abs(mirrored_root)) < 1e-9
        x = found.x * xs
        if np.max(np.abs(np.asarray(residual_one(x, pm, rm, speed[i])) / scale[i])) >= 1e-9:
            continue  # ... and where LM from x = 0 converges (it can stall: a nonsmooth merit), it is the same root
        # ᾱ* (index 1) is a gauge when K̄x = 0 and zero in both solutions.
        np.testing.assert_allclose(x[2:8], _mirror(x_star)[2:8], atol=1e-9 * c)
        np.testing.assert_allclose(x[8:], _mirror(x_star)[8:], atol=1e-6 * W[i])
        assert abs(np.max(np.abs(x[8:])) - float(sol.derailment_force[i])) <= 1e-6 * W[i]


@SETTINGS
@given(designs(straight_uncanted=True))
def test_no_flange_force_on_straight_uncanted_track(design):
    params, radius, speed = design
    sol = solve_batch(params, radius, speed)
    assert np.all(np.asarray(sol.converged))
    _, W = _scales(params)
    assert np.all(np.asarray(sol.derailment_force) <= 1e-9 * W)
    assert np.all(np.asarray(sol.creep_force) <= 1e-9 * W)
    assert np.all(np.abs(np.asarray(sol.q)[:, 2:]) <= 1e-9)
    assert np.all(np.asarray(sol.contact) == 0)


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(designs())
def test_batched_equals_unbatched(design):
    params, radius, speed = design
    batched = solve_batch(params, radius, speed)
    for i in range(4):
        one = railjax.solve(_case(params, i), radius=radius[i], speed=speed[i])
        for name in ("status", "contact", "converged", "in_domain"):
            assert np.array_equal(np.asarray(getattr(one, name)), np.asarray(getattr(batched, name))[i])
        # A scalar parameter and its batch copy compile to different programs: equal to rounding (forces to
        # 1e-9 N, about 1e-14 of the wheel load).
        for name, atol in (("q", 1e-12), ("flange_forces", 1e-9), ("derailment_force", 1e-9), ("creep_force", 1e-9),
                           ("creep_forces", 1e-9), ("nadal_ratio", 1e-12)):
            np.testing.assert_allclose(np.asarray(getattr(one, name)), np.asarray(getattr(batched, name))[i],
                                       rtol=1e-9, atol=atol, err_msg=name)


def _fixed_design():
    rng = np.random.default_rng(6)
    fields = {name: getattr(DEFAULT, name) * rng.uniform(0.5, 2.0, B) for name in STIFFNESSES}
    params = _full(DEFAULT.replace(**fields, friction=rng.uniform(0.15, 0.5, B), cant=rng.uniform(0.0, 0.1, B)))
    return params, rng.uniform(150.0, 1500.0, B), rng.uniform(5.0, 30.0, B)


@pytest.mark.parametrize("where, value", [
    ("friction", np.nan), ("primary_ky", np.inf), ("cant", -np.inf), ("primary_kz", np.nan),
    ("radius", np.nan), ("speed", np.inf), ("speed", np.nan),
])
def test_non_finite_input_stays_in_its_own_case(where, value):
    """Inside `jit` no validation runs: a NaN or inf in case k is reported by its status and leaves every other
    case bit-identical, even in a field that the residual does not read."""
    params, radius, speed = _fixed_design()
    k = 5
    if where == "radius":
        radius = radius.copy()
        radius[k] = value
    elif where == "speed":
        speed = speed.copy()
        speed[k] = value
    else:
        column = getattr(params, where).copy()
        column[k] = value
        params_bad = params.replace(**{where: column})
    clean = solve_batch(params, *_fixed_design()[1:])
    bad = solve_batch(params if where in ("radius", "speed") else params_bad, radius, speed)
    assert int(bad.status[k]) == railjax.Status.NONFINITE and not bool(bad.converged[k])
    assert np.isnan(float(bad.derailment_force[k])) and np.isnan(float(bad.creep_force[k]))
    others = np.arange(B) != k
    assert np.all(np.asarray(clean.converged)[others])
    for a, b in zip(jax.tree_util.tree_leaves(clean), jax.tree_util.tree_leaves(bad), strict=True):
        assert np.array_equal(np.asarray(a)[others], np.asarray(b)[others], equal_nan=True)
