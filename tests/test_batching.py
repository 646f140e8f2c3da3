"""Chunked, bucketed, sharded and Dask execution (`railjax._batching`)."""

import dataclasses
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import railjax
from railjax import _batching
from railjax._solve import _solve_flat

FIELDS = ("q", "flange_forces", "derailment_force", "creep_force", "nadal_ratio", "converged", "status",
          "iterations")
# solve's kernel options, as `railjax.solve` passes them in float64
STATIC = dict(model="paper", method="newton", rtol=1e-10, atol=1e-10,
              max_steps=railjax.solve.__kwdefaults__["max_steps"])


def _affine(x, *, scale):
    """A cheap kernel that also reports the batch size it was called with."""
    return dict(y=scale * x + 1.0, size=jnp.full(x.shape, x.shape[0]))


def _noisy(x, keys, *, scale):
    """A cheap kernel with a random draw per case."""
    return scale * x + jax.vmap(jax.random.normal)(keys)


@dataclasses.dataclass(frozen=True)
class _Cases:
    """Inputs of cases start … stop − 1 of `_noisy`: the index and its key."""

    seed: int

    def __call__(self, start, stop):
        return np.arange(start, stop, dtype=float), _batching.case_keys(jax.random.key(self.seed), start, stop)


@pytest.fixture(scope="module")
def cases():
    rng = np.random.default_rng(3)
    return rng.uniform(150.0, 1500.0, 12), rng.uniform(1.0, 25.0, 12)


@pytest.fixture(scope="module")
def one_by_one(cases):
    """Each case solved alone (padded to the smallest bucket with copies of itself)."""
    sols = [railjax.solve(radius=r, speed=v) for r, v in zip(*cases, strict=True)]
    return {f: np.stack([np.asarray(getattr(s, f)) for s in sols]) for f in FIELDS}


def _flat_inputs(radius, speed):
    params = jax.tree_util.tree_map(np.asarray, railjax.Params())  # scalars shared by every case, as in solve
    return params, np.asarray(radius, float), np.asarray(speed, float)


def test_bucket_sizes_are_few_and_waste_at_most_half():
    chunk = 1024
    buckets = {n: _batching.bucket_size(n, chunk) for n in range(1, 3000)}
    assert len(set(buckets.values())) == 8  # 8, 16, …, 1024
    for n, b in buckets.items():
        assert b == chunk or b >= n
        assert b >= 8 or b == chunk
        assert n < 8 or b < 2 * n or b == chunk
    assert _batching.bucket_size(600, chunk) == _batching.bucket_size(1000, chunk)
    assert _batching.bucket_size(5, 4) == 4


def test_a_new_batch_size_of_the_same_order_does_not_recompile():
    leaves, batched, treedef = _batching._flatten((np.zeros(9),))
    program, _ = _batching._compiled(_affine, (("scale", 2.0),), None, treedef, _batching._signature(leaves, batched))
    before = program._cache_size()
    for n in (9, 12, 16):
        x = np.arange(n, dtype=float)
        out = _batching.map_batch(_affine, (x,), static=dict(scale=2.0))
        np.testing.assert_array_equal(out["y"], 2.0 * x + 1.0)
        assert out["y"].shape == (n,)
    assert program._cache_size() == before + 1
    _batching.map_batch(_affine, (np.arange(17.0),), static=dict(scale=2.0))
    assert program._cache_size() == before + 2


def test_every_call_has_the_chunk_size_and_at_most_two_chunks_are_alive():
    n, chunk = 50, 8
    calls = []

    def make_inputs(start, stop):
        calls.append((start, stop))
        return (np.arange(start, stop, dtype=float),)

    task = _batching._ChunkTask(_affine, (("scale", 3.0),), make_inputs, None, n, chunk)
    done = []
    for lo, out in _batching._run_local(task, range(0, n, chunk)):
        assert len(calls) - len(done) <= 2  # built but not yet collected
        assert (out["size"] == chunk).all()  # the kernel always saw a full, padded chunk
        done.append(lo)
    assert all(stop - start <= chunk for start, stop in calls)
    assert done == list(range(0, n, chunk))
    out = _batching.map_cases(_affine, make_inputs, n, static=dict(scale=3.0), chunk_size=chunk)
    np.testing.assert_array_equal(out["y"], 3.0 * np.arange(n) + 1.0)


