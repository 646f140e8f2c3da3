"""`railjax sweep`: ranges, files, chart, progress bar and one-line errors."""

import csv
import io
import sys

import numpy as np
import pytest

import railjax
from railjax.cli import main


def _run(capsys, *args):
    code = main(["sweep", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_ranges_and_lists_make_a_grid_with_one_row_per_case(tmp_path, capsys):
    path = tmp_path / "sweep.csv"
    code, out, err = _run(capsys, "--radius", "200,400", "--speed", "10:20:2", "--set", "friction=0.2,0.3",
                          "--set", "cant=0.05", "--out", str(path))
    assert code == 0 and err == ""  # not a terminal: no progress bar
    assert "8 cases over radius (2) × speed (2) × friction (2)" in out and "8 converged" in out
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8
    assert sorted({float(r["speed [m/s]"]) for r in rows}) == [10.0, 20.0]
    # The same inputs in the same form (friction varying, cant shared) as in the sweep: the same bits.
    ref = railjax.solve(railjax.Params().replace(friction=np.array([0.2, 0.3]), cant=0.05), radius=400.0, speed=20.0)
    assert float(rows[-1]["derailment_force [N]"]) == float(ref.derailment_force[1])
    assert rows[-1]["converged"] == "true"


def test_plain_set_is_a_fixed_value_and_npz_keeps_it(tmp_path, capsys):
    path = tmp_path / "sweep.npz"
    code, out, _ = _run(capsys, "--radius", "300:900:4", "--set", "friction=0.3", "--out", str(path), "--quiet")
    assert code == 0 and out == ""
    back = railjax.read_sweep(path)
    assert list(back.axes) == ["radius"] and back.fixed["friction"] == 0.3 and back.fixed["speed"] == 13.0
    np.testing.assert_array_equal(back.axes["radius"], [300.0, 500.0, 700.0, 900.0])


def test_plot_writes_a_chart(tmp_path, capsys):
    chart = tmp_path / "chart.png"
    code, out, _ = _run(capsys, "--radius", "70,110", "--speed", "5:40:3", "--out", str(tmp_path / "s.csv"),
                        "--plot", str(chart), "--limit", "0.8")
    assert code == 0 and chart.read_bytes()[:4] == b"\x89PNG"
    assert "above the limit F/N = 0.8" in out


def test_progress_bar_only_on_a_terminal(tmp_path, capsys, monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    for quiet, expect_bar in ((False, True), (True, False)):
        terminal = Terminal()
        monkeypatch.setattr(sys, "stderr", terminal)
        code = main(["sweep", "--radius", "200,400", "--out", str(tmp_path / "s.csv")] + ["--quiet"] * quiet)
        assert code == 0 and ("2/2 cases" in terminal.getvalue()) == expect_bar


@pytest.mark.parametrize("args, message", [
    (["--radius", "150:1500"], "--radius expects"),
    (["--speed", "1:2:x"], "--speed expects"),
    (["--speed", "5:25:0"], "--speed expects"),
    (["--set", "friction=0.1,abc"], "--set friction expects"),
    (["--set", "frction=0.1:0.3:3"], "unknown parameter 'frction'"),
    (["--set", "friction=0.5:1.5:3"], "friction"),
    (["--radius", "100,-4"], "radius"),
    (["--chunk-size", "0"], "--chunk-size"),
    (["--out", "OUT.xlsx"], "must end in .csv, .npz, .nc"),
    (["--out", "nowhere/s.csv"], "does not exist"),
    (["--plot", "chart.png"], "--plot needs ranges"),
    (["--radius", "100,200", "--speed", "5,10", "--plot", "chart.gif"], "--plot 'chart.gif' must end in"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    if "--out" not in args:
        args = [*args, "--out", "s.csv"]
    code, out, err = _run(capsys, *args)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written
