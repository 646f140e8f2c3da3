"""Bad input everywhere: the Python API raises one `ValueError` naming the field and its accepted range; the CLI
prints one line on stderr naming it, exits 2 and leaves no file behind (issue 6, item 5).

Nothing here reaches a solve: every bad input must be rejected before the compiled program runs.
"""


import numpy as np
import pytest

import railjax
from railjax.cli import COMMANDS, main

DEFAULT = railjax.Params()
BAD_VALUES = [np.nan, np.inf, -np.inf, "0.3", True, None, 1 + 2j, [0.2, [0.3]], {"a": 1}, 10**400,
              np.datetime64("2020-01-01")]


# --- Python API ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", railjax.PARAMETERS)
@pytest.mark.parametrize("value", BAD_VALUES, ids=repr)
def test_check_params_rejects_non_real_values_naming_the_field(name, value):
    with pytest.raises(ValueError, match=rf"parameter {name}\b.*(range|real number)"):
        railjax.check_params(DEFAULT.replace(**{name: value}))


@pytest.mark.parametrize("name", railjax.PARAMETERS)
def test_check_params_rejects_values_beyond_each_bound(name):
    info = railjax.parameter_info(name)
    for bound, side, is_open in ((info["low"], -1, info["low_open"]), (info["high"], 1, info["high_open"])):
        if bound is None:
            continue
        outside = [bound + side * max(abs(bound), 1.0) * 1e-6] + ([bound] if is_open else [])
        for value in outside:
            with pytest.raises(ValueError, match=rf"parameter {name} = .* outside its accepted range"):
                railjax.check_params(DEFAULT.replace(**{name: value}))


def test_one_bad_case_in_a_batch_is_named():
    friction = np.full(7, 0.3)
    friction[4] = np.nan
    with pytest.raises(ValueError, match="parameter friction = nan"):
        railjax.solve(DEFAULT.replace(friction=friction))


@pytest.mark.parametrize("change, word", [
    (dict(wheel_profile_radius=0.3, rail_profile_radius=0.3), "wheel_profile_radius"),
    (dict(cone_angle=0.45, half_gauge=0.15), "cone_angle"),
])
def test_check_params_rejects_inconsistent_geometry(change, word):
    with pytest.raises(ValueError, match=word):
        railjax.check_params(DEFAULT.replace(**change))


@pytest.mark.parametrize("not_params", [None, {"friction": 0.3}, 0.3, "params"])
def test_check_params_rejects_other_types(not_params):
    with pytest.raises(ValueError, match="railjax.Params"):
        railjax.check_params(not_params)


def test_replace_and_parameter_info_reject_unknown_names():
    with pytest.raises(ValueError, match="unknown parameter 'frictoin'.*friction"):
        DEFAULT.replace(frictoin=0.3)
    with pytest.raises(ValueError, match="unknown parameter 'radius'"):
        railjax.parameter_info("radius")


@pytest.mark.parametrize("kw, word", [
    (dict(radius=0.0), "radius"), (dict(radius=-280.0), "radius"), (dict(radius=np.nan), "radius"),
    (dict(radius=-np.inf), "radius"), (dict(radius="280"), "radius"), (dict(radius=None), "radius"),
    (dict(radius=np.array([300.0, -1.0])), "radius"), (dict(radius=10**400), "radius"),
    (dict(speed=-1.0), "speed"), (dict(speed=np.inf), "speed"), (dict(speed=np.nan), "speed"),
    (dict(speed="13"), "speed"), (dict(speed=280 + 0j), "speed"),
    (dict(params={"friction": 0.3}), "railjax.Params"), (dict(params=DEFAULT.replace(friction=1.0)), "friction"),
    (dict(model="papr"), "model"), (dict(method="bfgs"), "method"),
    (dict(params=DEFAULT.replace(friction=np.full(3, 0.3)), radius=np.full(4, 300.0)), "friction.*radius"),
])
def test_solve_rejects_bad_arguments_before_solving(kw, word):
    with pytest.raises(ValueError, match=word):
        railjax.solve(**kw)


# --- command line ----------------------------------------------------------------------------------------------