def test_chunked_solve_is_bit_for_bit_the_case_by_case_solve(cases, one_by_one):
    """Cases solved with different neighbours and padding (two chunks of 8) give the same bits as alone."""
    out = _batching.map_cases(_solve_flat, lambda lo, hi: jax.tree_util.tree_map(
        lambda a: a[lo:hi] if np.ndim(a) else a, _flat_inputs(*cases)), 12, static=STATIC, chunk_size=8)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(out, f), one_by_one[f], err_msg=f)
    assert out.converged.all()


def test_sharded_over_two_cpu_devices_matches_one_device(tmp_path, cases, one_by_one):
    """With two host devices the batch is split by `shard_map` (no hang: the elimination is our own, not LAPACK),
    and gives the one-device numbers to rounding."""
    np.savez(tmp_path / "cases.npz", radius=cases[0], speed=cases[1])
    script = textwrap.dedent(f"""
        import sys
        import jax, numpy as np, railjax
        from railjax import _batching, _solve
        assert jax.local_device_count() == 2, jax.devices()
        leaves, batched, treedef = _batching._flatten((np.zeros(8),))
        assert _batching._local_program(_solve._solve_flat, (), treedef, _batching._signature(leaves, batched))[1] == 2
        data = np.load(sys.argv[1])
        sol = railjax.solve(radius=data["radius"], speed=data["speed"])
        np.savez(sys.argv[2], **{{f: np.asarray(getattr(sol, f)) for f in {FIELDS!r}}})
    """)
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip())
    subprocess.run([sys.executable, "-c", script, str(tmp_path / "cases.npz"), str(tmp_path / "out.npz")],
                   env=env, check=True, timeout=300)
    sharded = np.load(tmp_path / "out.npz")
    for f in FIELDS:
        ref = one_by_one[f]
        if ref.dtype.kind == "f":
            scale = np.max(np.abs(ref), axis=0)  # rounding relative to each component's size
            np.testing.assert_allclose(sharded[f], ref, rtol=1e-12, atol=1e-12 * np.max(scale), err_msg=f)
        else:
            np.testing.assert_array_equal(sharded[f], ref, err_msg=f)


def test_case_keys_do_not_depend_on_the_chunking():
    key = jax.random.key(7)
    whole = jax.random.key_data(_batching.case_keys(key, 0, 10))
    parts = jnp.concatenate([jax.random.key_data(_batching.case_keys(key, a, b)) for a, b in ((0, 3), (3, 10))])
    np.testing.assert_array_equal(whole, parts)
    assert len(np.unique(np.asarray(whole), axis=0)) == 10


def test_dask_local_cluster_gives_the_in_process_numbers(monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(_batching, "_CHUNKS_PER_TASK", 2)  # 45 cases in tasks of 16 (or 32): several tasks
    n = 45
    local = _batching.map_cases(_noisy, _Cases(seed=1), n, static=dict(scale=2.0), chunk_size=8)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        remote = _batching.map_cases(_noisy, _Cases(seed=1), n, static=dict(scale=2.0), chunk_size=8,
                                     client=client)
        other_split = _batching.map_cases(_noisy, _Cases(seed=1), n, static=dict(scale=2.0), chunk_size=16,
                                          client=client)
    np.testing.assert_array_equal(remote, local)
    np.testing.assert_array_equal(other_split, local)
    assert np.std(local - 2.0 * np.arange(n)) > 0.5  # the draws are there


def test_progress_bar_goes_to_stderr(capsys):
    _batching.map_cases(_affine, lambda a, b: (np.arange(a, b, dtype=float),), 20, static=dict(scale=1.0),
                        chunk_size=8, progress=True)
    captured = capsys.readouterr()
    assert "20/20 cases" in captured.err and captured.out == ""


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "8"])
def test_chunk_size_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match="chunk_size"):
        _batching.map_cases(_affine, lambda a, b: (np.arange(a, b, dtype=float),), 4, static=dict(scale=1.0),
                            chunk_size=bad)
