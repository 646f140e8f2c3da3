"""Convergence map of `railjax.solve` over a wide design space (issue 6), with an independent check.

    python experiments/convergence_map.py [--cases 1000000] [--chunk 100000] [--seed 0] [--check 2000]

Samples every suspension and creep stiffness ×0.3–×3 (log-uniform), K̄x = 0 in half the cases and
K̄y·(×0.3–×3) in the other half, radius 100–5000 m (log-uniform) and straight track (5 %), speed 0–35 m/s
(1 % exactly 0), friction 0.1–0.6, cant −0.02–0.15 rad and flangeway clearance 3–12 mm (uniform), solves them in
equal chunks (one compiled program) and writes experiments/out/convergence_map.json and convergence_map.png:
convergence rate, status counts, iteration histogram, failure rates by parameter bin and by contact state, the
failed cases, and the agreement of a random subset of converged cases with an independent NumPy implementation
of the equations.

The independent implementation transcribes the matrix A(q) and b of Eq. 11 from the table in MODEL.md (not
railjax's residual) and enumerates the nine flange contact states (free, outer, inner rail for each wheelset):
each state is a smooth system (the wheelset's lateral coordinate held at ±c − y0 with its flange force unknown,
or the force zero), solved by damped Newton in NumPy and cross-checked by `scipy.optimize.root`; a state is valid
when its solution satisfies gap ≥ 0 and force ≥ 0 on both rails (Sect. 4.1). Failed cases go through the same
enumeration, which says whether a solution exists there and which contact state it has.
"""

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import scipy.optimize

import railjax
from railjax._io import atomic_write, save_figure

OUT = Path(__file__).parent / "out"
DEFAULT = railjax.Params()
STIFFNESSES = ("primary_kx", "primary_ky", "secondary_ky", "c11", "c22", "c23")
SPACE = {
    **{name: f"{getattr(DEFAULT, name):g} × log-uniform(0.3, 3)" for name in STIFFNESSES},
    "secondary_kx": f"0 (half the cases) or {DEFAULT.secondary_ky:g} × log-uniform(0.3, 3)",
    "friction": "uniform(0.1, 0.6)",
    "cant": "uniform(-0.02, 0.15) rad",
    "flange_clearance": "uniform(0.003, 0.012) m",
    "radius": "inf (5 %) or log-uniform(100, 5000) m",
    "speed": "0 (1 %) or uniform(0, 35) m/s",
}
MAX_ENUMERATED_FAILURES = 3000
VARIED = (*STIFFNESSES, "secondary_kx", "friction", "cant", "flange_clearance")


def sample(rng, n):
    """`n` cases of the design space SPACE: a dict of the varied `Params` fields, `radius` and `speed`."""
    case = {name: getattr(DEFAULT, name) * np.exp(rng.uniform(np.log(0.3), np.log(3.0), n)) for name in STIFFNESSES}
    case["secondary_kx"] = np.where(rng.uniform(size=n) < 0.5, 0.0,
                                    DEFAULT.secondary_ky * np.exp(rng.uniform(np.log(0.3), np.log(3.0), n)))
    case["friction"] = rng.uniform(0.1, 0.6, n)
    case["cant"] = rng.uniform(-0.02, 0.15, n)
    case["flange_clearance"] = rng.uniform(0.003, 0.012, n)
    case["radius"] = np.where(rng.uniform(size=n) < 0.05, np.inf, np.exp(rng.uniform(np.log(100.0), np.log(5000.0), n)))
    case["speed"] = np.where(rng.uniform(size=n) < 0.01, 0.0, rng.uniform(0.0, 35.0, n))
    return case


