"""`solve`: the public, batched, differentiable solve of the quasi-static equilibrium."""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from . import _linalg
from ._batch_newton import newton_batch
from ._batching import Fallback, map_batch
from ._contact_mechanics import CREEP_COEFFICIENTS, contact_parameters
from ._kinematics import axle_load, pure_rolling_offset
from ._params import PARAMETERS, Params, check_params, real_array
from ._residual import MODELS, residual
from ._solution import Solution, contact_state, make_solution
from ._solver import METHODS, RootStats, Status, find_root


def _scales(p: Params):
    """Typical sizes of the unknowns (m, rad, N) and of the residual rows (N, N·m), for the solver's norms."""
    c, a, W = p.flange_clearance, p.half_wheelbase, axle_load(p)
    c, a, W = jnp.broadcast_arrays(c, a, W)
    x_scale = jnp.stack([c, c / a, c, c / a, c, c / a, c, c / a, W, W])
    r_scale = jnp.stack([W, W * a, W, W * a, W, W * a, W, W * a, W, W])
    return x_scale, r_scale


def _starts(p: Params, curvature):
    """Starting points of the solver, one per flange contact pattern, most often right first: the leading
    wheelset on the outer rail, both free, the leading wheelset on the inner rail, the leading on the outer and the
    trailing on the inner rail (`_solver.find_root` tries them in turn; docs/solver.md). Shape (4, 10, *batch)."""
    c, y0, W = p.flange_clearance, pure_rolling_offset(p, curvature), axle_load(p)
    zero = jnp.zeros(jnp.broadcast_shapes(jnp.shape(c), jnp.shape(y0), jnp.shape(W)), jnp.result_type(c, y0, W))

    def start(y1=0.0, force1=0.0, y2=0.0, force2=0.0):
        return jnp.stack([zero, zero, zero, zero, zero + y1, zero, zero + y2, zero, zero + force1, zero + force2])

    return jnp.stack([start(c - y0, 0.3 * W), start(), start(-c - y0, -0.3 * W),
                      start(c - y0, 0.3 * W, -c - y0, -0.1 * W)])


_PLAIN_STEPS = 12
"""Iteration cap of the plain Newton pass (`_batch_newton`); the cases it leaves go to the globalised solver. The
plain pass converges within 9 iterations on the benchmark space, the rest of the budget is for harder designs."""

_RESCUE_SIZE = 64
"""Cases that the globalised solver takes at a time after the plain Newton pass (they are few: docs/solver.md)."""


def _batch_axes(tree):
    """vmap axes of a flat batch: 0 for the leaves with the batch in front, None for the scalars shared by all."""
    return jax.tree_util.tree_map(lambda v: 0 if jnp.ndim(v) else None, tree)


def _find_root_one(params: Params, radius, speed, *, model, method, rtol, atol, max_steps):
    """One case by `_solver.find_root`, from every starting point of `_starts` in turn."""
    x_scale, r_scale = _scales(params)
    return find_root(lambda x: residual(x, params, radius, speed, model), _starts(params, 1.0 / radius),
                     x_scale=x_scale, r_scale=r_scale, method=method, rtol=rtol, atol=atol, max_steps=max_steps,
                     contact_state=lambda x: contact_state(x, params, 1.0 / radius))


def _equilibrium(params: Params, radius, speed, *, stages, model, method, rtol, atol, max_steps):
    """The unknowns x (batch, 10) and `RootStats` of a flat batch (module `_batching`), values only.

    With Newton's method the `"plain"` stage takes plain Newton steps on the whole batch batch-last from the first
    starting point (`_batch_newton`); the `"rescue"` stage solves the cases that did not converge there (all the
    cases, if it runs alone), `_RESCUE_SIZE` at a time, from the beginning by the globalised `find_root`, their
    iterations adding up. Other methods are `find_root` alone.
    """
    options = dict(model=model, method=method, rtol=rtol, atol=atol, max_steps=max_steps)
    args = jax.lax.stop_gradient((params, radius, speed))
    axes = _batch_axes(args)
    robust = jax.vmap(functools.partial(_find_root_one, **options), in_axes=axes)
    if method != "newton":
        return robust(*args)
    plain_steps = min(max_steps, _PLAIN_STEPS)
    if "plain" not in stages:  # the cases the plain pass (its whole budget spent) left
        x, stats = robust(*args)
        return x, stats._replace(iterations=stats.iterations + plain_steps)
    p, radius, speed = args
    curvature = 1.0 / radius
    x_scale, r_scale = _scales(p)
    x, fast = newton_batch(lambda x: residual(x, p, radius, speed, model), _starts(p, curvature)[0],
                           x_scale=x_scale, r_scale=r_scale, contact_state=lambda x: contact_state(x, p, curvature),
                           rtol=rtol, atol=atol, max_steps=plain_steps)
    stats = RootStats(jnp.where(fast.converged, Status.CONVERGED, Status.MAX_STEPS).astype(jnp.int32),
                      fast.iterations, fast.residual_norm, fast.step_norm)
    if "rescue" not in stages:
        return x.T, stats
    n = radius.shape[0]
    size = min(n, _RESCUE_SIZE)

    def rescue(carry):
        x, stats, waiting = carry
        (index,) = jnp.nonzero(waiting, size=size, fill_value=n)  # n (out of range) where none is left
        row = jnp.minimum(index, n - 1)
        x_new, new = robust(*jax.tree_util.tree_map(lambda v, axis: v if axis is None else v[row], args, axes))
        update = RootStats(new.status, stats.iterations[row] + new.iterations, new.residual_norm, new.step_norm)
        stats = jax.tree_util.tree_map(lambda old, v: old.at[index].set(v, mode="drop"), stats, update)
        return x.at[index].set(x_new, mode="drop"), stats, waiting.at[index].set(False, mode="drop")

    x, stats, _ = jax.lax.while_loop(lambda c: jnp.any(c[2]), rescue, (x.T, stats, ~fast.converged))
    return x, stats


