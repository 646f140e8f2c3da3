"""The command line: solve, validate, params, and its error handling."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

import railjax
from railjax._io import read_params, write_params
from railjax.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_solve_json_has_solution_fields(capsys):
    code, out, _ = run(capsys, "solve", "--radius", "280", "--speed", "13", "--json")
    data = json.loads(out)
    assert code == 0
    for key in ("q", "flange_forces", "derailment_force", "creep_force", "creep_forces", "nadal_ratio",
                "nadal_limit", "safe", "converged", "iterations", "residual_norm"):
        assert key in data
    assert len(data["q"]) == 8 and len(data["flange_forces"]) == 2
    assert abs(data["derailment_force"] / 35.1e3 - 1) < 0.05 and abs(data["creep_force"] / 12.8e3 - 1) < 0.05
    assert data["converged"] is True


def test_solve_table_and_set(capsys):
    code, out, _ = run(capsys, "solve", "--set", "friction=0.3", "--set", "cant=0")
    assert code == 0 and "derailment_force" in out and "[N]" in out and "converged" in out
    code2, out2, _ = run(capsys, "solve", "--set", "friction=0.3", "--set", "cant=0", "--json")
    assert json.loads(out2)["derailment_force"] > 35.1e3  # more friction, no cant: more flange force


def test_validate_prints_all_sources(capsys):
    code, out, _ = run(capsys, "validate")
    assert code == 0
    for source in ("paper", "ADAMS", "He & McPhee", "railjax"):
        assert source in out


def test_validate_fails_when_off(capsys):
    code, out, _ = run(capsys, "validate", "--set", "friction=0.4")
    assert code == 1 and "NOT within" in out


def test_params_lists_every_field(capsys):
    code, out, _ = run(capsys, "params", "--json")
    rows = json.loads(out)
    assert [r["name"] for r in rows] == list(railjax.PARAMETERS)
    assert all(r["unit"] and r["source"] and r["symbol"] for r in rows)


@pytest.mark.parametrize("argv, word", [
    (["solve", "--radius", "-5"], "radius"),
    (["solve", "--radius", "0"], "radius"),
    (["solve", "--speed", "nan"], "speed"),
    (["solve", "--set", "friction=1.5"], "friction"),
    (["solve", "--set", "primary_ky=-3"], "primary_ky"),
    (["solve", "--set", "flange_clearance=-0.001"], "flange_clearance"),
    (["solve", "--set", "nonsense=1"], "nonsense"),
    (["solve", "--set", "friction=abc"], "friction"),
    (["solve", "--set", "friction"], "NAME=VALUE"),
    (["solve", "--radius", "abc"], "radius"),
    (["solve", "--params", "/nonexistent/file.toml"], "nonexistent"),
])
def test_bad_input_one_line_exit_2(capsys, argv, word):
    code, out, err = run_catching_exit(capsys, argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and word in err and "Traceback" not in err


def run_catching_exit(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as e:  # argparse errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_params_file_round_trip(tmp_path, capsys):
    path = tmp_path / "vehicle.toml"
    p = railjax.Params().replace(friction=0.3, primary_ky=5e6)
    write_params(path, p, header="test vehicle")
    assert read_params(path) == p
    code, out, _ = run(capsys, "solve", "--params", str(path), "--json")
    assert code == 0 and json.loads(out)["converged"]
    code, out, _ = run(capsys, "params", "--params", str(path), "--json")
    assert {r["name"]: r["value"] for r in json.loads(out)}["friction"] == 0.3


def test_bad_params_file(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("[params]\nfriction = 'high'\n")
    code, _, err = run_catching_exit(capsys, ["solve", "--params", str(path)])
    assert code == 2 and "friction" in err
    path.write_text("[params\n")
    code, _, err = run_catching_exit(capsys, ["solve", "--params", str(path)])
    assert code == 2 and "TOML" in err


def test_console_script_entry_point():
    """The installed `railjax` command (here via python -m) exits 2 with one stderr line, no traceback."""
    proc = subprocess.run([sys.executable, "-c", "import sys; from railjax.cli import main; sys.exit(main())",
                           "solve", "--radius", "-1"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "radius" in proc.stderr


def test_the_command_line_uses_every_core_and_a_compilation_cache(tmp_path):
    """Before JAX starts, the CLI asks for one CPU device per core and points the compilation cache at
    RAILJAX_CACHE_DIR; a device count already in XLA_FLAGS is left as it is."""
    script = textwrap.dedent("""
        import os, jax
        from railjax.cli import _configure_jax
        _configure_jax()
        print(jax.local_device_count(), len(os.sched_getaffinity(0)), jax.config.jax_compilation_cache_dir)
    """)
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env.update(JAX_PLATFORMS="cpu", RAILJAX_CACHE_DIR=str(tmp_path / "cache"))
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    devices, cores, cache = run.stdout.split()
    assert devices == cores and cache == str(tmp_path / "cache")
    env.update(XLA_FLAGS="--xla_force_host_platform_device_count=3", RAILJAX_CACHE_DIR="off")
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    assert run.stdout.split()[0] == "3" and run.stdout.split()[2] == "None"
