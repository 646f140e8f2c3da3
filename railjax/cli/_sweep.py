"""`railjax sweep`: a grid over radius, speed and any parameters, to a CSV, .npz or NetCDF file and a chart."""

import sys
from pathlib import Path

import numpy as np

from .._io import params_from_mapping, read_params
from .._params import Params
from .._plot_sweep import plot_sweep
from .._sweep import sweep
from .._tables import FORMATS, write_sweep
from ._common import VALUES, add_params_options, parse_assignment, parse_values

_PLOT_FORMATS = (".png", ".pdf", ".svg")


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="solve a grid of operating points and designs; write a table and a chart",
                       description=f"Each of --radius, --speed and --set NAME=VALUES takes {VALUES}. Every "
                       "combination is solved; the table has one row per case.")
    p.add_argument("--radius", default="280", metavar="VALUES", help="curve radii Rc in m (default 280)")
    p.add_argument("--speed", default="13", metavar="VALUES", help="speeds V in m/s (default 13)")
    add_params_options(p)
    p.add_argument("--out", required=True, metavar="FILE", help="table: .csv, .npz or .nc (NetCDF, needs xarray)")
    p.add_argument("--plot", metavar="FILE", help="heat maps of F/N and R over (radius, speed): .png, .pdf, .svg")
    p.add_argument("--limit", type=float, metavar="F/N",
                   help="F/N criterion for the chart and the safe speed, e.g. 0.8 (default: Nadal's limit)")
    p.add_argument("--chunk-size", type=int, metavar="N", help="cases per compiled call (bounds memory)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(run=run)


def _check_target(option: str, path: str, formats) -> None:
    """Fail before the solve, not after it, on a file that cannot be written."""
    if Path(path).suffix.lower() not in formats:
        raise ValueError(f"{option} {path!r} must end in {', '.join(formats)}")
    if not Path(path).parent.is_dir():
        raise ValueError(f"{option} {path!r}: directory {str(Path(path).parent)!r} does not exist")


def run(args) -> int:
    _check_target("--out", args.out, FORMATS)
    if args.plot:
        _check_target("--plot", args.plot, _PLOT_FORMATS)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ValueError(f"--chunk-size must be a positive integer, got {args.chunk_size}")
    if args.limit is not None and not 0.0 < args.limit < np.inf:
        raise ValueError(f"--limit must be a positive F/N ratio, got {args.limit!r}")
    base = read_params(args.params) if args.params else Params()
    fixed, axes = {}, {}
    for text in args.set:
        name, value = parse_assignment(text)
        values = parse_values(f"--set {name}", value)
        (fixed if isinstance(values, float) else axes)[name] = values
    params = params_from_mapping(fixed, base, where="--set")
    radius, speed = parse_values("--radius", args.radius), parse_values("--speed", args.speed)
    if args.plot and (np.ndim(radius) != 1 or np.ndim(speed) != 1 or axes):
        raise ValueError("--plot needs ranges for --radius and --speed and no --set ranges")
    result = sweep(params, radius=radius, speed=speed, model=args.model, chunk_size=args.chunk_size,
                   progress=not args.quiet and sys.stderr.isatty(), **axes)
    write_sweep(args.out, result)
    if args.plot:
        plot_sweep(result, args.plot, limit=args.limit)
    sol = result.solution
    failed = int(np.size(sol.converged) - np.count_nonzero(sol.converged))
    if failed:
        print(f"railjax sweep: warning: {failed} of {np.size(sol.converged)} cases did not converge (see the "
              "status column)", file=sys.stderr)
    if not args.quiet:
        grid = " × ".join(f"{name} ({len(values)})" for name, values in result.axes.items()) or "one case"
        limit = sol.nadal_limit if args.limit is None else args.limit
        above = int(np.count_nonzero(sol.nadal_ratio > limit))
        print(f"railjax sweep: {np.size(sol.converged)} cases over {grid}, model {args.model}: "
              f"{np.size(sol.converged) - failed} converged, {above} above the "
              f"{'Nadal limit' if args.limit is None else f'limit F/N = {args.limit:g}'}")
        print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot else ""))
    return 0