def run_chunks(cases, n, chunk):
    """Solve the cases in chunks of equal size (the last one padded), returning per-case result arrays."""
    keys = ("status", "iterations", "residual_norm", "in_domain", "contact", "derailment_force", "creep_force",
            "flange_forces", "q")
    out = {k: [] for k in keys}
    times = []
    for start in range(0, n, chunk):
        idx = np.arange(start, start + chunk) % n  # pad the last chunk with cases from the start
        params = DEFAULT.replace(**{k: cases[k][idx] for k in VARIED})
        t = time.perf_counter()
        sol = railjax.solve(params, radius=cases["radius"][idx], speed=cases["speed"][idx])
        sol.status.block_until_ready()
        times.append(time.perf_counter() - t)
        keep = min(chunk, n - start)
        for k in keys:
            out[k].append(np.asarray(getattr(sol, k))[:keep])
        done = start + keep
        rate = np.mean(np.concatenate(out["status"]) == railjax.Status.CONVERGED)
        print(f"{done:>9} cases  {100 * rate:.4f} % converged  chunk {times[-1]:.1f} s", file=sys.stderr)
    return {k: np.concatenate(v) for k, v in out.items()}, times


# --- independent implementation: Eq. 11 as the matrix of MODEL.md, NumPy, batched over cases -------------------

def _derived(p, radius, speed):
    """Loads and geometric factors of the definitions under Eq. 2, 10 and 11 (MODEL.md)."""
    kappa = 1.0 / radius
    d = dict(p)
    W = (p["car_body_mass"] / 4 + p["bogie_mass"] / 2 + p["wheelset_mass"]) * p["gravity"]
    e0, r0, g0, R, Rr = (p[k] for k in ("half_gauge", "wheel_radius", "cone_angle", "wheel_profile_radius",
                                        "rail_profile_radius"))
    d.update(W=W, N=W / 2, kappa=kappa, y0=e0 * r0 * kappa / p["conicity"],
             gnc=speed**2 * kappa - p["gravity"] * p["cant"],
             zeta=((e0 + R * g0) / (e0 - r0 * g0)) ** 2 / (R - Rr), eps0=(R + 2 * r0) * g0 - e0,
             chi=e0 / (e0 - r0 * g0))
    return d


def _sat(xi, limit):
    """s(ξ) = 1 − u/3 + u²/27, u = |ξ|/(μN), capped at the friction limit (s = 1/u for u ≥ 3; MODEL.md A4)."""
    u = np.abs(xi) / limit
    return np.where(u < 3, 1 - u / 3 + u**2 / 27, 1 / np.maximum(u, 3))


def equilibrium(x, d):
    """A(q) q − b of Eq. 11 (rows 1–8, MODEL.md's table) plus the flange forces on rows 5 and 7; x = [q, F1i]."""
    Yb, ab, Y, al, y1, a1, y2, a2, F1, F2 = np.moveaxis(x, -1, 0)
    A, a, W, mu_n = d["bogie_half_spacing"], d["half_wheelbase"], d["W"], d["friction"] * d["N"]
    Kby, Ky = d["secondary_ky"], d["primary_ky"]
    KbD = 2 * d["secondary_kx"] * d["secondary_half_spacing"] ** 2
    KD = d["primary_kx"] * d["primary_half_spacing"] ** 2
    ge_r0 = d["conicity"] / d["wheel_radius"]
    Cs1 = 2 * d["half_gauge"] * d["c11"] * ge_r0 * _sat(d["c11"] * ge_r0 * y1, mu_n)
    Cs2 = 2 * d["half_gauge"] * d["c11"] * ge_r0 * _sat(d["c11"] * ge_r0 * y2, mu_n)
    CS1 = 2 * d["chi"] * d["c22"] * _sat(d["c22"] * a1, mu_n)
    CS2 = 2 * d["chi"] * d["c22"] * _sat(d["c22"] * a2, mu_n)
    Kpsi = 2 * KD - W * d["cone_angle"] * d["eps0"] + 2 * d["c23"]
    Wz, m, k, g = W * d["zeta"], d["wheelset_mass"], d["kappa"], d["gnc"]
    row2 = np.where(d["secondary_kx"] > 0,
                    Kby * Yb + (KbD + Kby * A) * ab + KbD / A * Y - KbD * al - KbD / (2 * a) * y1 + KbD / (2 * a) * y2,
                    Kby * A**2 * ab)  # MODEL.md A7: the gauge ᾱ* = 0 when K̄x = 0
    return np.stack([
        Kby * Yb + Kby * A * ab - d["car_body_mass"] / 4 * g,
        row2,
        Kby * Yb + Kby * A * ab + 4 * Ky * Y - d["bogie_mass"] / 2 * g,
        -KbD * ab - KbD / A * Y + (KbD + 4 * KD + 4 * Ky * a**2) * al + (KbD / (2 * a) + 2 * KD / a) * y1 - 2 * KD * a1
        + (-KbD / (2 * a) - 2 * KD / a) * y2 - 2 * KD * a2 - KbD * A * k,
        -2 * Ky * Y - 2 * Ky * a * al + Wz * y1 - CS1 * a1 - (m * g - Wz * d["y0"]) + F1,
        -2 * KD * al + (-KD / a + Cs1) * y1 + Kpsi * a1 + KD / a * y2 - 2 * KD * a * k,
        -2 * Ky * Y + 2 * Ky * a * al + Wz * y2 - CS2 * a2 - (m * g - Wz * d["y0"]) + F2,
        -2 * KD * al - KD / a * y1 + (KD / a + Cs2) * y2 + Kpsi * a2 + 2 * KD * a * k,
    ], axis=-1)


