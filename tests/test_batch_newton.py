"""The batch-last plain Newton pass (railjax._batch_newton) and the rescue of the cases it leaves (railjax._solve)."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_solver import batch, solve_case, unknowns, wide_sample

import railjax
from railjax import _batching, _solve
from railjax._solve import _scales

STATIC = dict(model="paper", method="newton", rtol=1e-10, atol=1e-10, max_steps=100)


@pytest.fixture(scope="module")
def sample():
    params, radius, speed = wide_sample(40, np.random.default_rng(11))
    return batch(params, 40), radius, speed


@pytest.mark.parametrize("model", ["paper", "consistent"])
def test_batch_last_residual_is_the_vmapped_residual(sample, model):
    """Unknowns as a sequence of arrays over the cases give, row for row, the one-case residual of each case."""
    params, radius, speed = sample
    radius = np.minimum(radius, 1e4)
    x = np.random.default_rng(2).normal(size=(40, 10)) * np.asarray(jax.vmap(lambda p: _scales(p)[0])(params))
    each = jax.vmap(functools.partial(railjax.residual, model=model))(x, params, radius, speed)
    rows = railjax.residual(tuple(x.T), params, radius, speed, model)
    assert rows.shape == (10, 40)
    np.testing.assert_allclose(rows.T, each, rtol=1e-12, atol=1e-9)


def _plain_pass(params, radius, speed):
    """The plain stage of the solve alone (`_batch_newton.newton_batch` as `_solve` calls it)."""
    return _solve._equilibrium(params, radius, speed, stages=("plain",), **STATIC)


def test_plain_newton_pass_agrees_with_the_globalised_solver(sample):
    """Where the plain pass converges it has found find_root's solution and its contact state, having passed the
    same convergence test; on the wide space it converges on most cases."""
    params, radius, speed = sample
    x, stats = jax.jit(_plain_pass)(params, radius, speed)
    x_ref, ref = jax.jit(jax.vmap(functools.partial(solve_case, max_steps=100)))(params, radius, speed)
    fast = np.asarray(stats.status) == railjax.Status.CONVERGED
    assert fast.mean() > 0.6
    assert np.all(np.asarray(ref.status)[fast] == railjax.Status.CONVERGED)
    assert np.all(np.asarray(stats.residual_norm)[fast] <= 1e-10)
    x_scale = np.asarray(jax.vmap(lambda p: _scales(p)[0])(params))
    np.testing.assert_allclose(np.asarray(x)[fast] / x_scale[fast], np.asarray(x_ref)[fast] / x_scale[fast],
                               atol=1e-8)
    assert np.all(np.asarray(stats.iterations)[~fast] == _solve._PLAIN_STEPS)


def test_cases_the_plain_pass_leaves_are_rescued(monkeypatch, sample):
    """With the plain pass cut to one step no case converges in it; the globalised solver then takes all of them,
    16 at a time, and gives the normal solve's answers, one more iteration each."""
    params, radius, speed = sample
    normal = jax.jit(functools.partial(_solve._solve_flat, **STATIC))(params, radius, speed)
    monkeypatch.setattr(_solve, "_PLAIN_STEPS", 1)
    monkeypatch.setattr(_solve, "_RESCUE_SIZE", 16)
    rescued = jax.jit(functools.partial(_solve._solve_flat, **STATIC))(params, radius, speed)
    x_alone, alone = jax.jit(jax.vmap(functools.partial(solve_case, max_steps=100)))(params, radius, speed)
    np.testing.assert_array_equal(rescued.status, alone.status)
    np.testing.assert_array_equal(rescued.iterations, np.asarray(alone.iterations) + 1)
    np.testing.assert_array_equal(rescued.converged, normal.converged)
    ok = np.asarray(rescued.converged)
    assert ok.mean() > 0.9
    x_scale = np.asarray(jax.vmap(lambda p: _scales(p)[0])(params))
    np.testing.assert_allclose(unknowns(rescued)[ok] / x_scale[ok], unknowns(normal)[ok] / x_scale[ok], atol=1e-8)


def test_a_shared_parameter_gives_the_numbers_of_its_broadcast_copy():
    """solve keeps a parameter that is the same for every case a scalar; the numbers are those of the array."""
    radius, speed = np.linspace(150.0, 1500.0, 9), np.linspace(5.0, 25.0, 9)
    shared = railjax.solve(railjax.Params(), radius, speed)
    copied = railjax.solve(railjax.Params().replace(friction=jnp.full(9, railjax.Params().friction)), radius, speed)
    assert np.all(np.asarray(shared.converged))
    for f in ("q", "flange_forces", "derailment_force", "creep_force"):
        ref = np.asarray(getattr(copied, f))
        np.testing.assert_allclose(getattr(shared, f), ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(ref)), err_msg=f)


def test_outside_transformations_the_rescue_is_a_second_program(monkeypatch, sample):
    """`solve` runs the plain pass over every chunk and gives the globalised solver only the cases it left,
    16 at a time here; the answers are those of the one-program kernel."""
    params, radius, speed = sample
    x_alone, alone = jax.jit(jax.vmap(functools.partial(solve_case, max_steps=100)))(params, radius, speed)
    monkeypatch.setattr(_solve, "_PLAIN_STEPS", 1)
    monkeypatch.setattr(_solve, "_RESCUE", dataclasses.replace(_solve._RESCUE, size=16))
    _batching._compiled.cache_clear()  # programs compiled with the real plain-pass budget
    try:
        rescued = railjax.solve(params, radius, speed)
    finally:
        _batching._compiled.cache_clear()
    np.testing.assert_array_equal(rescued.status, alone.status)
    np.testing.assert_array_equal(rescued.iterations, np.asarray(alone.iterations) + 1)
    ok = np.asarray(rescued.converged)
    x_scale = np.asarray(jax.vmap(lambda p: _scales(p)[0])(params))
    np.testing.assert_allclose(unknowns(rescued)[ok] / x_scale[ok], np.asarray(x_alone)[ok] / x_scale[ok],
                               atol=1e-8)
