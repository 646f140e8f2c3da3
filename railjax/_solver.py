"""Damped semismooth Newton (or Broyden) iterations for a small nonlinear system, with restarts; batched by a work
queue under `vmap`.

`find_root` is written for one case; under `vmap` (the batched solve) its custom batching rule runs the cases
through a fixed set of slots: each loop iteration takes one step in every occupied slot, retires the cases that have
finished and refills their slots with the next cases in line. So the compiled loop runs for about
(total iterations / slots) rounds instead of as long as the slowest case of the whole batch, which a plain vmapped
`while_loop` would do; and a case's numbers do not depend on which other cases share its batch.

Nothing here raises: each run returns the iterate and `RootStats` with a `Status` per case.
"""

import enum
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from . import _linalg


class Status(enum.IntEnum):
    """Outcome of one solve."""

    CONVERGED = 0
    MAX_STEPS = 1
    NONFINITE = 2

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    Status.CONVERGED: "converged: residual and Newton correction below tolerance, contact state settled",
    Status.MAX_STEPS: "not converged: iteration cap reached from every starting point",
    Status.NONFINITE: "not converged: a non-finite value appeared (NaN or inf in an input or an iterate)",
}

METHODS = ("newton", "broyden")


class RootStats(NamedTuple):
    """Per-case diagnostics: `status` (a `Status` value), `iterations` (Jacobian evaluations or Broyden updates,
    over all starting points), final scaled `residual_norm` (max |r_k| / scale_k) and the relative size of the last
    Newton correction `step_norm` (the paper's ‖Δq‖/‖q‖ in the max norm)."""

    status: jax.Array
    iterations: jax.Array
    residual_norm: jax.Array
    step_norm: jax.Array


_ARMIJO = 1e-4  # sufficient decrease of the merit ‖r‖² (Armijo's constant)
_MIN_STEP = 2.0**-12  # a line search that needs a shorter step has failed: the start is abandoned
_SLOTS = 2048  # cases iterated together under vmap: enough to amortise each kernel launch, few enough for the cache


def find_root(fn, x0, *, x_scale, r_scale, contact_state, method="newton", rtol=1e-10, atol=1e-10,
              max_steps=100):
    """Solve `fn(x) = 0` for one case, in the scaled variables z = x / x_scale with residual fn / r_scale.

    **Arguments:**
    - `fn`: the residual, n values from n unknowns; `x0`: one starting point (n,) or several (m, n), tried in turn.
    - `x_scale`, `r_scale`: typical sizes of the unknowns and of the residual rows (n each).
    - `contact_state`: x ↦ integer array, the branch of the complementarity rows that x lies on.
    - `method`: `"newton"` (autodiff Jacobian every step) or `"broyden"` (the paper's Sect. 5.1: the Jacobian at
      each start, then Broyden's rank-one updates).
    - `rtol`, `atol`: tolerances on the relative Newton correction and on the scaled residual; `max_steps`: the
      cap on iterations over all starts.

    **Convergence.** A case has converged at x when every value is finite, the scaled residual is small,
    max_k |fn_k(x)| / r_scale_k ≤ `atol` (the complementarity rows included, so gap ≥ 0, force ≥ 0 and
    gap · force = 0 hold to that tolerance), the Newton correction from x is small,
    max_k |Δz_k| ≤ `rtol` · max(1, max_k |z_k|) with Δz = −J(z)⁻¹ r(z) in scaled units, and x and x + Δx lie on the
    same branch of the complementarity rows (`contact_state`). The returned x is that point, its residual the one
    reported.

    **Globalisation.** Each Newton step is damped by backtracking (halving) on the merit ‖r‖² until Armijo's
    sufficient decrease holds; after a shortened step the Jacobian is evaluated at the new point before the next
    step. A start is abandoned, and the next one taken from the beginning, when the line search fails (no
    sufficient decrease down to a step of 2⁻¹²), when an iterate turns non-finite, or after `max_steps // m`
    iterations; from the last start the iteration goes on with the shortest step. Semismooth
    Newton on the complementarity rows can stall in a local minimum of the merit far from the solution when it
    starts on the wrong side of a contact, so starting points that span the contact states (the caller's `x0`)
    make the solve global in practice; docs/solver.md has the measurements.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    starts = jnp.atleast_2d(x0)
    fn_conv, fn_consts = jax.closure_convert(fn, starts[0])
    state_conv, state_consts = jax.closure_convert(contact_state, starts[0])
    config = _Config(fn_conv, state_conv, method, float(rtol), float(atol), int(max_steps), starts.shape[0])
    x, stats = _batched(config)((starts, jnp.broadcast_to(x_scale, starts.shape[1:]),
                                 jnp.broadcast_to(r_scale, starts.shape[1:]), fn_consts, state_consts))
    return x, stats


class _Config(NamedTuple):
    fn: Any
    contact_state: Any
    method: str
    rtol: float
    atol: float
    max_steps: int
    n_starts: int


def _batched(config: _Config):
    """`run(case)`: the solve of one case, whose batching rule is the work queue of `_drive`."""

    @jax.custom_batching.custom_vmap
    def run(case):
        out = _drive(config, *_pack(jax.tree_util.tree_map(lambda v: v[None], case)))
        return jax.tree_util.tree_map(lambda v: v[0], out)

    @run.def_vmap
    def rule(axis_size, in_batched, case):
        (batched,) = in_batched
        case = jax.tree_util.tree_map(
            lambda v, b: v if b else jnp.broadcast_to(v, (axis_size, *v.shape)), case, batched)
        return _drive(config, *_pack(case)), (True, RootStats(True, True, True, True))

    return run


def _pack(cases):
    """All per-case data as one (batch, k) array, so that a slot is refilled by a single gather, and the function
    that rebuilds one case's pytree from its row."""
    leaves, treedef = jax.tree_util.tree_flatten(cases)
    dtype = leaves[0].dtype
    shapes = [v.shape[1:] for v in leaves]
    sizes = [math.prod(shape) for shape in shapes]
    packed = jnp.concatenate([v.reshape(v.shape[0], -1).astype(dtype) for v in leaves], axis=1)

    def unpack(row):
        parts, start = [], 0
        for v, shape, size in zip(leaves, shapes, sizes, strict=True):
            parts.append(row[start:start + size].reshape(shape).astype(v.dtype))
            start += size
        return jax.tree_util.tree_unflatten(treedef, parts)

    return packed, unpack


