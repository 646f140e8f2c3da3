"""Files: atomic writes and the TOML parameter file (`[params]` table of `Params` field names, SI units)."""

import contextlib
import math
import os
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from ._params import PARAMETERS, Params, check_params


@contextlib.contextmanager
def atomic_open(path, mode: str = "w"):
    """A file to write `path` through, for writers that stream: it replaces `path` when the block ends, and is
    removed (leaving any old `path` untouched) when the block raises."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would make the file private: use what open() would
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write(path, data: bytes | str) -> None:
    """Write `data` to `path` so that readers see either the old file or the complete new one."""
    with atomic_open(path, "wb" if isinstance(data, bytes) else "w") as f:
        f.write(data)


def save_figure(fig, path, **options) -> None:
    """Save a matplotlib figure to `path` through `atomic_open`, in the format its suffix names (png without a
    suffix) unless `options` (passed to `savefig`) give one."""
    options.setdefault("format", Path(path).suffix.lstrip(".").lower() or "png")
    with atomic_open(path, "wb") as f:
        fig.savefig(f, **options)


def read_toml(path) -> dict:
    """Parse a TOML file, turning every failure into a `ValueError` that names the file."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise ValueError(f"cannot read {path}: {e.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not valid TOML: {e}") from None


def params_from_mapping(values: dict, base: Params | None = None, where: str = "parameters") -> Params:
    """`base` with the fields in `values` replaced; names, types and ranges are checked."""
    base = Params() if base is None else base
    changes = {}
    for name, value in values.items():
        if name not in PARAMETERS:
            raise ValueError(f"unknown parameter {name!r} in {where}; known: {', '.join(PARAMETERS)}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"parameter {name} in {where} must be a number, got {value!r}")
        try:
            changes[name] = float(value)
        except OverflowError:
            raise ValueError(f"parameter {name} in {where} is too large an integer for a float") from None
    params = base.replace(**changes)
    check_params(params)
    return params


def read_params(path, base: Params | None = None) -> Params:
    """Read a parameter file: a `[params]` table of `Params` field names and SI values."""
    data = read_toml(path)
    if set(data) - {"params"} or not isinstance(data.get("params"), dict):
        raise ValueError(f"{path} must hold exactly one [params] table of parameter names and values")
    return params_from_mapping(data["params"], base, where=str(path))


def params_toml(params: Params, header: str = "") -> str:
    """A `[params]` TOML table of every (scalar) field, with units and meanings as comments."""
    from ._params import parameter_info

    lines = [f"# {line}" for line in header.splitlines()] + ["[params]"]
    for name in PARAMETERS:
        value = float(np.asarray(getattr(params, name)))
        if not math.isfinite(value):
            raise ValueError(f"parameter {name} is not finite and cannot be written")
        info = parameter_info(name)
        lines.append(f"{name} = {value!r}  # {info['unit']}, {info['symbol']}: {info['meaning']}")
    return "\n".join(lines) + "\n"


def write_params(path, params: Params, header: str = "") -> None:
    """Write `params` as a parameter file that `read_params` (and `--params` in the CLI) reads back."""
    atomic_write(path, params_toml(params, header))