STATES = [(s1, s2) for s1 in (0, 1, -1) for s2 in (0, 1, -1)]  # 0 free, +1 outer rail, −1 inner rail


def _state_system(x, d, state):
    """The smooth system of one contact state, scaled: forces over W, moments over W a, positions over c."""
    r = equilibrium(x, d)
    W, a, c = d["W"], d["half_wheelbase"], d["flange_clearance"]
    scale = np.stack([W, W * a, W, W * a, W, W * a, W, W * a], axis=-1)
    rows = [r / scale]
    for i, s in enumerate(state):
        position = x[..., 4 + 2 * i] + d["y0"]
        rows.append((position - s * c)[..., None] / c[..., None] if s else (x[..., 8 + i] / W)[..., None])
    return np.concatenate(rows, axis=-1)


def _x_scale(d):
    c, a, W = d["flange_clearance"], d["half_wheelbase"], d["W"]
    return np.stack([c, c / a, c, c / a, c, c / a, c, c / a, W, W], axis=-1)


def newton(fun, z, max_steps=100, tol=1e-12, max_step=0.5):
    """Damped Newton on a batch of smooth systems fun(z, rows) = 0 (finite-difference Jacobian, steps that move a
    wheelset by at most `max_step` clearances, then backtracking on ‖r‖²); only unconverged rows iterate."""
    z = z.copy()
    r = fun(z, np.arange(len(z)))
    eye = np.eye(z.shape[1])
    for _ in range(max_steps):
        rows = np.flatnonzero(np.max(np.abs(r), -1) >= tol)
        if not rows.size:
            break
        za, ra = z[rows], r[rows]
        h = 1e-7 * np.maximum(np.abs(za), 1e-3)
        J = np.stack([(fun(za + h[:, j:j + 1] * eye[j], rows) - ra) / h[:, j:j + 1] for j in range(z.shape[1])],
                     axis=-1)
        with np.errstate(all="ignore"):
            dz = np.linalg.solve(J + 1e-12 * eye, -ra[..., None])[..., 0]
        dz *= np.minimum(1.0, max_step / np.max(np.abs(dz[:, [4, 6]]), -1, keepdims=True))  # a trust region
        t = np.ones(len(rows))
        for _ in range(20):
            z_new = za + t[:, None] * dz
            r_new = fun(z_new, rows)
            worse = ~(np.sum(r_new**2, -1) <= (1 - 1e-4 * t) * np.sum(ra**2, -1)) & (t > 1e-6)
            if not worse.any():
                break
            t = np.where(worse, t / 2, t)
        finite = np.all(np.isfinite(z_new), -1) & np.all(np.isfinite(r_new), -1)
        z[rows[finite]], r[rows[finite]] = z_new[finite], r_new[finite]
    return z, np.max(np.abs(r), -1)


