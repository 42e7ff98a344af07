"""The `viapoint` command line."""

import json
import subprocess
import sys

import pytest

from viapoint.cli import main


def test_help_lists_the_commands():
    out = subprocess.run([sys.executable, "-m", "viapoint.cli", "--help"], capture_output=True, text=True, check=True)
    assert "check" in out.stdout


def test_check_writes_json_and_png_with_small_differences(tmp_path, capsys):
    assert main(["check", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "planned vs executed pen [mm]" in printed
    data = json.loads((tmp_path / "check.json").read_text())
    assert data["comparison"]["pen_max_mm"] < 0.05
    assert data["comparison"]["tau_applied_max"] < 1e-9
    assert (tmp_path / "check.png").stat().st_size > 10_000


def test_check_with_unreachable_point_exits_with_a_clear_error(tmp_path, capsys):
    assert main(["check", "--points", "0,0.4", "0,0.9", "--out", str(tmp_path)]) == 2
    assert "outside the reachable annulus" in capsys.readouterr().err


def test_bad_point_syntax_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit):
        main(["check", "--points", "0;0.4"])
    assert "a point is 'x,y' in metres" in capsys.readouterr().err
