"""Batched execution of a flat, vmapped kernel: fixed-size chunks of bounded memory, padded batch sizes so that a
new batch size of the same order reuses the compiled program, sharding over every local device
(`jax.sharding`), and the same chunks farmed out to the workers of a Dask cluster.

A *kernel* is a plain function `fn(*args, **static)` whose array arguments all carry the batch on their leading
axis and whose cases are independent (a `vmap` of a one-case function). It must be importable by name (defined at
module level) so that Dask workers unpickle the same function and reuse their compiled copy.
"""

import dataclasses
import functools
import itertools
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

DEFAULT_CHUNK_SIZE = 2**12
"""Cases per compiled call. On the 2-core development machine (10⁵ random cases of benchmarks/throughput.py) the
solve ran 295 000, 277 000, 375 000 and 399 000 cases/s in chunks of 512, 1024, 2048 and 4096 on one CPU device
and 330 000, 433 000 and 508 000 cases/s in chunks of 1024, 2048 and 4096 on two (each device taking half a
chunk). The compiled kernel alone on two devices ran 579 000 cases/s in chunks of 4096 and 437 000 in chunks of
8192, whose working set leaves the L2 cache."""

_CHUNKS_PER_TASK = 16
"""Chunks per Dask task, so that a task is worth its scheduling (about 0.5 s of work) yet many remain to balance
the workers."""

_MIN_BUCKET = 8


def check_chunk_size(chunk_size) -> int:
    """`chunk_size` as a positive int (`DEFAULT_CHUNK_SIZE` for None), or `ValueError`."""
    if chunk_size is None:
        return DEFAULT_CHUNK_SIZE
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    return int(chunk_size)


def bucket_size(n: int, chunk_size: int) -> int:
    """Cases per call for a batch of `n`: the next power of two ≥ n (at least 8), at most `chunk_size`.

    Batches of the same order share a size and so a compiled program; the padding costs at most 2×.
    """
    return min(max(_MIN_BUCKET, 1 << (n - 1).bit_length()), chunk_size)


@functools.cache
def _traced(fn, static: tuple):
    """`fn` with its static options, jitted, for the plain call under a JAX transformation."""
    return jax.jit(functools.partial(fn, **dict(static)))


def _packable(leaf) -> bool:
    return not jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.extended)  # PRNG keys travel as they are


def _signature(leaves, batched) -> tuple:
    """Per leaf: whether it carries the batch, its dtype (None: not packed) and its shape per case."""
    return tuple((b, np.dtype(v.dtype).str if _packable(v) else None, tuple(np.shape(v)[1:] if b else np.shape(v)))
                 for v, b in zip(leaves, batched, strict=True))


def _groups(signature) -> dict:
    """Leaf indices by (batched, dtype): each group travels as one array, the unpackable leaves (key None) alone."""
    groups = {}
    for i, (b, dtype, _) in enumerate(signature):
        groups.setdefault((b, dtype) if dtype is not None else ("alone", i), []).append(i)
    return groups


def _pack(arrays, batched: bool, module=np):
    """Arrays of one dtype as one: (cases, columns) when they carry the batch, else (columns,)."""
    if batched:
        return module.concatenate([module.reshape(a, (a.shape[0], -1)) for a in arrays], axis=1)
    return module.stack([module.reshape(a, ()) for a in arrays])


def _unpack(pack, tails, batched: bool):
    """The arrays of `_pack`, given their shapes per case."""
    out, col = [], 0
    for tail in tails:
        width = math.prod(tail)
        part = pack[:, col:col + width] if batched else pack[col]
        out.append(part.reshape((pack.shape[0], *tail)) if batched else part)
        col += width
    return out