def creep_resultant(x, d):
    """R = max √(X² + T²) of Eq. 17, 18, 20."""
    mu_n, ge_r0 = d["friction"] * d["N"], d["conicity"] / d["wheel_radius"]
    out = []
    for y, alpha in ((x[..., 4], x[..., 5]), (x[..., 6], x[..., 7])):
        X = d["c11"] * ge_r0 * y * _sat(d["c11"] * ge_r0 * y, mu_n)
        T = d["c22"] * alpha * _sat(d["c22"] * alpha, mu_n)
        out.append(np.hypot(X, T))
    return np.maximum(*out)


FRICTION_CONTINUATION = (16.0, 4.0, 2.0, 1.4, 1.0)


def _valid(x, r, d, state, tol):
    """Sect. 4.1 for a solution of one contact state: a free wheelset inside its clearance, a held one pushed."""
    ok = r < tol
    for i, s in enumerate(state):
        position, force, c = x[:, 4 + 2 * i] + d["y0"], x[:, 8 + i], d["flange_clearance"]
        ok &= np.abs(position) <= c * (1 + 1e-9) if s == 0 else s * force >= -1e-9 * d["W"]
    return ok


def _subset(d, mask):
    return {k: v[mask] if np.ndim(v) else v for k, v in d.items()}


def independent_solve(p, radius, speed, tol=1e-10):
    """Every valid contact state of each case: (solutions (n, 9, 10), valid (n, 9), residual (n, 9)).

    Each state's system is solved from z = 0, where the first Newton step is the linear problem (σ = Σ = 1). The
    saturated creep forces give the equations further roots, outside the clearance, and flat stretches where Newton
    stalls; where no valid solution was found, from starts with each free wheelset at −c/2, 0 or c/2 from the track
    centre, and last by continuation in friction from 16 μ (hardly saturated) down to μ.
    """
    d = _derived(p, radius, speed)
    xs = _x_scale(d)
    sols, valid, res = [], [], []
    for state in STATES:
        free = [i for i, s in enumerate(state) if s == 0]
        starts = [()] + list(itertools.product((-0.5, 0.0, 0.5), repeat=len(free))) * bool(free) + ["continuation"]
        z, r = np.zeros_like(xs), np.full(len(xs), np.inf)
        ok = np.zeros(len(xs), dtype=bool)
        for start in starts:
            todo = np.flatnonzero(~ok)
            if not todo.size:
                break
            dt, xt = _subset(d, todo), xs[todo]
            z0 = np.zeros_like(xt)
            for i, offset in zip(free, start if start != "continuation" else (), strict=False):
                z0[:, 4 + 2 * i] = offset - dt["y0"] / dt["flange_clearance"]
            for factor in FRICTION_CONTINUATION if start == "continuation" else (1.0,):
                df = dict(dt, friction=factor * dt["friction"])
                z0, rt = newton(lambda z, rows, df=df, xt=xt: _state_system(z * xt[rows], _subset(df, rows), state),
                                z0)
            better = _valid(z0 * xt, rt, dt, state, tol) | (rt < r[todo])
            z[todo[better]], r[todo[better]] = z0[better], rt[better]
            ok[todo] = _valid(z[todo] * xt, r[todo], dt, state, tol)
        sols.append(z * xs)
        valid.append(ok)
        res.append(r)
    return np.stack(sols, 1), np.stack(valid, 1), np.stack(res, 1)


