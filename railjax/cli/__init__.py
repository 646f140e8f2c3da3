"""The `railjax` command line: one module per subcommand, each with `add_parser(subparsers)` and `run(args)`."""

import argparse
import os
import sys
from pathlib import Path

from . import _mc, _params, _solve, _sweep, _tune, _validate

COMMANDS = [_solve, _validate, _params, _sweep, _tune, _mc]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line on stderr, exit status 2, no usage dump
        self.exit(2, f"railjax: error: {message}\n")


def _configure_jax() -> None:
    """Before JAX starts its CPU backend: one CPU device per core, so that `railjax` shards every batch over all
    of them (one XLA program runs on about one core), unless XLA_FLAGS already sets a device count; and a
    persistent compilation cache (RAILJAX_CACHE_DIR, by default ~/.cache/railjax/xla; "off" disables it), so that
    a second run of a command does not compile its programs again."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={cores}".strip()
    cache = os.environ.get("RAILJAX_CACHE_DIR", str(Path.home() / ".cache" / "railjax" / "xla"))
    if cache.lower() != "off":
        import jax

        jax.config.update("jax_compilation_cache_dir", cache)


def main(argv=None) -> int:
    _configure_jax()
    parser = _Parser(prog="railjax", description="Quasi-static curving of rail vehicles (Nejlaoui et al. 2009).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, OSError) as e:
        print(f"railjax {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"railjax {args.command}: interrupted", file=sys.stderr)
        return 130
