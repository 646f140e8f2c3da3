"""Monte Carlo studies: statistics against a plain loop over the same samples, independence of the chunk size,
resuming after an interruption, accounting of failed samples, several operating points.

Every study here solves batches of 256 cases (chunk_size 256, or 128 at two operating points, or 200, which the
solver pads to 256), so the module compiles the solve once."""

import json

import numpy as np
import pytest
import scipy.stats

import railjax
from railjax._monte_carlo import OUTPUTS, PERCENTILES, evaluate, wilson_interval
from railjax._params import out_of_range, parameter_info
from railjax._quantiles import ALPHA
from railjax._sampling import points
from railjax._tolerances import bind, default_tolerances, values

P = railjax.Params()
SAMPLES, SEED = 1000, 3


@pytest.fixture(scope="module")
def study():
    return railjax.monte_carlo(samples=SAMPLES, seed=SEED, chunk_size=256)


def plain_loop(samples, seed, radius=280.0, speed=13.0, method="mc"):
    """The same samples drawn and solved directly by `railjax.solve` (default iteration cap), 256 at a time."""
    bound = bind(default_tolerances(), P)
    x = np.asarray(values(bound, points(method, seed, 0, samples, bound.dim)))
    in_range = ~np.any([out_of_range(x[:, j], parameter_info(n)) for j, n in enumerate(bound.names)], axis=0)
    parts = [railjax.solve(P.replace(**{n: x[lo:lo + 256, j] for j, n in enumerate(bound.names)}), radius, speed)
             for lo in range(0, samples, 256)]
    out = {k: np.concatenate([np.asarray(getattr(s, k)) for s in parts]) for k in (*OUTPUTS, "converged", "safe")}
    out["converged"] &= in_range
    return out


def test_statistics_match_a_plain_loop(study):
    ref = plain_loop(SAMPLES, SEED)
    ok = ref["converged"]
    assert study.samples == SAMPLES
    assert study.converged == ok.sum() and study.failed == SAMPLES - ok.sum()
    assert study.failed < 0.02 * SAMPLES
    for k in OUTPUTS:
        y = ref[k][ok]
        stats = getattr(study, k)
        np.testing.assert_allclose(stats["mean"], y.mean(), rtol=1e-12)
        np.testing.assert_allclose(stats["std"], y.std(ddof=1), rtol=1e-10)
        for name, q in PERCENTILES.items():
            exact = np.quantile(y, q, method="lower")
            assert abs(stats[name] - exact) <= ALPHA * exact, (k, name)
    unsafe = (ok & ~ref["safe"]).sum()
    assert unsafe > 0
    np.testing.assert_allclose(study.p_unsafe["estimate"], unsafe / ok.sum(), rtol=1e-15)
    low, _ = wilson_interval(unsafe, SAMPLES)
    _, high = wilson_interval(unsafe + study.failed, SAMPLES)
    np.testing.assert_allclose([study.p_unsafe["low"], study.p_unsafe["high"]], [low, high])
    assert study.p_unsafe["low"] < study.p_unsafe["estimate"] < study.p_unsafe["high"]


def test_wilson_interval_matches_scipy():
    for k, n in ((0, 1000), (7, 1000), (500, 1000), (1000, 1000)):
        ci = scipy.stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
        np.testing.assert_allclose(wilson_interval(k, n), (ci.low, ci.high), atol=1e-12)


def test_json_has_exactly_the_keys(study):
    out = json.loads(json.dumps(study.as_dict(), allow_nan=False))
    assert set(out) == {"samples", "converged", "failed", *OUTPUTS, "p_unsafe"}
    for k in OUTPUTS:
        assert set(out[k]) == {"mean", "std", *PERCENTILES}
    assert set(out["p_unsafe"]) == {"estimate", "low", "high", "confidence"}
    assert out["converged"] + out["failed"] == out["samples"] == SAMPLES


def test_result_does_not_depend_on_chunk_size(study):
    other = railjax.monte_carlo(samples=SAMPLES, seed=SEED, chunk_size=200)
    a, b = study.as_dict(), other.as_dict()
    assert (a["converged"], a["failed"], a["p_unsafe"]) == (b["converged"], b["failed"], b["p_unsafe"])
    for k in OUTPUTS:
        for s in PERCENTILES:
            assert a[k][s] == b[k][s]  # percentiles come from integer bucket counts
        np.testing.assert_allclose([a[k]["mean"], a[k]["std"]], [b[k]["mean"], b[k]["std"]], rtol=1e-12)
    for k, v in study.kept.items():
        if k != "values":
            np.testing.assert_array_equal(v, other.kept[k])


class Interrupt(Exception):
    pass