class _Slot(NamedTuple):
    """Iteration state of the case held in one slot (scaled variables)."""

    z: jax.Array  # current iterate
    r: jax.Array  # residual at z
    J: jax.Array  # Jacobian (Newton) or its Broyden approximation at z
    need_jac: jax.Array  # J is not valid at z (a new start, a shortened step): evaluate it instead of stepping
    start: jax.Array  # index of the starting point in use
    steps_in_start: jax.Array
    iterations: jax.Array
    step: jax.Array  # relative size of the last Newton correction
    status: jax.Array


def _case_functions(config: _Config, data):
    """The scaled residual, its Jacobian and the contact state of one case, from that case's data."""
    starts, x_scale, r_scale, fn_consts, state_consts = data

    def scaled(z):
        r = config.fn(z * x_scale, *fn_consts) / r_scale
        return r, r

    def state(z):
        return config.contact_state(z * x_scale, *state_consts)

    return (lambda z: scaled(z)[0]), jax.jacfwd(scaled, has_aux=True), state


def _start_point(data, start):
    """Starting point number `start` of a case, in scaled variables."""
    starts, x_scale = data[0], data[1]
    return starts[start] / x_scale


def _broyden(J, s, y):
    """Broyden's rank-one update J + (y − J s) sᵀ / (sᵀ s) of Jacobians J (b, n, n) with steps s and residual
    changes y (b, n); a zero step leaves J as it is."""
    update = jnp.einsum("bi,bj->bij", y - jnp.einsum("bij,bj->bi", J, s), s)
    return J + update / jnp.maximum(jnp.sum(s * s, -1), jnp.finfo(J.dtype).tiny)[:, None, None]


def _merit(r):
    return jnp.sum(r * r)


def _propose(config: _Config, s: _Slot, data):
    """The Newton correction at z, the convergence test there, and the trial point (z itself when the Jacobian is
    missing)."""
    _, _, state = _case_functions(config, data)
    dz = jax.lax.optimization_barrier(_linalg.solve(s.J, -s.r, pivoting=False))
    finite = jnp.all(jnp.isfinite(s.z)) & jnp.all(jnp.isfinite(s.r)) & jnp.all(jnp.isfinite(dz))
    step = jnp.max(jnp.abs(dz)) / jnp.maximum(jnp.max(jnp.abs(s.z)), 1.0)
    settled = jnp.all(state(s.z) == state(s.z + dz))
    converged = ~s.need_jac & finite & (jnp.max(jnp.abs(s.r)) <= config.atol) & (step <= config.rtol) & settled
    trial = jnp.where(s.need_jac, s.z, s.z + dz)
    return dz, jnp.where(s.need_jac, s.step, step), converged, trial