def _solution_one(x, stats, params: Params, radius, speed, *, model) -> Solution:
    """The outputs of one solved case, differentiable by implicit differentiation at the solution
    (`jax.lax.custom_root`).

    The solver runs on gradient-stopped inputs (`_equilibrium`), so no transformation ever enters it;
    `custom_root` (with the solver's result as its "solve") then attaches the implicit derivative −J⁻¹ ∂r/∂p at the
    solution. A case that did not converge is linearised at x = 0 with J replaced by the identity: its outputs are
    NaN constants, and this keeps their zero cotangents from turning into NaN (0 · NaN) in a batch gradient.
    """
    converged = stats.status == Status.CONVERGED

    def f(x):
        return residual(x, params, radius, speed, model)

    def dense_solve(g, y):  # the elimination is not transposable by itself: custom_linear_solve supplies it
        return _linalg.solve(jnp.where(converged, jax.jacfwd(g)(y), jnp.eye(y.size, dtype=y.dtype)), y)

    def tangent_solve(g, y):
        return jax.lax.custom_linear_solve(g, y, dense_solve, transpose_solve=dense_solve)

    x = jax.lax.custom_root(f, jnp.where(converged, x, 0.0), lambda f, x: x, tangent_solve)
    return make_solution(x, stats, params, 1.0 / radius, speed)


def _kernel(params, radius, speed, *, stages, **options) -> Solution:
    x, stats = _equilibrium(params, radius, speed, stages=stages, **options)
    one = functools.partial(_solution_one, model=options["model"])
    return jax.vmap(one, in_axes=(0, 0, *_batch_axes((params, radius, speed))))(x, stats, params, radius, speed)


def _solve_flat(params, radius, speed, **options) -> Solution:
    """The kernel: `radius` and `speed` (batch,), each parameter (batch,) or a scalar shared by the batch
    (`_batching` jits, chunks and shards it); both stages of `_equilibrium` in one program."""
    return _kernel(params, radius, speed, stages=("plain", "rescue"), **options)


def _solve_plain(params, radius, speed, **options) -> Solution:
    """The plain Newton pass alone: a case it leaves is reported `MAX_STEPS` (and `_RESCUE` takes it)."""
    return _kernel(params, radius, speed, stages=("plain",), **options)


def _solve_rescue(params, radius, speed, **options) -> Solution:
    """The globalised solver for cases the plain pass left (its iterations counted in)."""
    return _kernel(params, radius, speed, stages=("rescue",), **options)


def _left_by_plain_pass(solution: Solution):
    return solution.status == Status.MAX_STEPS


_RESCUE = Fallback(_solve_rescue, _left_by_plain_pass, _solve_flat, _RESCUE_SIZE)
"""The two stages as `_batching` runs them outside transformations: the plain pass over every chunk, then the
globalised solver compiled (and run) only for chunks with cases the plain pass left."""


def kernel_for(method: str):
    """The kernel and fallback that `solve` and `sweep` give `_batching` for `method`."""
    return (_solve_plain, _RESCUE) if method == "newton" else (_solve_flat, None)


def _check_operating_point(radius, speed):
    for name, value, ok, accepted in (
        ("radius", radius, lambda r: r > 0, "(0, inf] m (inf: straight track)"),
        ("speed", speed, lambda v: np.isfinite(v) & (v >= 0), "[0, inf) m/s"),
    ):
        if isinstance(value, jax.core.Tracer):
            continue
        try:
            arr = real_array(value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name} must be a real number in {accepted}, got {value!r}") from None
        bad = ~ok(arr) | np.isnan(arr)
        if bad.any():
            raise ValueError(f"{name} = {arr[bad].flat[0] if arr.ndim else arr:g} is outside its accepted range "
                             f"{accepted}")


