"""`railjax mc`: a Monte Carlo tolerance study (distributions of F, R and F/N, P(F/N ≥ Nadal), sensitivities)."""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from .._batching import ProgressBar
from .._monte_carlo import OUTPUTS, PERCENTILES, monte_carlo
from .._plot_mc import plot_monte_carlo
from .._sampling import METHODS
from .._sensitivity import SENSITIVITY_OUTPUTS, sensitivity
from .._tolerances import read_tolerances
from ._common import add_params_options, dump_json, params_from_args, parse_values

_PLOT_FORMATS = (".png", ".pdf", ".svg")
_SYMBOLS = {"derailment_force": "F", "creep_force": "R"}
_UNITS = {"derailment_force": ("kN", 1e-3), "creep_force": ("kN", 1e-3), "nadal_ratio": ("-", 1.0)}


def add_parser(sub) -> None:
    p = sub.add_parser("mc", help="Monte Carlo tolerance study: distributions of F, R, F/N and P(F/N ≥ Nadal)",
                       description="Draws the toleranced parameters (default: the documented set in "
                       "railjax/data/tolerances.toml), solves every sample at every operating point (--radius × "
                       "--speed, each a number, START:STOP:NUM or a,b,c) and reports the statistics over the "
                       "converged samples.")
    p.add_argument("--radius", default="280", metavar="VALUES", help="curve radii Rc in m (default 280)")
    p.add_argument("--speed", default="13", metavar="VALUES", help="speeds V in m/s (default 13)")
    p.add_argument("--samples", type=_count, default=100_000, metavar="N",
                   help="number of samples, e.g. 1000000 or 1e6 (default 100000)")
    p.add_argument("--tolerances", metavar="FILE", help="tolerance file: [tolerances.<parameter>] TOML tables")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    p.add_argument("--method", choices=METHODS, default="mc",
                   help="mc: pseudo-random; sobol: scrambled Sobol points (use a power of two of samples)")
    p.add_argument("--chunk-size", type=int, default=16384, metavar="N",
                   help="samples per chunk: the unit of memory, progress and checkpoints (default 16384)")
    add_params_options(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", metavar="FILE", help="checkpoint file (.npz), written after every chunk; run again with "
                   "the same arguments to resume an interrupted study (the sensitivity study is not checkpointed)")
    p.add_argument("--plot", metavar="FILE", help="histograms, sensitivity bars and a scatter: .png, .pdf, .svg")
    p.add_argument("--sensitivity", action="store_true",
                   help="also Sobol indices (Saltelli design, Saltelli and Jansen estimators) and gradient × std "
                   "of F and R")
    p.add_argument("--sensitivity-samples", type=int, default=4096, metavar="N",
                   help="base rows of the Saltelli design (N (d + 2) solves; default 4096)")
    p.add_argument("--bootstrap", type=int, default=200, metavar="N",
                   help="bootstrap resamples for the Sobol indices' 95 %% intervals (default 200)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _count(text: str) -> int:
    """A whole number, also written as 1e6."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


def _check_target(option: str, path: str, formats=None) -> None:
    """Fail before the study, not after it, on a file that cannot be written."""
    if formats and Path(path).suffix.lower() not in formats:
        raise ValueError(f"{option} {path!r} must end in {', '.join(formats)}")
    if not Path(path).parent.is_dir():
        raise ValueError(f"{option} {path!r}: directory {str(Path(path).parent)!r} does not exist")


def _summary(result) -> str:
    lines = [f"railjax mc: {result.samples} samples of {len(result.names)} toleranced parameters "
             f"({', '.join(result.names)})"]
    for p in range(np.size(result.radius)):
        def at(v, p=p):
            return np.ravel(v)[p]

        failed = int(at(result.failed))
        lines += ["", f"Rc = {at(result.radius):g} m, V = {at(result.speed):g} m/s: {int(at(result.converged))} "
                  f"converged, {failed} failed" + (" (statistics over the converged samples)" if failed else "")]
        lines.append(f"{'':<24}" + "".join(f"{k:>11}" for k in ("mean", "std", *PERCENTILES)))
        for k in OUTPUTS:
            unit, scale = _UNITS[k]
            stats = getattr(result, k)
            lines.append(f"{k + ' [' + unit + ']':<24}" + "".join(
                f"{at(stats[s]) * scale:>11.4g}" for s in ("mean", "std", *PERCENTILES)))
        pu = result.p_unsafe
        lines.append(f"P(F/N ≥ Nadal limit) = {at(pu['estimate']):.3g}, 95 % interval [{at(pu['low']):.3g}, "
                     f"{at(pu['high']):.3g}]" + (" (failed samples counted safe / unsafe)" if failed else ""))
    if result.out_of_range:
        lines.append(f"{result.out_of_range} samples drew a value outside a parameter's accepted range and count "
                     "as failed")
    return "\n".join(lines)


def _sensitivity_summary(s) -> str:
    lines = ["", f"sensitivity: {s.samples} Saltelli rows, {s.evaluations} solves per point; Sobol indices "
             "(Jansen) and gradient × std at the means"]
    for p in range(np.size(s.radius)):
        lines.append(f"Rc = {np.ravel(s.radius)[p]:g} m, V = {np.ravel(s.speed)[p]:g} m/s "
                     f"({int(np.ravel(s.dropped)[p])} rows dropped for failed solves)")
        lines.append(f"{'':<20}" + "".join(f"{f'{h} {_SYMBOLS[k]}':>12}" for k in SENSITIVITY_OUTPUTS
                                           for h in ("S1", "ST", "local[kN]")))
        for j, name in enumerate(s.names):
            cells = []
            for k in SENSITIVITY_OUTPUTS:
                for v, scale in ((s.first_order[k], 1), (s.total[k], 1), (s.local[k], 1e-3)):
                    cells.append(f"{np.reshape(v, (len(s.names), -1))[j, p] * scale:>12.3f}")
            lines.append(f"{name:<20}" + "".join(cells))
    return "\n".join(lines)


def run(args) -> int:
    if args.out:
        _check_target("--out", args.out)
    if args.plot:
        _check_target("--plot", args.plot, _PLOT_FORMATS)
    params = params_from_args(args)
    tolerances = read_tolerances(args.tolerances) if args.tolerances else None
    radius, speed = parse_values("--radius", args.radius), parse_values("--speed", args.speed)
    if np.ndim(radius) and np.ndim(speed):
        radius = radius[:, None]  # every radius with every speed
    bar = ProgressBar(args.samples, not args.quiet and sys.stderr.isatty())
    try:
        result = monte_carlo(params, tolerances, args.samples, radius, speed, seed=args.seed,
                             chunk_size=args.chunk_size, method=args.method, model=args.model, out=args.out,
                             progress=lambda done, total: bar.update(done - bar.done))
    finally:
        bar.close()
    sens = None
    if args.sensitivity:
        sens = sensitivity(params, tolerances, args.sensitivity_samples, radius, speed, seed=args.seed,
                           method=args.method, bootstrap=args.bootstrap, chunk_size=args.chunk_size, model=args.model)
    if args.plot:
        plot_monte_carlo(result, args.plot, sens)
    if args.json:
        out = result.as_dict()
        if sens is not None:
            out["sensitivity"] = sens.as_dict()
        print(dump_json(out))
    else:
        print(_summary(result) + ("" if sens is None else _sensitivity_summary(sens)))
    return 0
