"""The root finder: agreement with scipy.optimize.root, Broyden against Newton, the convergence criteria, the
restarts, the work queue that batches it, honest statuses, and float32 against float64."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import railjax
from railjax import _solver
from railjax._solution import contact_state
from railjax._solve import _scales, _starts
from railjax._solver import Status, find_root

P = railjax.Params()
RNG = np.random.default_rng(11)

# Curves from sharp to straight, standstill to fast, and low friction: free wheelsets, flange contact on the outer
# rail, the trailing wheelset on the inner rail, deep creep saturation.
GRID_RADIUS = np.array([120.0, 150.0, 280.0, 600.0, 2000.0, np.inf])
GRID_SPEED = np.array([0.0, 13.0, 30.0])
GRID_FRICTION = np.array([0.12, 0.35])


@pytest.fixture(scope="module")
def grid():
    radius, speed, friction = (a.ravel() for a in np.meshgrid(GRID_RADIUS, GRID_SPEED, GRID_FRICTION, indexing="ij"))
    params = P.replace(friction=friction)
    return params, radius, speed, railjax.solve(params, radius=radius, speed=speed)


def wide_sample(n, rng):
    """Cases from the wide design space of issue 6 (every stiffness ×0.3–×3, K̄x = 0 or not, sharp to straight)."""
    fields = {k: getattr(P, k) * np.exp(rng.uniform(np.log(0.3), np.log(3.0), n))
              for k in ("primary_kx", "primary_ky", "secondary_ky", "c11", "c22", "c23")}
    fields["secondary_kx"] = np.where(rng.uniform(size=n) < 0.5, 0.0, P.secondary_ky * rng.uniform(0.3, 3.0, n))
    fields["friction"] = rng.uniform(0.1, 0.6, n)
    fields["flange_clearance"] = rng.uniform(0.003, 0.012, n)
    fields["cant"] = rng.uniform(-0.02, 0.15, n)
    radius = np.where(rng.uniform(size=n) < 0.05, np.inf, np.exp(rng.uniform(np.log(100.0), np.log(5000.0), n)))
    return P.replace(**fields), radius, rng.uniform(0.0, 35.0, n)


def batch(params, n):
    return jax.tree_util.tree_map(lambda v: np.broadcast_to(v, (n,)), params)


def case(params, i):
    return jax.tree_util.tree_map(lambda v: np.asarray(v)[i] if np.ndim(v) else v, params)


def unknowns(sol):
    return np.concatenate([np.asarray(sol.q), np.asarray(sol.flange_forces)], axis=-1)


@jax.jit
def scaled_residual(z, p, radius, speed):
    x_scale, r_scale = _scales(p)
    return railjax.residual(z * x_scale, p, radius, speed) / r_scale


def scipy_solution(p, radius, speed):
    """scipy.optimize.root (MINPACK hybrd) on the same scaled residual, numpy-converted, from railjax's starting
    points in turn; None when it fails from all of them."""
    x_scale = np.asarray(_scales(p)[0])
    for start in np.asarray(_starts(p, 1.0 / radius)):
        out = scipy.optimize.root(lambda z: np.asarray(scaled_residual(z, p, radius, speed)), start / x_scale,
                                  method="hybr", options=dict(xtol=1e-13))
        if out.success and np.max(np.abs(out.fun)) < 1e-10:
            return out.x * x_scale
    return None


def test_newton_agrees_with_scipy_root(grid):
    params, radius, speed, sol = grid
    assert np.all(np.asarray(sol.converged)), np.asarray(sol.status)
    contact = np.asarray(sol.contact)
    assert (contact != 0).any(axis=1).sum() >= 10 and (contact == 0).all(axis=1).sum() >= 4  # both kinds covered
    x_scale = np.asarray(jax.vmap(lambda p: _scales(p)[0])(batch(params, len(radius))))
    checked = 0
    for i in range(len(radius)):
        ref = scipy_solution(case(params, i), radius[i], speed[i])
        if ref is None:
            continue
        checked += 1
        np.testing.assert_allclose(unknowns(sol)[i] / x_scale[i], ref / x_scale[i], atol=1e-7, err_msg=str(i))
    assert checked >= 0.8 * len(radius)


def test_broyden_agrees_with_newton(grid):
    params, radius, speed, sol = grid
    broyden = railjax.solve(params, radius=radius, speed=speed, method="broyden")
    assert np.all(np.asarray(broyden.converged))
    np.testing.assert_allclose(broyden.derailment_force, sol.derailment_force, rtol=1e-7, atol=1e-3)
    np.testing.assert_allclose(broyden.creep_force, sol.creep_force, rtol=1e-7, atol=1e-3)
    assert np.all(np.asarray(broyden.contact) == np.asarray(sol.contact))


@pytest.fixture(scope="module")
def wide():
    params, radius, speed = wide_sample(64, RNG)  # the grid's batch bucket: no new compilation
    return params, radius, speed, railjax.solve(params, radius=radius, speed=speed)


def test_converged_cases_meet_the_documented_criteria(wide):
    """Residual (complementarity rows included) below atol in the solver's scaling, and gap ≥ 0, force on the
    right side, gap · force = 0, recomputed from the returned unknowns."""
    params, radius, speed, sol = wide
    ok = np.asarray(sol.converged)
    assert ok.mean() > 0.95
    x = unknowns(sol)[ok]
    p = jax.tree_util.tree_map(lambda v: v[ok], batch(params, len(radius)))
    r = jax.vmap(railjax.residual)(x, p, radius[ok], speed[ok])
    r_scale = jax.vmap(lambda p: _scales(p)[1])(p)
    assert np.max(np.abs(r / r_scale)) <= 1e-10
    np.testing.assert_allclose(sol.residual_norm[ok], np.max(np.abs(r / r_scale), axis=1), rtol=1e-6, atol=1e-13)
    c, W = p.flange_clearance, np.asarray(sol.wheel_load)[ok] * 2
    position = x[:, [4, 6]] + np.asarray(sol.pure_rolling_offset)[ok][:, None]
    gap_outer, gap_inner = c[:, None] - position, c[:, None] + position
    force = x[:, 8:]
    tol = 1e-9 * c[:, None]
    assert np.all(gap_outer >= -tol) and np.all(gap_inner >= -tol)
    assert np.all(np.where(gap_outer > tol, force <= 1e-6 * W[:, None], True))  # off the outer rail: no push in
    assert np.all(np.where(gap_inner > tol, force >= -1e-6 * W[:, None], True))  # off the inner rail: no push out
    assert np.max(np.abs(np.minimum(gap_outer, gap_inner) * force) / (c * W)[:, None]) < 1e-8
    assert np.all(np.asarray(sol.iterations) <= 100)
    assert np.all(np.isfinite(sol.derailment_force[ok])) and np.all(np.isnan(sol.derailment_force[~ok]))


def test_overflow_is_flagged_and_stays_in_its_case(grid):
    """An iterate that overflows (speed 1e150 m/s) is reported non-finite; its neighbours get their own answers."""
    params, radius, speed, sol = grid
    speed = speed.copy()
    speed[5] = 1e150
    out = railjax.solve(params, radius=radius, speed=speed)
    status = np.asarray(out.status)
    assert status[5] == Status.NONFINITE and np.all(np.delete(status, 5) == Status.CONVERGED)
    np.testing.assert_allclose(np.delete(unknowns(out), 5, axis=0), np.delete(unknowns(sol), 5, axis=0),
                               rtol=1e-9, atol=1e-9)


def solve_case(params, radius, speed, *, max_steps, rtol=1e-10, atol=1e-10):
    """One case through find_root directly (the solver's own batching rule under vmap)."""
    x_scale, r_scale = _scales(params)
    return find_root(lambda x: railjax.residual(x, params, radius, speed), _starts(params, 1.0 / radius),
                     x_scale=x_scale, r_scale=r_scale, rtol=rtol, atol=atol, max_steps=max_steps,
                     contact_state=lambda x: contact_state(x, params, 1.0 / radius))


def bump(x):
    """x exp(−x²): one root, at 0; from x > 1/√2 damped Newton walks off to infinity, where |f| vanishes too."""
    return x * jnp.exp(-x**2)


@jax.jit
@functools.partial(jnp.vectorize, signature="(m,n)->(n),(),(),(),()")
def solve_bump(x0):
    one = jnp.ones(1)
    x, stats = find_root(bump, x0, x_scale=one, r_scale=one, contact_state=lambda x: jnp.zeros(1, jnp.int32),
                         max_steps=40)
    return x, *stats


def test_next_start_rescues_a_case_that_walks_away():
    """From 3 the iterate runs off to where |f| < 1e-20, yet the Newton correction stays large: not converged,
    and said so. With a second starting point the case converges to the root, unbatched and batched alike."""
    x, status, iterations, residual, step = solve_bump(jnp.array([[3.0]]))
    assert int(status) == Status.MAX_STEPS and int(iterations) == 40 and float(residual) < 1e-10
    assert float(step) > 1e-3 and float(x[0]) > 5
    x, status, iterations, _, _ = solve_bump(jnp.array([[3.0], [0.5]]))
    assert int(status) == Status.CONVERGED and int(iterations) > 20  # the first start used its 40 // 2 steps
    np.testing.assert_allclose(x, 0.0, atol=1e-12)
    x, status, _, _, _ = solve_bump(jnp.array([[[3.0], [0.5]], [[0.2], [9.0]], [[3.0], [4.0]]]))
    assert list(np.asarray(status)) == [Status.CONVERGED, Status.CONVERGED, Status.MAX_STEPS]
    np.testing.assert_allclose(x[:2], 0.0, atol=1e-12)


def test_work_queue_gives_each_case_its_own_answer(monkeypatch, grid):
    """Through a queue of 16 slots (refills, restarts) each case gets the same status, iteration count and
    solution as in a batch that holds every case in its own slot from the start."""
    params, radius, speed = wide_sample(48, np.random.default_rng(3))

    def run():
        return jax.jit(jax.vmap(functools.partial(solve_case, max_steps=100)))(batch(params, 48), radius, speed)

    x_alone, alone = run()  # 48 slots: every case in its own
    monkeypatch.setattr(_solver, "_SLOTS", 16)
    x, stats = run()
    np.testing.assert_array_equal(stats.status, alone.status)
    np.testing.assert_array_equal(stats.iterations, alone.iterations)
    ok = np.asarray(alone.status) == railjax.Status.CONVERGED
    assert ok.mean() > 0.9
    x_scale = np.asarray(jax.vmap(lambda p: _scales(p)[0])(batch(params, 48)))
    np.testing.assert_allclose(np.asarray(x)[ok] / x_scale[ok], np.asarray(x_alone)[ok] / x_scale[ok], atol=1e-8)
    assert np.asarray(alone.iterations).sum() > 16 * np.asarray(alone.iterations).max()  # slots were refilled


def test_float32_agrees_with_float64(grid):
    params, radius, speed, sol = grid
    single = railjax.solve(params, radius=radius, speed=speed, dtype="float32")
    assert single.derailment_force.dtype == jnp.float32
    assert np.all(np.asarray(single.converged))
    W = 2 * float(sol.wheel_load[0])
    # The float32 solve resolves forces to about 1e-5 of the axle load (rtol = atol = 1e-5 in its scaling).
    assert np.max(np.abs(np.asarray(single.derailment_force, float) - sol.derailment_force)) < 1e-4 * W
    assert np.max(np.abs(np.asarray(single.creep_force, float) - sol.creep_force)) < 1e-4 * W
    assert np.all(np.asarray(single.contact) == np.asarray(sol.contact))