def _drive(config: _Config, cases, unpack):
    """Solve a batch of cases (the rows of `cases`, each `unpack`ed to the data of one case) through
    min(batch, _SLOTS) slots."""
    n_cases = cases.shape[0]
    n_slots = min(n_cases, _SLOTS)
    dtype = cases.dtype
    n = unpack(cases[0])[0].shape[-1]
    per_start = max(config.max_steps // config.n_starts, 1)
    empty = n_cases  # the case index of an empty slot

    def take(index):
        return cases[jnp.minimum(index, n_cases - 1)]

    start_point = jax.vmap(lambda d, start: _start_point(unpack(d), start))
    zero = jnp.zeros(n_slots, jnp.int32)

    def begin(slots, mask, z, start):
        """Slots in `mask` begin start number `start` at z (the Jacobian is evaluated next); J is left as it is."""
        return slots._replace(
            z=jnp.where(mask[:, None], z, slots.z), r=jnp.where(mask[:, None], jnp.inf, slots.r),
            need_jac=slots.need_jac | mask, start=jnp.where(mask, start, slots.start),
            steps_in_start=jnp.where(mask, 0, slots.steps_in_start))

    def refill(carry):
        case, queue, slots, data = carry
        free = case == empty
        index = queue + jnp.cumsum(free, dtype=jnp.int32) - 1
        new = free & (index < n_cases)
        new_data = take(index)
        data = jnp.where(new[:, None], new_data, data)
        slots = begin(slots, new, start_point(new_data, zero), zero)._replace(
            iterations=jnp.where(new, 0, slots.iterations))
        return jnp.where(new, index, case), jnp.minimum(queue + jnp.sum(free, dtype=jnp.int32), n_cases), slots, data

    def retire(carry, finished):
        out, case, slots, data = carry
        x_scale = jax.vmap(unpack)(data)[1]
        target = jnp.where(finished, case, n_cases)  # out of range: dropped
        values = (slots.z * x_scale, slots.status, slots.iterations, jnp.max(jnp.abs(slots.r), axis=-1), slots.step)
        out = tuple(o.at[target].set(v, mode="drop") for o, v in zip(out, values, strict=True))
        return out, jnp.where(finished, empty, case)

    def iterate(slots, data, active):
        size = active.shape[0]
        n_search = min(size, max(size // 8, 64))
        dz, step, converged, trial = jax.vmap(lambda s, d: _propose(config, s, unpack(d)))(slots, data)
        residual = jax.vmap(lambda z, d: _case_functions(config, unpack(d))[0](z))
        jacobian = jax.vmap(lambda z, d: _case_functions(config, unpack(d))[1](z))
        if config.method == "newton":
            J_new, r_new = jacobian(trial, data)
        else:
            r_new = residual(trial, data)
            s = trial - slots.z
            y = r_new - slots.r
            J_new = _broyden(slots.J, s, y)
            J_new = jax.lax.cond(jnp.any(slots.need_jac & active),
                                 lambda: jnp.where(slots.need_jac[:, None, None], jacobian(trial, data)[0], J_new),
                                 lambda: J_new)
        m0 = jax.vmap(_merit)(slots.r)
        m_new = jax.vmap(_merit)(r_new)
        accepted = slots.need_jac | (m_new <= (1.0 - 2 * _ARMIJO) * m0)

        # Backtracking (halving) for the rejected steps: residuals only, and only for those slots, gathered into
        # a buffer of n_search entries, so that a few long searches do not make the whole batch wait. Rejected
        # slots beyond the buffer (rare) stay where they are this iteration and try again; that round does not
        # count as an iteration of theirs, so that a case's iterations do not depend on its neighbours.
        rejected = active & ~converged & ~accepted
        (picked,) = jnp.nonzero(rejected, size=n_search, fill_value=size)
        row = jnp.minimum(picked, size - 1)
        z_s, dz_s, m0_s, data_s = slots.z[row], dz[row], m0[row], data[row]

        def search_cond(c):
            t, _, ok = c
            return jnp.any((picked < size) & ~ok & (t >= _MIN_STEP))

        def search_body(c):
            t, r_t, ok = c
            go = ~ok & (t >= _MIN_STEP)
            t = jnp.where(go, t / 2, t)
            r_t = jnp.where(go[:, None], residual(z_s + t[:, None] * dz_s, data_s), r_t)
            ok = ok | (go & (jax.vmap(_merit)(r_t) <= (1.0 - 2 * _ARMIJO * t) * m0_s))
            return t, r_t, ok

        t_s, r_s, ok_s = jax.lax.while_loop(search_cond, search_body,
                                            (jnp.ones(n_search, dtype), r_new[row], picked >= size))
        waiting = rejected.at[picked].set(False, mode="drop")
        t = jnp.ones(size, dtype).at[picked].set(t_s, mode="drop")
        t = jnp.where(waiting, 0.0, t)
        r_t = r_new.at[picked].set(r_s, mode="drop")
        r_t = jnp.where(waiting[:, None], slots.r, r_t)
        found = (accepted | waiting).at[picked].set(ok_s, mode="drop")
        backtracked = ~accepted
        z_t = jnp.where(accepted[:, None], trial, slots.z + t[:, None] * dz)
        finite = jnp.all(jnp.isfinite(z_t), -1) & jnp.all(jnp.isfinite(r_t), -1)
        last = slots.start + 1 >= config.n_starts
        taken = (~waiting).astype(jnp.int32)  # 0 for a slot that waited for the line-search buffer
        give_up = ~converged & (~finite | ~found | (slots.steps_in_start + taken >= per_start))
        restart = give_up & ~last
        if config.method == "newton":
            J_t = jnp.where(waiting[:, None, None], slots.J, J_new)
        else:
            J_t = jnp.where(backtracked[:, None, None], _broyden(slots.J, z_t - slots.z, r_t - slots.r), J_new)
        status = jnp.where(converged, Status.CONVERGED, jnp.where(finite, Status.MAX_STEPS, Status.NONFINITE))
        # A converged case keeps its point (and retires); the others move to z_t or begin their next start.
        new = _Slot(z=jnp.where(converged[:, None], slots.z, z_t), r=jnp.where(converged[:, None], slots.r, r_t),
                    J=J_t, need_jac=backtracked & ~waiting if config.method == "newton" else jnp.zeros_like(converged),
                    start=slots.start, steps_in_start=slots.steps_in_start + taken, iterations=slots.iterations + taken,
                    step=step, status=status.astype(jnp.int32))
        if config.n_starts > 1:
            following = jnp.minimum(slots.start + 1, config.n_starts - 1)
            new = begin(new, restart, start_point(data, following), following)
        finished = converged | (~finite & last) | (new.iterations >= config.max_steps)
        return new, active & finished

    def cond(c):
        _, case, queue, _, _ = c
        return (queue < n_cases) | jnp.any(case != empty)

    def body(c):
        out, case, queue, slots, data = c
        case, queue, slots, data = jax.lax.cond(jnp.any(case == empty) & (queue < n_cases), refill,
                                                lambda c: c, (case, queue, slots, data))
        slots, finished = iterate(slots, data, case != empty)
        out, case = jax.lax.cond(jnp.any(finished), lambda c: retire(c, finished), lambda c: (c[0], c[1]),
                                 (out, case, slots, data))
        return out, case, queue, slots, data

    out = (jnp.zeros((n_cases, n), dtype), jnp.zeros(n_cases, jnp.int32), jnp.zeros(n_cases, jnp.int32),
           jnp.zeros(n_cases, dtype), jnp.zeros(n_cases, dtype))
    case = jnp.full(n_slots, empty, jnp.int32)
    data = take(zero)
    z0 = start_point(data, zero)
    slots = _Slot(z=z0, r=jnp.full_like(z0, jnp.inf), J=jnp.zeros((n_slots, n, n), dtype), need_jac=zero == 0,
                  start=zero, steps_in_start=zero, iterations=zero, step=jnp.full(n_slots, jnp.inf, dtype),
                  status=zero + Status.MAX_STEPS)
    out, *_ = jax.lax.while_loop(cond, body, (out, case, jnp.asarray(0, jnp.int32), slots, data))
    x, status, iterations, residual_norm, step_norm = out
    return x, RootStats(status, iterations, residual_norm, step_norm)