def run_cli(capsys, argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse's own errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, out, err, word):
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.endswith("\n"), err
    assert word in err and "Traceback" not in err and err.startswith("railjax")
    assert out == ""


PARAM_FILES = {  # name: (content, word the message must contain)
    "malformed": ("[params\nfriction = 0.3\n", "not valid TOML"),
    "not_utf8": (b"\xff\xfe[params]\n", "not valid TOML"),
    "wrong_table": ("[parameters]\nfriction = 0.3\n", "[params]"),
    "extra_table": ("[params]\nfriction = 0.3\n[other]\nx = 1\n", "[params]"),
    "no_table": ("friction = 0.3\n", "[params]"),
    "array_of_tables": ("[[params]]\nfriction = 0.3\n", "[params]"),
    "unknown_name": ("[params]\nfrictoin = 0.3\n", "frictoin"),
    "nested_table": ("[params]\nfriction = 0.3\n[params.primary_kx]\nvalue = 1\n", "primary_kx"),
    "string": ("[params]\nfriction = \"0.3\"\n", "friction"),
    "bool": ("[params]\nc11 = true\n", "c11"),
    "array": ("[params]\nfriction = [0.2, 0.3]\n", "friction"),
    "date": ("[params]\ncant = 2020-01-01\n", "cant"),
    "nan": ("[params]\nfriction = nan\n", "friction"),
    "inf": ("[params]\nprimary_ky = inf\n", "primary_ky"),
    "negative_inf": ("[params]\ncant = -inf\n", "cant"),
    "out_of_range": ("[params]\nflange_clearance = 0.1\n", "flange_clearance"),
    "zero_open_bound": ("[params]\nprimary_ky = 0\n", "primary_ky"),
    "huge_integer": ("[params]\nc11 = 1" + "0" * 400 + "\n", "c11"),
    "inconsistent": ("[params]\nwheel_profile_radius = 0.2\n", "wheel_profile_radius"),
    "duplicate_key": ("[params]\nfriction = 0.3\nfriction = 0.4\n", "not valid TOML"),
}


@pytest.fixture
def param_file(tmp_path, request):
    content, word = PARAM_FILES[request.param]
    path = tmp_path / f"{request.param}.toml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path, word


@pytest.mark.parametrize("command", ["solve", "validate", "params"])
@pytest.mark.parametrize("param_file", list(PARAM_FILES), indirect=True)
def test_cli_rejects_bad_parameter_files(capsys, command, param_file):
    path, word = param_file
    assert_one_line_error(*run_cli(capsys, [command, "--params", path]), word)


@pytest.mark.parametrize("command", ["solve", "validate", "params"])
@pytest.mark.parametrize("argv, word", [
    (["--params", "/nonexistent/vehicle.toml"], "/nonexistent/vehicle.toml"),
    (["--params", "."], "cannot read"),
    (["--set", "friction"], "NAME=VALUE"),
    (["--set", "friction="], "NAME=VALUE"),
    (["--set", "=0.3"], "unknown parameter"),
    (["--set", "frictoin=0.3"], "frictoin"),
    (["--set", "friction=abc"], "friction"),
    (["--set", "friction=0x1p-2"], "friction"),
    (["--set", "friction=nan"], "friction"),
    (["--set", "friction=inf"], "friction"),
    (["--set", "friction=1e400"], "friction"),
    (["--set", "friction=1"], "friction"),
    (["--set", "cant=-0.3"], "cant"),
    (["--set", "primary_ky=0"], "primary_ky"),
    (["--set", "friction=0.3", "--set", "flange_clearance=-1e-3"], "flange_clearance"),
    (["--model", "papr"], "--model"),
    (["--frobnicate"], "frobnicate"),
])
def test_cli_rejects_bad_options(capsys, command, argv, word):
    assert_one_line_error(*run_cli(capsys, [command, *argv]), word)


@pytest.mark.parametrize("argv, word", [
    (["--radius", "0"], "radius"), (["--radius", "-280"], "radius"), (["--radius=-inf"], "radius"),
    (["--radius", "nan"], "radius"), (["--radius", "abc"], "--radius"), (["--radius"], "--radius"),
    (["--speed", "-1"], "speed"), (["--speed", "inf"], "speed"), (["--speed", "nan"], "speed"),
    (["--speed", "13 m/s"], "--speed"),
])
def test_cli_solve_rejects_bad_operating_points(capsys, argv, word):
    assert_one_line_error(*run_cli(capsys, ["solve", *argv]), word)


def test_cli_rejects_unknown_and_missing_commands(capsys):
    assert_one_line_error(*run_cli(capsys, ["frobnicate"]), "frobnicate")
    assert_one_line_error(*run_cli(capsys, []), "command")


def test_every_command_rejects_an_unknown_parameter_with_exit_2(capsys, tmp_path):
    """Each subcommand, those written later included, reports a bad --set in one line with exit 2 and writes
    nothing; for the known ones, with the options they require given, the message names the parameter."""
    (tmp_path / "c.toml").write_text("[design]\nprimary_kx = [1e7, 1e8]\n[operating_points]\nradius = [300.0]\n"
                                     "speed = [13.0]\n[objective]\nweights = { mean_nadal_ratio = 1.0 }\n")
    required = {"solve": [], "validate": [], "params": [], "sweep": ["--out", tmp_path / "t.csv"],
                "tune": ["--config", tmp_path / "c.toml", "--out", tmp_path / "o.toml"], "mc": ["--samples", "8"]}
    for command in COMMANDS:
        name = command.__name__.rsplit("_", 1)[-1]
        before = set(tmp_path.iterdir())
        code, out, err = run_cli(capsys, [name, *required.get(name, []), "--set", "frictoin=0.3"])
        assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, (name, err)
        assert name not in required or "frictoin" in err, (name, err)
        assert set(tmp_path.iterdir()) == before, name


def test_parameter_file_errors_leave_no_output_file(capsys, tmp_path):
    """Commands that write files write nothing when the input is bad (checked for those that exist)."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[params]\nfriction = nan\n")
    names = {command.__name__.rsplit("_", 1)[-1] for command in COMMANDS}
    targets = {"sweep": ["--out", tmp_path / "out" / "table.csv", "--plot", tmp_path / "out" / "chart.png"],
               "tune": ["--config", tmp_path / "c.toml", "--out", tmp_path / "out" / "tuned.toml"],
               "mc": ["--samples", "8", "--out", tmp_path / "out" / "mc.npz", "--plot", tmp_path / "out" / "mc.png"]}
    (tmp_path / "out").mkdir()
    (tmp_path / "c.toml").write_text("[design]\nprimary_kx = [1e7, 1e8]\n[operating_points]\nradius = [300.0]\n"
                                     "speed = [13.0]\n[objective]\nweights = { mean_nadal_ratio = 1.0 }\n")
    for name, argv in targets.items():
        if name not in names:
            continue
        code, out, err = run_cli(capsys, [name, *argv, "--params", bad])
        assert code == 2 and len(err.splitlines()) == 1 and "friction" in err, (name, err)
        assert list((tmp_path / "out").iterdir()) == [], name


TOLERANCE_FILES = {  # name: (content, word the message must contain)
    "malformed": ("[tolerances.friction\ndist = 'normal'\n", "not valid TOML"),
    "wrong_table": ("[tolerance.friction]\ndist = 'normal'\ncov = 0.1\n", "[tolerances]"),
    "empty": ("[tolerances]\n", "empty"),
    "unknown_parameter": ("[tolerances.frictoin]\ndist = 'normal'\ncov = 0.1\n", "frictoin"),
    "not_a_table": ("[tolerances]\nfriction = 0.1\n", "friction"),
    "unknown_key": ("[tolerances.friction]\ndist = 'normal'\ncv = 0.1\n", "cv"),
    "missing_dist": ("[tolerances.friction]\ncov = 0.1\n", "dist"),
    "unknown_dist": ("[tolerances.friction]\ndist = 'gauss'\ncov = 0.1\n", "gauss"),
    "dist_not_a_string": ("[tolerances.friction]\ndist = 3\ncov = 0.1\n", "dist"),
    "negative_cov": ("[tolerances.friction]\ndist = 'normal'\ncov = -0.1\n", "cov"),
    "string_cov": ("[tolerances.friction]\ndist = 'normal'\ncov = '10 %'\n", "cov"),
    "nan_std": ("[tolerances.friction]\ndist = 'normal'\nstd = nan\n", "std"),
    "huge_integer": ("[tolerances.friction]\ndist = 'normal'\nstd = 1" + "0" * 400 + "\n", "std"),
    "cov_and_std": ("[tolerances.friction]\ndist = 'normal'\ncov = 0.1\nstd = 0.01\n", "std"),
    "low_above_high": ("[tolerances.friction]\ndist = 'uniform'\nlow = 0.4\nhigh = 0.2\n", "low"),
    "missing_high": ("[tolerances.friction]\ndist = 'uniform'\nlow = 0.2\n", "high"),
    "outside_range": ("[tolerances.friction]\ndist = 'uniform'\nlow = 0.2\nhigh = 1.5\n", "friction"),
}


@pytest.mark.parametrize("name", list(TOLERANCE_FILES))
def test_cli_mc_rejects_bad_tolerance_files(capsys, tmp_path, name):
    content, word = TOLERANCE_FILES[name]
    path = tmp_path / "tol.toml"
    path.write_text(content)
    out = tmp_path / "out"
    out.mkdir()
    argv = ["mc", "--tolerances", path, "--samples", "8", "--out", out / "mc.npz", "--plot", out / "mc.png"]
    assert_one_line_error(*run_cli(capsys, argv), word)
    assert list(out.iterdir()) == []


_CONFIG = {
    "design": "[design]\nprimary_kx = [1e7, 1e8]\n",
    "points": "[operating_points]\nradius = [300.0]\nspeed = [13.0]\n",
    "objective": "[objective]\nweights = { mean_nadal_ratio = 1.0 }\n",
}
TUNE_CONFIGS = {  # name: (content, word the message must contain)
    "malformed": ("[design\n", "not valid TOML"),
    "missing_design": (_CONFIG["points"] + _CONFIG["objective"], "design"),
    "unknown_top_key": ("stepz = 3\n" + "".join(_CONFIG.values()), "stepz"),
    "unknown_parameter": ("[design]\nfrictoin = [0.1, 0.3]\n" + _CONFIG["points"] + _CONFIG["objective"],
                          "frictoin"),
    "bounds_not_a_pair": ("[design]\nprimary_kx = [1e7]\n" + _CONFIG["points"] + _CONFIG["objective"],
                          "primary_kx"),
    "bounds_nan": ("[design]\nprimary_kx = [nan, 1e8]\n" + _CONFIG["points"] + _CONFIG["objective"],
                   "primary_kx"),
    "radius_string": (_CONFIG["design"] + "[operating_points]\nradius = '300'\nspeed = [13.0]\n"
                      + _CONFIG["objective"], "radius"),
    "radius_negative": (_CONFIG["design"] + "[operating_points]\nradius = [-300.0]\nspeed = [13.0]\n"
                        + _CONFIG["objective"], "radius"),
    "unknown_objective": (_CONFIG["design"] + _CONFIG["points"] + "[objective]\nweights = { comfort = 1.0 }\n",
                          "comfort"),
    "negative_weight": (_CONFIG["design"] + _CONFIG["points"] + "[objective]\nweights = { mean_nadal_ratio = -1 }\n",
                        "mean_nadal_ratio"),
    "unknown_optimizer": ("".join(_CONFIG.values()) + "[optimizer]\nname = 'lbfgs'\n", "lbfgs"),
    "negative_rate": ("".join(_CONFIG.values()) + "[optimizer]\nlearning_rate = -0.1\n", "learning_rate"),
    "steps_float": ("steps = 2.5\n" + "".join(_CONFIG.values()), "steps"),
    "robust_without_tolerances": ("".join(_CONFIG.values()) + "[robust]\nsamples = 4\n", "tolerances"),
}


@pytest.mark.parametrize("name", list(TUNE_CONFIGS))
def test_cli_tune_rejects_bad_configurations(capsys, tmp_path, name):
    content, word = TUNE_CONFIGS[name]
    config = tmp_path / "tune.toml"
    config.write_text(content)
    out = tmp_path / "out"
    out.mkdir()
    assert_one_line_error(*run_cli(capsys, ["tune", "--config", config, "--out", out / "tuned.toml"]), word)
    assert list(out.iterdir()) == []