def _check_options(model, method, creep_coefficients, rtol=1e-10, atol=1e-10, max_steps=1):
    for name, value, accepted in (("model", model, MODELS), ("method", method, METHODS),
                                  ("creep_coefficients", creep_coefficients, CREEP_COEFFICIENTS)):
        if value not in accepted:
            raise ValueError(f"{name} must be one of {', '.join(accepted)}, got {value!r}")
    for name, value in (("rtol", rtol), ("atol", atol)):
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value < 1:
            raise ValueError(f"{name} must be a number in (0, 1), got {value!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or not 1 <= max_steps <= 10_000:
        raise ValueError(f"max_steps must be an integer in [1, 10000], got {max_steps!r}")


_TOLERANCE = {"float64": 1e-10, "float32": 1e-5}  # default rtol and atol: float32 resolves about 1e-7 of W


def solve(params: Params | None = None, radius=280.0, speed=13.0, *, model: str = "paper",
          method: str = "newton", rtol: float | None = None, atol: float | None = None, max_steps: int = 100,
          creep_coefficients: str = "table", dtype: str = "float64") -> Solution:
    """Quasi-static equilibrium in a curve of `radius` (m, inf = straight) at `speed` (m/s).

    **Arguments:**
    - `params`: a `railjax.Params` (default vehicle when None); any field may be an array.
    - `radius`, `speed`: scalars or arrays; they broadcast with the parameter fields like numpy arguments and the
      whole batch runs as one compiled, vmapped program.
    - `model`: `"paper"` (the printed model of Nejlaoui et al.) or `"consistent"` (springs from a potential in
      relative deflections, `railjax._consistent`; docs/model.md).
    - `method`: `"newton"` (autodiff Jacobian each step) or `"broyden"` (the paper's Sect. 5.1).
    - `rtol`, `atol`: tolerances on the relative Newton correction ‖Δq‖/‖q‖ and on the scaled residual (default
      1e-10, or 1e-5 in float32); `max_steps`: cap on the iterations, shared by the solver's starting points
      (`railjax._solver.find_root`).
    - `creep_coefficients`: `"table"` (c11, c22, c23 and conicity as given in `params`) or `"hertz-kalker"`
      (derived from geometry, load and material by `railjax.contact_parameters`, issue 7).
    - `dtype`: `"float64"` or `"float32"` (about 2× the throughput; F and R within about 2e-5 W of float64,
      benchmarks/README.md).

    **Returns:** a `railjax.Solution` whose fields have the broadcast batch shape in front. Differentiable with
    respect to every parameter, the radius and the speed (implicit differentiation at the solution).
    """
    params = Params() if params is None else params
    check_params(params)
    _check_operating_point(radius, speed)
    if dtype not in _TOLERANCE:
        raise ValueError(f"dtype must be one of {', '.join(_TOLERANCE)}, got {dtype!r}")
    rtol = _TOLERANCE[dtype] if rtol is None else rtol
    atol = _TOLERANCE[dtype] if atol is None else atol
    _check_options(model, method, creep_coefficients, rtol, atol, max_steps)
    leaves, treedef = jax.tree_util.tree_flatten(params)
    dtype = jnp.dtype(dtype)
    leaves = [jnp.asarray(v, dtype) for v in (*leaves, radius, speed)]
    try:
        shape = jnp.broadcast_shapes(*(v.shape for v in leaves))
    except ValueError:
        names = (*PARAMETERS, "radius", "speed")
        shapes = ", ".join(f"{n} {v.shape}" for n, v in zip(names, leaves, strict=True) if v.ndim)
        raise ValueError(f"array arguments do not broadcast together: {shapes}") from None
    # A parameter shared by every case stays a scalar: the kernel computes what depends on it alone once.
    flat = [v.reshape(()) if v.size == 1 and i < len(leaves) - 2 else jnp.broadcast_to(v, shape).reshape(-1)
            for i, v in enumerate(leaves)]
    flat_params = jax.tree_util.tree_unflatten(treedef, flat[:-2])
    if creep_coefficients == "hertz-kalker":
        flat_params = contact_parameters(flat_params)
    kernel, fallback = kernel_for(method)
    out = map_batch(kernel, (flat_params, flat[-2], flat[-1]), fallback=fallback,
                    static=dict(model=model, method=method, rtol=rtol, atol=atol, max_steps=max_steps))
    return jax.tree_util.tree_map(lambda v: v.reshape(shape + v.shape[1:]), out)