@functools.cache
def _compiled(fn, static: tuple, devices: tuple | None, treedef, signature: tuple):
    """`fn` with its static options as a jitted program of the packed arguments (`_call`), and its layout: the
    `inputs` groups of `_groups` and the `outputs` packs (filled when the program is first traced). Arguments and
    outputs travel as one array per dtype (and per batched or shared), so that a call costs a few transfers
    instead of one per leaf. Over several devices each runs the kernel on its own slice of the batch
    (`shard_map`), so no device waits for another's Newton loop and no collective is needed."""
    groups = _groups(signature)
    layout = dict(inputs=groups)

    def f(*packs):
        leaves = [None] * len(signature)
        for (kind, _), index, pack in zip(groups, groups.values(), packs, strict=True):
            if kind == "alone":
                leaves[index[0]] = pack
            else:
                parts = _unpack(pack, [signature[i][2] for i in index], kind)
                for i, part in zip(index, parts, strict=True):
                    leaves[i] = part
        out = fn(*jax.tree_util.tree_unflatten(treedef, leaves), **dict(static))
        flat, tree = jax.tree_util.tree_flatten(out)
        by_dtype = {}
        for i, v in enumerate(flat):
            by_dtype.setdefault(np.dtype(v.dtype).str, []).append(i)
        layout.update(tree=tree, n=len(flat),
                      outputs=[(index, [flat[i].shape[1:] for i in index]) for index in by_dtype.values()])
        return tuple(_pack([flat[i] for i in index], True, jnp) for index in by_dtype.values())

    if devices is not None:
        mesh = Mesh(np.array(devices), ("batch",))
        specs = tuple(PartitionSpec("batch") if signature[index[0]][0] else PartitionSpec()
                      for index in groups.values())
        # The loop carries of a vmapped while_loop start out unbatched; the per-shard computation is purely
        # elementwise over the batch, so the varying-manual-axes check has nothing to protect here.
        f = jax.shard_map(f, mesh=mesh, in_specs=specs, out_specs=PartitionSpec("batch"), check_vma=False)
    return jax.jit(f), layout


def _local_program(fn, static: tuple, treedef, signature: tuple):
    """The compiled kernel for this process's local devices with its output layout, and the multiple the batch
    must be padded to."""
    devices = tuple(jax.local_devices())
    return _compiled(fn, static, devices if len(devices) > 1 else None, treedef, signature), len(devices)


def _flatten(args):
    """The leaves of `args`, which of them carry the batch (those that are not scalars), and the tree."""
    leaves, treedef = jax.tree_util.tree_flatten(args)
    return leaves, tuple(np.ndim(v) > 0 for v in leaves), treedef


def _pad(leaf, size: int):
    """Repeat the last case up to `size` cases: padding with a real case keeps a chunk's Newton loop (which runs
    until its slowest case has converged) as short as the real cases need."""
    n = leaf.shape[0]
    return leaf if n == size else leaf[np.minimum(np.arange(size), n - 1)]


def _call(fn, static: tuple, args, size: int):
    """Start the kernel on one chunk of `args` (at most `size` cases), padded to `size`; returns a function that
    waits for it and gives the outputs in host memory (with the padding)."""
    leaves, batched, treedef = _flatten(args)
    signature = _signature(leaves, batched)
    (program, layout), _ = _local_program(fn, static, treedef, signature)
    packs = []
    for (kind, _), index in layout["inputs"].items():
        if kind == "alone":
            v = leaves[index[0]]
            packs.append(_pad(v, size) if batched[index[0]] else v)
        else:
            pack = _pack([np.asarray(leaves[i]) for i in index], kind)
            packs.append(_pad(pack, size) if kind else pack)
    out = program(*packs)

    def fetch():
        flat = [None] * layout["n"]
        for (index, tails), pack in zip(layout["outputs"], out, strict=True):
            for i, part in zip(index, _unpack(np.asarray(pack), tails, True), strict=True):
                flat[i] = part
        return jax.tree_util.tree_unflatten(layout["tree"], flat)

    return fetch


