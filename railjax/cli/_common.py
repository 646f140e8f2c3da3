"""Helpers shared by the subcommands: parameter options and output formatting."""

import json

import jax
import numpy as np

from .._io import params_from_mapping, read_params
from .._params import PARAMETERS, Params
from .._residual import MODELS


def add_params_options(parser) -> None:
    """`--params FILE`, `--set NAME=VALUE` (repeatable) and `--model`."""
    parser.add_argument("--params", metavar="FILE", help="parameter file: a [params] TOML table (SI units)")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                        help="override one parameter (SI units), e.g. --set friction=0.3; repeatable")
    parser.add_argument("--model", choices=list(MODELS), default="paper", help="model variant (default: paper)")


def parse_assignment(text: str) -> tuple[str, str]:
    """Split `NAME=VALUE`, checking the name."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not value.strip():
        raise ValueError(f"--set expects NAME=VALUE, got {text!r}")
    if name not in PARAMETERS:
        raise ValueError(f"unknown parameter {name!r} in --set; known: {', '.join(PARAMETERS)}")
    return name, value.strip()


def parse_number(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"parameter {name} must be a number, got {text!r}") from None


def params_from_args(args) -> Params:
    """The vehicle of `--params` (or the default) with the `--set` overrides applied and checked."""
    base = read_params(args.params) if args.params else Params()
    changes = {}
    for text in args.set:
        name, value = parse_assignment(text)
        changes[name] = parse_number(name, value)
    return params_from_mapping(changes, base, where="--set")


def jsonable(tree):
    """Arrays of a pytree as plain Python numbers and nested lists (NaN as null)."""

    def convert(v):
        a = np.asarray(v)
        if a.dtype.kind == "f":
            a = a.astype(object)
            a[np.isnan(a.astype(float))] = None
        return a.tolist()

    return jax.tree_util.tree_map(convert, tree)


def dump_json(obj) -> str:
    return json.dumps(obj, indent=2, allow_nan=False)


VALUES = "a number, START:STOP:NUM (NUM values from START to STOP) or a comma list a,b,c"


def parse_values(option: str, text: str):
    """A float, or a 1-d array from `START:STOP:NUM` or `a,b,c`."""
    text = text.strip()
    try:
        if ":" in text:
            start, stop, num = text.split(":")
            if not num.strip().isdigit() or int(num) < 1:
                raise ValueError
            return np.linspace(float(start), float(stop), int(num))
        if "," in text:
            return np.array([float(v) for v in text.split(",")])
        return float(text)
    except ValueError:
        raise ValueError(f"{option} expects {VALUES}; got {text!r}") from None
