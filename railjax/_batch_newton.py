"""Plain Newton iterations on a whole batch at once, laid out batch-last: the fast first pass of the batched solve.

Every unknown and every residual row is one array over the cases (a structure of arrays), so each operation of the
residual, of its Jacobian and of the elimination is one elementwise kernel streaming over the batch, which XLA
vectorises. Column j of the Jacobian is the forward derivative (`jax.jvp`) with respect to unknown j alone: JAX
carries it only through the operations that unknown reaches, so the sparse couplings of the quarter vehicle cost
what they are, not a dense 10 × 10 sweep. The Newton matrix is solved by elimination written out entry by entry
(`_linalg.eliminate`).

The steps are undamped, from one starting point, until every case has passed `find_root`'s convergence test or
`max_steps` is reached; a case stops at the first iterate that passes it. This is several times faster than the
globalised solver on the cases it solves (benchmarks/README.md), and those are nearly all of them. Cases it leaves
unconverged, a step overshooting into the wrong contact state for instance, go to `_solver.find_root` (the caller,
`railjax._solve`, does that); so this pass decides only how fast a case is solved, not whether.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import _linalg


class BatchStats(NamedTuple):
    """Per case: `converged` (bool), `iterations` (Jacobian evaluations), `residual_norm` and `step_norm` at the
    returned iterate (as `_solver.RootStats`)."""

    converged: jax.Array
    iterations: jax.Array
    residual_norm: jax.Array
    step_norm: jax.Array


def newton_batch(fn, x0, *, x_scale, r_scale, contact_state, rtol, atol, max_steps):
    """Newton's method on `fn(x) = 0` for a batch laid out batch-last.

    **Arguments:**
    - `fn`: a sequence of n arrays (the unknowns, one array over the cases each) ↦ the residual, shape (n, *batch).
    - `x0`: the starting point, (n, *batch); `x_scale`, `r_scale`: sequences of n typical sizes of the unknowns and
      of the rows (arrays that broadcast against the batch).
    - `contact_state`: x (n, *batch) ↦ integer array of the complementarity branch of every case.
    - `rtol`, `atol`, `max_steps`: as in `_solver.find_root`, whose convergence test this applies (in scaled
      variables: max |r| ≤ atol, max |Δz| ≤ rtol · max(1, max |z|), finite values and a settled contact state).

    **Returns:** `(x, BatchStats)`, x (n, *batch) at the first iterate that passed the test (the last one where
    none did).
    """
    n = len(x0)

    def scaled(z):
        r = fn(tuple(zi * si for zi, si in zip(z, x_scale, strict=True)))
        return [r[i] / r_scale[i] for i in range(n)]

    def state(z):
        return contact_state(jnp.stack([zi * si for zi, si in zip(z, x_scale, strict=True)]))

    def column(z, j):
        one = jnp.ones_like(z[j])
        return jax.jvp(lambda zj: scaled((*z[:j], zj, *z[j + 1:])), (z[j],), (one,))[1]

    def body(carry):
        k, z, done, stats = carry
        zt = tuple(z)
        r = scaled(zt)
        columns = [column(zt, j) for j in range(n)]
        dz = jnp.stack(_linalg.eliminate([[columns[j][i] for j in range(n)] for i in range(n)], [-ri for ri in r]))
        r = jnp.stack(r)
        residual_norm = jnp.max(jnp.abs(r), axis=0)
        step = jnp.max(jnp.abs(dz), axis=0) / jnp.maximum(jnp.max(jnp.abs(z), axis=0), 1.0)
        finite = jnp.all(jnp.isfinite(z) & jnp.isfinite(r) & jnp.isfinite(dz), axis=0)
        settled = jnp.all(state(zt) == state(tuple(z + dz)), axis=0)
        passed = ~done & finite & (residual_norm <= atol) & (step <= rtol) & settled
        stats = BatchStats(converged=done | passed, iterations=stats.iterations + ~done,
                           residual_norm=jnp.where(done, stats.residual_norm, residual_norm),
                           step_norm=jnp.where(done, stats.step_norm, step))
        done = done | passed
        return k + 1, jnp.where(done, z, z + dz), done, stats

    def cond(carry):
        k, _, done, _ = carry
        return (k < max_steps) & ~jnp.all(done)

    z0 = jnp.stack([xi / si for xi, si in zip(x0, x_scale, strict=True)])
    batch = z0.shape[1:]
    done = jnp.zeros(batch, bool)
    stats = BatchStats(done, jnp.zeros(batch, jnp.int32), jnp.full(batch, jnp.inf, z0.dtype),
                       jnp.full(batch, jnp.inf, z0.dtype))
    _, z, _, stats = jax.lax.while_loop(cond, body, (jnp.asarray(0), z0, done, stats))
    return jnp.stack([zi * si for zi, si in zip(z, x_scale, strict=True)]), stats