def scipy_check(p, radius, speed, state):
    """`scipy.optimize.root` (hybr) on one case's contact-state system, from x = 0: the solution and success."""
    d = _derived({k: np.atleast_1d(v) for k, v in p.items()}, np.atleast_1d(radius), np.atleast_1d(speed))
    xs = _x_scale(d)
    sol = scipy.optimize.root(lambda z: _state_system(z[None] * xs, d, state)[0], np.zeros(10), method="hybr",
                              options=dict(xtol=1e-13))
    return sol.x * xs[0], sol.success


# --- analysis --------------------------------------------------------------------------------------------------

def bins_report(values, failed, edges, label):
    counts, _ = np.histogram(values, edges)
    fails, _ = np.histogram(values[failed], edges)
    return dict(quantity=label, edges=[float(e) for e in edges], cases=counts.tolist(), failures=fails.tolist())


def cluster_list(reports, overall, min_failures=3):
    """Bins whose failure rate is at least 3× the overall rate, most concentrated first."""
    out = []
    for rep in reports:
        for i, (n, f) in enumerate(zip(rep["cases"], rep["failures"], strict=True)):
            if n and f >= min_failures and f / n >= 3 * overall:
                out.append(dict(quantity=rep["quantity"], low=rep["edges"][i], high=rep["edges"][i + 1], cases=n,
                                failures=f, rate=f / n, lift=(f / n) / overall))
    return sorted(out, key=lambda c: -c["lift"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=1_000_000, help="number of cases (default 10⁶)")
    ap.add_argument("--chunk", type=int, default=100_000, help="cases per compiled solve (default 10⁵)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--check", type=int, default=2000, help="converged cases checked independently (default 2000)")
    ap.add_argument("--out", type=Path, default=OUT, help="output folder (default experiments/out)")
    args = ap.parse_args(argv)
    if args.cases < 1 or args.chunk < 1 or args.check < 0:
        ap.error("--cases and --chunk must be positive and --check non-negative")
    rng = np.random.default_rng(args.seed)
    n, chunk = args.cases, min(args.chunk, args.cases)
    cases = sample(rng, n)
    t0 = time.perf_counter()
    res, times = run_chunks(cases, n, chunk)
    wall = time.perf_counter() - t0
    status, iterations = res["status"], res["iterations"]
    failed = status != railjax.Status.CONVERGED
    overall = float(failed.mean())

    # Where failures cluster: parameter bins and derived quantities.
    p_default = {name: np.asarray(getattr(DEFAULT, name), float) for name in railjax.PARAMETERS}
    full = {**{k: np.broadcast_to(v, n) for k, v in p_default.items()}, **{k: cases[k] for k in VARIED}}
    d = _derived(full, cases["radius"], cases["speed"])
    factor_edges = np.exp(np.linspace(np.log(0.3), np.log(3.0), 11))
    reports = [bins_report(cases[k] / getattr(DEFAULT, k), failed, factor_edges, f"{k} / default")
               for k in STIFFNESSES]
    reports += [
        bins_report(cases["secondary_kx"] / DEFAULT.secondary_ky, failed, np.r_[0.0, factor_edges[0] / 2,
                    factor_edges[1:]], "secondary_kx / default secondary_ky (first bin: K̄x = 0)"),
        bins_report(cases["friction"], failed, np.linspace(0.1, 0.6, 11), "friction"),
        bins_report(cases["cant"], failed, np.linspace(-0.02, 0.15, 11), "cant [rad]"),
        bins_report(cases["flange_clearance"] * 1e3, failed, np.linspace(3, 12, 10), "flange_clearance [mm]"),
        bins_report(np.where(np.isinf(cases["radius"]), 1e9, cases["radius"]), failed,
                    np.r_[np.exp(np.linspace(np.log(100), np.log(5000), 11))[:-1], 5000.0 + 1e-9, 2e9],
                    "radius [m] (last bin: straight)"),
        bins_report(cases["speed"], failed, np.linspace(0, 35, 8), "speed [m/s]"),
        bins_report(d["gnc"], failed, np.array([-2.0, -1.0, -0.5, 0, 0.5, 1, 1.5, 2, 4, 8, 16, 1e3]),
                    "uncompensated lateral acceleration γnc [m/s²]"),
        bins_report(d["y0"] / cases["flange_clearance"], failed, np.array([0, 0.25, 0.5, 0.75, 0.9, 1.0, 1.1, 1.25,
                                                                           1.5, 2, 3, 5, 1e3]),
                    "pure-rolling offset / clearance y0/c"),
    ]
    in_domain = res["in_domain"]
    clusters = cluster_list(reports, max(overall, 1.0 / n))

    # Independent check of a random subset of converged cases, and the enumeration on every failed case.
    conv_idx = np.flatnonzero(~failed)
    check_idx = rng.choice(conv_idx, size=min(args.check, conv_idx.size), replace=False)
    fail_idx = np.flatnonzero(failed)[:MAX_ENUMERATED_FAILURES]
    both = np.r_[check_idx, fail_idx]
    t1 = time.perf_counter()
    sub = {k: v[both] for k, v in full.items()}
    sols, valid, _ = independent_solve(sub, cases["radius"][both], cases["speed"][both])
    t_indep = time.perf_counter() - t1
    nc = check_idx.size
    n_valid = valid.sum(1)
    first = np.argmax(valid, 1)
    ind_x = sols[np.arange(both.size), first]
    ind_state = np.array(STATES)[first]
    ds = _derived(sub, cases["radius"][both], cases["speed"][both])
    W = ds["W"]
    ind_F = np.max(np.abs(ind_x[:, 8:]), 1)
    ind_R = creep_resultant(ind_x, ds)
    found = n_valid[:nc] >= 1  # the enumeration found a solution
    rj_F, rj_R = res["derailment_force"][check_idx], res["creep_force"][check_idx]
    rel_F = np.abs(ind_F[:nc] - rj_F) / np.maximum(np.abs(ind_F[:nc]), 1e-3 * W[:nc])
    rel_R = np.abs(ind_R[:nc] - rj_R) / np.maximum(np.abs(ind_R[:nc]), 1e-3 * W[:nc])
    dq = np.max(np.abs(ind_x[:nc, 2:8] - res["q"][check_idx, 2:8]) / _x_scale(ds)[:nc, 2:8], 1)
    same_state = np.all(ind_state[:nc] == res["contact"][check_idx], 1)
    agree = found & (rel_F < 1e-6) & (rel_R < 1e-6)
    # railjax's solutions put into the independent equations: residual and Sect. 4.1 on each rail.
    dc = _subset(ds, np.arange(nc))
    x_rj = np.concatenate([res["q"][check_idx], res["flange_forces"][check_idx]], 1)
    scale = np.stack([W[:nc], W[:nc] * dc["half_wheelbase"]] * 4, 1)
    rj_residual = np.max(np.abs(equilibrium(x_rj, dc)) / scale, 1)
    position = x_rj[:, [4, 6]] + dc["y0"][:, None]
    c = dc["flange_clearance"][:, None]
    gap_outer, gap_inner = c - position, position + c
    rj_complementary = (np.all(np.minimum(gap_outer, gap_inner) >= -1e-9 * c, 1)
                        & np.all(gap_outer * np.maximum(x_rj[:, 8:], 0) <= 1e-9 * c * W[:nc, None], 1)
                        & np.all(gap_inner * np.maximum(-x_rj[:, 8:], 0) <= 1e-9 * c * W[:nc, None], 1))
    # scipy.optimize.root from x = 0 on the contact state the enumeration found: the same root, or another one
    # (outside the clearance: no solution) or one that is also valid (which would make the solution not unique).
    n_scipy = min(200, int(found.sum()))
    scipy_same = scipy_invalid = scipy_other_valid = 0
    for j in np.flatnonzero(found)[:n_scipy]:
        x, ok = scipy_check({k: v[j] for k, v in sub.items()}, cases["radius"][both[j]], cases["speed"][both[j]],
                            tuple(ind_state[j]))
        same = np.max(np.abs(x - ind_x[j]) / _x_scale(ds)[j]) < 1e-6
        valid = ok and _valid(x[None], np.zeros(1), _subset(ds, [j]), tuple(ind_state[j]), 1.0)[0]
        scipy_same += bool(ok and same)
        scipy_invalid += bool(ok and not same and not valid)
        scipy_other_valid += bool(ok and not same and valid)
    # Failure rate by contact state (railjax's for converged cases, the enumeration's for failed ones) and by
    # whether the pure-rolling position lies inside the clearance.
    state = np.where(failed[:, None], 9, res["contact"])
    state[fail_idx] = np.where(n_valid[nc:, None] >= 1, ind_state[nc:], 9)
    inside = d["y0"] < cases["flange_clearance"]
    by_state = []
    for a, b in [*STATES, (9, 9)]:
        for where, sel in (("y0 < c", inside), ("y0 >= c", ~inside)):
            m = sel & (state[:, 0] == a) & (state[:, 1] == b)
            if m.any():
                by_state.append(dict(state="no valid state found" if a == 9 else f"{a:+d},{b:+d}", where=where,
                                     cases=int(m.sum()), failures=int((m & failed).sum()),
                                     rate=float((m & failed).sum() / m.sum())))
    failed_cases = []
    for j, i in enumerate(fail_idx[:200]):
        failed_cases.append(dict(
            index=int(i), status=int(status[i]), residual_norm=float(res["residual_norm"][i]),
            **{k: float(cases[k][i]) for k in (*VARIED, "radius", "speed")},
            gnc=float(d["gnc"][i]), y0_over_c=float(d["y0"][i] / cases["flange_clearance"][i]),
            independent_solutions=int(n_valid[nc + j]),
            independent_state=[int(s) for s in ind_state[nc + j]] if n_valid[nc + j] else None,
            independent_F=float(ind_F[nc + j]) if n_valid[nc + j] else None))

    result = dict(
        description="Convergence of railjax.solve over a wide random design space (issue 6); see the script's doc.",
        space=SPACE, cases=n, chunk=chunk, seed=args.seed, solve_options="railjax.solve defaults",
        wall_time_s=wall, chunk_times_s=times,
        converged=int((~failed).sum()), convergence_rate=1 - overall,
        status_counts={s.name: int(np.sum(status == s)) for s in railjax.Status},
        iteration_histogram=np.bincount(iterations, minlength=int(iterations.max()) + 1).tolist(),
        iterations_converged=dict(mean=float(iterations[~failed].mean()),
                                  p99=float(np.percentile(iterations[~failed], 99)),
                                  max=int(iterations[~failed].max())),
        in_domain=dict(cases=int(in_domain.sum()), failures=int((failed & in_domain).sum()),
                       convergence_rate=float(1 - (failed & in_domain).sum() / max(in_domain.sum(), 1))),
        contact_states=dict(legend="leading,trailing wheelset: +1 outer rail, -1 inner rail, 0 free; failed cases "
                                   "by the independent enumeration" + ("" if failed.sum() <= fail_idx.size else
                                                                      f" (first {fail_idx.size} only)"),
                            table=by_state),
        failure_bins=reports, failure_clusters=clusters,
        independent_check=dict(
            method="MODEL.md's A(q), b in NumPy; railjax's solution checked in these equations; the nine contact "
                   "states each solved by damped Newton from several starts; a state is valid when gap ≥ 0 and "
                   "force ≥ 0 hold (Sect. 4.1)",
            cases=int(nc), time_s=t_indep,
            railjax_solution_max_residual_over_W=float(rj_residual.max(initial=0)),
            railjax_solution_complementary=int(rj_complementary.sum()),
            with_valid_state=int(found.sum()), with_several_valid_states=int((n_valid[:nc] > 1).sum()),
            same_contact_state=int((found & same_state).sum()),
            agree_F_R_rel_1e_6=int(agree.sum()), differ_F_or_R=int((found & ~agree).sum()),
            max_rel_diff_F=float(rel_F[found].max(initial=0)), max_rel_diff_R=float(rel_R[found].max(initial=0)),
            max_diff_q_over_scale=float(dq[found].max(initial=0)),
            scipy_root=dict(cases=n_scipy, same_root=scipy_same, root_outside_clearance=scipy_invalid,
                            another_valid_root=scipy_other_valid)),
        failures=dict(
            checked=int(fail_idx.size), with_valid_state=int((n_valid[nc:] >= 1).sum()),
            with_several_valid_states=int((n_valid[nc:] > 1).sum()),
            cases=failed_cases),
    )
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / "convergence_map.json", json.dumps(result, indent=1) + "\n")
    plot(result, args.out / "convergence_map.png")
    ic = result["independent_check"]
    print(f"{n} cases in {wall:.0f} s: {100 * (1 - overall):.4f} % converged "
          f"({result['status_counts']}), in-domain {100 * result['in_domain']['convergence_rate']:.4f} %")
    print(f"independent check of {nc} converged cases: railjax's solution satisfies the independent equations "
          f"(max residual {ic['railjax_solution_max_residual_over_W']:.1e} W) and complementarity in "
          f"{ic['railjax_solution_complementary']}; the enumeration finds a solution in {ic['with_valid_state']}, "
          f"agreeing in F and R to 1e-6 in {ic['agree_F_R_rel_1e_6']} (max rel. diff F {ic['max_rel_diff_F']:.1e}, "
          f"R {ic['max_rel_diff_R']:.1e}), differing in {ic['differ_F_or_R']}; several valid states in "
          f"{ic['with_several_valid_states']}; scipy.optimize.root {ic['scipy_root']}")
    print(f"failures: {result['failures']['with_valid_state']}/{fail_idx.size} have a valid solution")
    for row in by_state:
        if row["failures"]:
            print(f"  state {row['state']:>6} with {row['where']}: {row['failures']}/{row['cases']} failed")
    for c in clusters[:8]:
        print(f"  cluster: {c['quantity']} in [{c['low']:.3g}, {c['high']:.3g}): {c['failures']}/{c['cases']} "
              f"failed ({c['lift']:.0f}× the overall rate)")