def _round_up(n: int, multiple: int) -> int:
    return -(-n // multiple) * multiple


@dataclasses.dataclass(frozen=True)
class Fallback:
    """A second kernel for the cases that the first leaves unsolved.

    `needs(outputs)` marks them (on the host, before any `select`); `fn` (same arguments and static options as
    the first kernel) solves them, gathered from their chunk `size` at a time, so that it has one compiled
    program and is compiled only if some case needs it; `combined` does both in one program, for use under a JAX
    transformation, where the host cannot step in between. All three are module-level functions (they pickle by
    reference to Dask workers)."""

    fn: Callable
    needs: Callable
    combined: Callable
    size: int = 64


def map_batch(fn, args: tuple, *, static: dict, chunk_size: int | None = None, fallback: Fallback | None = None):
    """`fn(*args, **static)` for arrays that carry the batch on their leading axis (or are scalars shared by every
    case), run in chunks of at most `chunk_size` cases, each padded to a bucketed size and sharded over the local
    devices, with the `fallback` kernel for the cases `fn` leaves (`map_cases`). Returns the outputs as JAX arrays
    with the batch in front, as one call would.

    Under a JAX transformation (tracer arguments) it is the plain call of `fn` (or `fallback.combined`): the
    enclosing `jit`, `vmap` or `grad` decides layout and placement.
    """
    leaves, batched, treedef = _flatten(args)
    n = next(v.shape[0] for v, b in zip(leaves, batched, strict=True) if b)
    if any(isinstance(v, jax.core.Tracer) for v in leaves) or n == 0:
        return _traced(fn if fallback is None else fallback.combined, tuple(sorted(static.items())))(*args)
    # Host views of the batched inputs: slicing a chunk out of them costs no dispatch, and the outputs gathered
    # on the host need no collective between devices.
    host = tuple(np.asarray(v) if b else v for v, b in zip(leaves, batched, strict=True))
    out = map_cases(fn, _Slices(host, batched, treedef), n, static=static, chunk_size=chunk_size,
                    fallback=fallback)
    return jax.tree_util.tree_map(jnp.asarray, out)


@dataclasses.dataclass(frozen=True)
class _Slices:
    """`(start, stop) -> args` of `map_batch`: the batched leaves sliced, the shared ones as they are."""

    leaves: tuple
    batched: tuple[bool, ...]
    treedef: Any

    def __call__(self, start: int, stop: int):
        return jax.tree_util.tree_unflatten(self.treedef, [v[start:stop] if b else v for v, b in
                                                           zip(self.leaves, self.batched, strict=True)])


@dataclasses.dataclass(frozen=True)
class _ChunkTask:
    """The chunks of a `map_cases` run: `dispatch` and `fetch` one chunk in this process, or call it with a span
    of chunks on a Dask worker (it pickles by value, its kernel and functions by reference)."""

    fn: Callable
    static: tuple
    make_inputs: Callable
    select: Callable | None
    n: int
    step: int
    fallback: Fallback | None = None

    def _selected(self, out):
        return out if self.select is None else self.select(out)

    def dispatch(self, lo: int):
        """Start the chunk at case `lo` (asynchronously) and return what `fetch` needs: its span, its inputs and
        the function that waits for its outputs."""
        hi = min(lo + self.step, self.n)
        inputs = self.make_inputs(lo, hi)
        return lo, hi, inputs, _call(self.fn, self.static, inputs, _round_up(self.step, jax.local_device_count()))

    def fetch(self, started) -> tuple[int, Any]:
        """Wait for a dispatched chunk; its (selected) outputs in host memory, padding removed, with the cases
        that the fallback is for solved by it."""
        lo, hi, inputs, wait = started
        out = wait()
        index = [] if self.fallback is None else np.flatnonzero(np.asarray(self.fallback.needs(out))[: hi - lo])
        out = jax.tree_util.tree_map(lambda a: a[: hi - lo], self._selected(out))
        if len(index):
            out = jax.tree_util.tree_map(np.array, out)  # writable copies
            size = _round_up(self.fallback.size, jax.local_device_count())
            for k in range(0, len(index), self.fallback.size):
                part = index[k:k + self.fallback.size]
                picked = jax.tree_util.tree_map(lambda a, part=part: a[part] if np.ndim(a) else a, inputs)
                new = self._selected(_call(self.fallback.fn, self.static, picked, size)())
                jax.tree_util.tree_map(lambda o, v, part=part: o.__setitem__(part, v[: len(part)]), out, new)
        return lo, out

    def __call__(self, lo: int, hi: int) -> tuple[int, Any]:
        """Cases `lo … hi − 1` (several chunks, on a Dask worker) in host memory."""
        parts = [out for _, out in _run_local(self, range(lo, hi, self.step))]
        return lo, jax.tree_util.tree_map(lambda *a: np.concatenate(a), *parts)


def _run_local(task: _ChunkTask, starts):
    """Chunks in order, one dispatched ahead: the host builds chunk k + 1 while the devices solve chunk k, and at
    most two chunks are alive at a time."""
    started = None
    for lo in starts:
        ahead = task.dispatch(lo)
        if started is not None:
            yield task.fetch(started)
        started = ahead
    if started is not None:
        yield task.fetch(started)


def _run_dask(client, task: _ChunkTask):
    """Tasks of `_CHUNKS_PER_TASK` chunks on the workers of a `dask.distributed.Client`, at most two per worker
    thread in flight (so memory on the client stays bounded too), in order of completion."""
    from distributed import as_completed

    span = task.step * _CHUNKS_PER_TASK
    spans = ((lo, min(lo + span, task.n)) for lo in range(0, task.n, span))
    width = 2 * max(1, sum(client.nthreads().values()))
    running = as_completed([client.submit(task, *s, pure=False) for s in itertools.islice(spans, width)],
                           with_results=True)
    for _, result in running:
        yield result
        for s in itertools.islice(spans, 1):
            running.add(client.submit(task, *s, pure=False))


class ProgressBar:
    """A one-line progress bar on stderr, redrawn at most 10 times a second."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.done = total, enabled, 0
        self.start = self.last = time.perf_counter()

    def update(self, count: int) -> None:
        self.done += count
        now = time.perf_counter()
        if self.enabled and (now - self.last > 0.1 or self.done == self.total):
            self.last = now
            width = 30
            filled = width * self.done // self.total
            rate = self.done / max(now - self.start, 1e-9)
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} cases, "
                             f"{rate:,.0f}/s")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def map_cases(fn, make_inputs: Callable, n: int, *, static: dict, chunk_size: int | None = None,
              select: Callable | None = None, client=None, progress: bool = False, fallback: Fallback | None = None):
    """`fn` over `n` cases whose inputs `make_inputs(start, stop)` builds one chunk at a time, so that memory is
    bounded by the chunk size plus the collected outputs (which `select`, applied to each chunk's outputs as they
    arrive in host memory, can thin out).

    **Arguments:**
    - `fn`, `static`: the kernel and its static options (module docstring).
    - `make_inputs`: `(start, stop) -> args` for cases `start … stop − 1`, a function of the case indices only, so
      that results do not depend on the chunking; random inputs draw from `case_keys(key, start, stop)`.
    - `chunk_size`: cases per compiled call (`DEFAULT_CHUNK_SIZE` when None).
    - `client`: a `dask.distributed.Client`; the chunks then run on its workers (a task is several chunks), each
      with the same kernel compiled once per worker process. `make_inputs` and `select` must pickle.
    - `progress`: draw a progress bar on stderr.
    - `fallback`: a `Fallback` kernel for the cases `fn` leaves, run on them right after their chunk.

    **Returns:** the outputs as numpy arrays with the `n` cases in front.
    """
    if n < 1:
        raise ValueError(f"the number of cases must be at least 1, got {n}")
    step = bucket_size(n, check_chunk_size(chunk_size))
    task = _ChunkTask(fn, tuple(sorted(static.items())), make_inputs, select, n, step, fallback)
    chunks = _run_local(task, range(0, n, step)) if client is None else _run_dask(client, task)
    results, bar = None, ProgressBar(n, progress)
    try:
        for lo, out in chunks:
            if results is None:
                results = jax.tree_util.tree_map(lambda a: np.empty((n, *a.shape[1:]), a.dtype), out)
            jax.tree_util.tree_map(lambda r, a: r.__setitem__(slice(lo, lo + a.shape[0]), a), results, out)
            bar.update(len(jax.tree_util.tree_leaves(out)[0]))
    finally:
        bar.close()
    return results


def case_keys(key, start: int, stop: int):
    """PRNG keys of cases `start … stop − 1`: `jax.random.fold_in(key, index)`, the same whichever chunk or worker
    a case falls in."""
    return jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(start, stop))
