"""Small dense linear solves written out as array operations, one system at a time (batch with `vmap`).

No LAPACK call inside the compiled loop: that keeps the kernel safe to shard across CPU devices (issue 3), and for
10×10 systems under `vmap` the elimination written out entry by entry is several times faster than the batched
LAPACK solve (benchmarks/README.md, "The linear solve").
"""

import jax
import jax.numpy as jnp


def solve(matrix, rhs, *, pivoting: bool = True):
    """Solve `matrix @ x = rhs` for one small square system by Gaussian elimination.

    With `pivoting` (the default) each step brings the row of largest magnitude in the pivot column to the top
    (partial pivoting, the rows swapped by a one-hot blend rather than a gather). `pivoting=False` eliminates in
    the natural order with every matrix entry a separate scalar, which under `vmap` becomes a chain of fused
    elementwise kernels over the batch, about 8× faster. It is safe only for matrices whose leading principal
    minors stay well away from zero, such as the scaled Newton matrices of the quarter-vehicle residual (`_solver`
    gives the evidence). A zero pivot gives a non-finite solution, never an exception.
    """
    if not pivoting:
        return _eliminate_in_order(matrix, rhs)
    n = matrix.shape[-1]
    a = jnp.concatenate([matrix, rhs[:, None]], axis=1)
    upper = []  # upper[k]: row k of U beside the transformed right-hand side, columns k..n
    for _ in range(n):
        if a.shape[0] > 1:
            rows = jnp.arange(a.shape[0])
            onehot = (rows == jnp.argmax(jnp.abs(a[:, 0]))).astype(a.dtype)
            pivot_row = onehot @ a
            a = a + jnp.outer((rows == 0).astype(a.dtype) - onehot, pivot_row - a[0])
        upper.append(a[0])
        a = a[1:, 1:] - jnp.outer(a[1:, 0] / a[0, 0], a[0, 1:])
    x = []  # x[j] is unknown n−1−j
    for k in reversed(range(n)):
        row = upper[k]
        s = row[-1] - sum(row[n - k - 1 - j] * xj for j, xj in enumerate(x))
        x.append(s / row[0])
    return jnp.stack(x[::-1])


@jax.custom_batching.custom_vmap
def _eliminate_in_order(matrix, rhs):
    """Gaussian elimination without row exchanges on scalar entries, then back substitution."""
    n = matrix.shape[-1]
    return jnp.stack(eliminate([[matrix[i, j] for j in range(n)] for i in range(n)],
                                         [rhs[i] for i in range(n)]))


@_eliminate_in_order.def_vmap
def _eliminate_batch_last(axis_size, in_batched, matrix, rhs):
    """The batched elimination on entries laid out batch-last: each entry a contiguous vector over the batch, so
    that every elementwise kernel streams through memory instead of striding across the cases' matrices."""
    matrix, rhs = (v if batched else jnp.broadcast_to(v, (axis_size, *v.shape))
                   for v, batched in zip((matrix, rhs), in_batched, strict=True))
    n = matrix.shape[-1]
    # The barrier keeps XLA from fusing the transposition into every consumer (which would stride again).
    m, r = jax.lax.optimization_barrier((jnp.moveaxis(matrix, 0, -1), jnp.moveaxis(rhs, 0, -1)))
    x = eliminate([[m[i, j] for j in range(n)] for i in range(n)], [r[i] for i in range(n)])
    return jnp.moveaxis(jnp.stack(x), -1, 0), True


def eliminate(a, b):
    """Solve a x = b by elimination in the natural order and back substitution, on nested lists of entries `a[i][j]`
    and `b[i]` (arrays of one shape, or broadcasting: each entry may hold a whole batch); returns the list of x_i."""
    n = len(b)
    a = [list(row) for row in a]
    b = list(b)
    for k in range(n):
        inverse = 1.0 / a[k][k]
        for i in range(k + 1, n):
            factor = a[i][k] * inverse
            a[i] = a[i][:k + 1] + [a[i][j] - factor * a[k][j] for j in range(k + 1, n)]
            b[i] = b[i] - factor * b[k]
    x = [None] * n
    for k in reversed(range(n)):
        x[k] = (b[k] - sum(a[k][j] * x[j] for j in range(k + 1, n))) / a[k][k]
    return x