def test_resume_after_interruption_gives_the_same_result(study, tmp_path):
    out = tmp_path / "run.npz"
    calls = []

    def stop_after_two_chunks(done, total):
        calls.append(done)
        if len(calls) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        railjax.monte_carlo(samples=SAMPLES, seed=SEED, chunk_size=256, out=out, progress=stop_after_two_chunks)
    assert calls == [256, 512] and out.exists()
    resumed_from = []
    resumed = railjax.monte_carlo(samples=SAMPLES, seed=SEED, chunk_size=256, out=out,
                                  progress=lambda done, total: resumed_from.append(done))
    assert resumed_from == [768, 1000]  # only the chunks the interrupted run had not done
    assert resumed.as_dict() == study.as_dict()
    for k, v in study.kept.items():
        if k != "values":
            np.testing.assert_array_equal(v, resumed.kept[k])
    again = []
    assert railjax.monte_carlo(samples=SAMPLES, seed=SEED, chunk_size=256, out=out,
                               progress=lambda d, t: again.append(d)).as_dict() == study.as_dict()
    assert again == []  # a finished checkpoint is read, nothing is solved
    with pytest.raises(ValueError, match="holds a run with other arguments"):
        railjax.monte_carlo(samples=SAMPLES, seed=SEED + 1, chunk_size=256, out=out)
    (tmp_path / "junk.npz").write_text("not a checkpoint")
    with pytest.raises(ValueError, match="not a railjax Monte Carlo checkpoint"):
        railjax.monte_carlo(samples=SAMPLES, seed=SEED, chunk_size=256, out=tmp_path / "junk.npz")


def test_several_operating_points_in_one_call(study):
    both = railjax.monte_carlo(samples=SAMPLES, seed=SEED, radius=[250.0, 280.0], chunk_size=128)
    assert both.converged.shape == (2,) and both.radius.tolist() == [250.0, 280.0]
    for k in OUTPUTS:
        np.testing.assert_allclose(getattr(both, k)["mean"][1], getattr(study, k)["mean"], rtol=1e-12)
        assert getattr(both, k)["p50"][1] == getattr(study, k)["p50"]
    assert both.converged[1] == study.converged
    # a sharper curve pushes harder on the flange (Eq. 12)
    assert both.derailment_force["mean"][0] > both.derailment_force["mean"][1]
    out = both.as_dict()
    assert out["radius"] == [250.0, 280.0] and len(out["derailment_force"]["mean"]) == 2


def test_sobol_method_is_reproducible_and_accounts_for_every_sample():
    a = railjax.monte_carlo(samples=512, seed=1, chunk_size=256, method="sobol")
    assert a.as_dict() == railjax.monte_carlo(samples=512, seed=1, chunk_size=256, method="sobol").as_dict()
    assert a.converged + a.failed == 512
    friction = a.kept["values"]["friction"]
    assert np.array_equal(np.sort(np.floor((friction - 0.18) / 0.22 * 512)), np.arange(512))  # stratified


def test_out_of_range_draws_are_failed_not_solved():
    """A normal tolerance passes the 6σ check, but the extreme point u = 2⁻³³ lies 6.4σ out: that draw leaves the
    accepted range (primary_ky > 0) and must be counted as failed."""
    bound = bind({"primary_ky": railjax.Tolerance("normal", cov=0.16)}, P)
    u = np.full((256, 1), 0.5)
    u[0] = 2.0**-33
    chunk = evaluate(bound, u, P, np.array([280.0]), np.array([13.0]), "paper")
    assert not chunk["in_range"][0] and chunk["in_range"][1:].all()
    assert not chunk["converged"][0, 0] and chunk["converged"][1:, 0].all()
    assert chunk["values"][0, 0] == P.primary_ky  # solved (harmlessly) at the nominal value instead


@pytest.mark.parametrize("kwargs, message", [
    (dict(samples=0), "samples must be an integer in"),
    (dict(samples=2.5), "samples must be an integer in"),
    (dict(chunk_size=0), "chunk_size must be an integer"),
    (dict(seed=-1), "seed must be an integer"),
    (dict(method="lhs"), "method must be one of mc, sobol"),
    (dict(radius=[280.0, 300.0], speed=[10.0, 12.0, 13.0]), "radius and speed must be numbers or arrays"),
    (dict(tolerances={"stiffness": railjax.Tolerance("normal", cov=0.1)}), "unknown parameter 'stiffness'"),
    (dict(params=P.replace(friction=1.5)), "parameter friction = 1.5 is outside"),
    (dict(params=P.replace(cant=np.zeros(2))), "params must be one vehicle"),
])
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        railjax.monte_carlo(**{"samples": 10, **kwargs})