def plot(result, path):
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    hist = np.array(result["iteration_histogram"])
    nonzero = hist > 0
    axes[0].bar(np.arange(hist.size)[nonzero], hist[nonzero], color="tab:blue")
    axes[0].set(yscale="log", xlabel="iterations (the cap: not converged)", ylabel="cases", title="Iterations per case")
    rep = next(r for r in result["failure_bins"] if r["quantity"].startswith("pure-rolling"))
    n, f = np.array(rep["cases"]), np.array(rep["failures"])
    x = np.arange(n.size)
    axes[1].bar(x, f / np.maximum(n, 1), color="tab:red")
    axes[1].set_xticks(x, [f"{e:.3g}" for e in rep["edges"][:-1]], rotation=60, fontsize=7)
    axes[1].set(ylabel="non-converged fraction", xlabel="y0/c (bin start)",
                title="By pure-rolling offset / clearance")
    rows = [r for r in result["contact_states"]["table"] if r["cases"] >= 10]
    x = np.arange(len(rows))
    axes[2].bar(x, [r["rate"] for r in rows], color="tab:red")
    for i, r in enumerate(rows):
        axes[2].annotate(f"{r['failures']}/{r['cases']}", (i, max(r["rate"], 1e-5)), ha="center", va="bottom",
                         fontsize=6, rotation=90)
    axes[2].set_xticks(x, [f"{r['state']}, {r['where']}" for r in rows], rotation=60, fontsize=7)
    axes[2].set(ylabel="non-converged fraction", title="By contact state (leading,trailing)")
    for ax in axes[1:]:
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.set_ylim(0, 1)
    fig.suptitle(f"{result['cases']} cases, {100 * result['convergence_rate']:.4f} % converged", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
