"""The `viapoint` command line."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from viapoint.cli import build_parser, main


def test_version_is_the_installed_package_s(capsys):
    import importlib.metadata

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"viapoint {importlib.metadata.version('viapoint')}"


def test_python_dash_m_viapoint_is_the_same_command_line():
    import importlib.metadata

    out = subprocess.run([sys.executable, "-m", "viapoint", "--version"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"viapoint {importlib.metadata.version('viapoint')}"
    mistyped = [sys.executable, "-m", "viapoint", "learn", "--trails", "3"]
    refused = subprocess.run(mistyped, capture_output=True, text=True)
    assert refused.returncode == 2
    assert refused.stderr.startswith("viapoint learn: error") and "did you mean --trials?" in refused.stderr


def test_help_lists_the_commands():
    out = subprocess.run([sys.executable, "-m", "viapoint.cli", "--help"], capture_output=True, text=True, check=True)
    listed = re.findall(r"^    (\w+) +\S", out.stdout, flags=re.MULTILINE)  # each command with its help line
    commands = next(a for a in build_parser()._actions if a.dest == "command").choices
    assert sorted(listed) == sorted(commands)
    expected = {"learn", "check", "extract", "analyze", "render", "suite", "sweep", "report", "config", "cache"}
    assert expected <= set(listed)


def test_every_criterion_has_its_cost_s_unit():
    from viapoint.physics.planner import COST_UNITS, CRITERIA

    assert set(COST_UNITS) == set(CRITERIA)


def test_check_writes_json_and_png_with_small_differences(tmp_path, capsys):
    assert main(["check", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "planned vs executed pen [mm]" in printed
    data = json.loads((tmp_path / "check.json").read_text())
    assert f"criterion ctc, cost {data['cost']:.4f} N^2 m^2 / s, solver" in printed
    assert data["comparison"]["pen_max_mm"] < 0.05
    assert data["comparison"]["tau_applied_max"] < 1e-9
    assert (tmp_path / "check.png").stat().st_size > 10_000
    assert data["departure"] is None and "the execution follows the plan: pen within 1 mm" in printed


def test_a_check_too_fast_for_the_arm_says_the_execution_does_not_follow_and_exits_1(tmp_path, capsys):
    # 5 points in 50 ms: the plan is solved, but its torques are far beyond a human arm's and the
    # simulation's 4 ms step cannot follow it.
    assert main(["check", "--duration", "0.05", "--out", str(tmp_path)]) == 1
    printed = capsys.readouterr().out
    assert "the execution does NOT follow the plan: the executed pen departs from the plan by" in printed
    assert "joint torques reach" in printed and "give a longer --duration" in printed
    data = json.loads((tmp_path / "check.json").read_text())
    assert data["comparison"]["pen_max_mm"] > 1 and data["comparison"]["peak_torque_nm"] > 100 and data["departure"]


def test_check_with_unreachable_point_exits_with_a_clear_error(tmp_path, capsys):
    assert main(["check", "--points", "0,0.4", "0,0.9", "--out", str(tmp_path)]) == 2
    assert "outside the reachable annulus" in capsys.readouterr().err


def test_bad_point_syntax_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit):
        main(["check", "--points", "0;0.4"])
    assert "a point is 'x,y' in metres" in capsys.readouterr().err


def test_extract_prints_and_writes_error_against_via_points(tmp_path, capsys):
    assert main(["extract", "--max-via", "3", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert (
        "interior via-points" in printed
        and "not legible (mean at most 2.5%, max at most 12% of the 76.1 mm letter size) up to 3 interior" in printed
    )
    data = json.loads((tmp_path / "extraction.json").read_text())
    assert data["via_points"] == [0, 1, 2, 3] and data["legible"] == [False] * 4 and data["first_legible_via"] is None
    assert data["letter_size_mm"] == pytest.approx(76.1, abs=0.05)
    assert data["mean_error_mm"][-1] < data["mean_error_mm"][0]
    assert data["indices"][0] == 0 and data["indices"][-1] == 129 and len(data["indices"]) == 5
    assert (tmp_path / "extraction.png").stat().st_size > 10_000


def test_analyze_writes_figures_and_numbers_for_a_series_of_trials(tmp_path, capsys):
    import numpy as np
    from helpers import min_jerk_strokes

    files = []
    for i, n in enumerate((5, 3, 2)):
        rec = min_jerk_strokes(
            np.tile([[0.02, 0.01], [-0.01, 0.02]], (3, 1))[:n], 0.5, 0.35, noise_m=5e-5, rng=np.random.default_rng(i)
        )
        path = tmp_path / f"trial{i}.csv"
        np.savetxt(path, np.c_[rec.t, rec.pen + [0.0, 0.4]], delimiter=",", header="t,x,y", comments="")
        files.append(str(path))
    assert main(["analyze", *files, "--teach", "a", "--out", str(tmp_path / "out")]) == 0
    data = json.loads((tmp_path / "out" / "analysis.json").read_text())
    assert [t["minima"] for t in data["trials"]] == [4, 2, 1]
    for name in ("fig2_trajectory_minima.png", "fig3_speed_profiles.png", "fig4_5_error_minima.png"):
        assert (tmp_path / "out" / name).stat().st_size > 5_000


def test_analyze_compares_lasa_demonstrations_in_their_own_coordinates(tmp_path):
    assert main(["analyze", "lasa:Sshape:0", "--teach", "lasa:Sshape:1", "--out", str(tmp_path)]) == 0
    (trial,) = json.loads((tmp_path / "analysis.json").read_text())["trials"]
    # Two people's drawings of one shape lie millimetres apart; placed on the arm, one would be 0.3 m away.
    assert trial["minima"] == 3 and 0.5 < trial["shape_error_mm"] < 5


def test_analyze_refuses_a_size_it_would_not_use(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["analyze", "lasa:Sshape:0", "--teach", "lasa:Sshape:1", "--size", "50x50", "--out", str(out)]) == 2
    assert "--size 50x50 places a text --teach; 'lasa:Sshape:1' is compared in its own coordinates" in (
        capsys.readouterr().err
    )
    assert main(["analyze", "lasa:Sshape:0", "--size", "auto", "--out", str(out)]) == 2
    assert "give --teach TEXT" in capsys.readouterr().err
    assert not out.exists()


def test_analyze_reports_a_bad_recording_clearly(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0.4\n0,0,0.4\n")
    assert main(["analyze", str(bad), "--out", str(tmp_path)]) == 2
    assert "duplicate time stamp" in capsys.readouterr().err


def test_learn_resume_from_the_command_line_continues_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["learn", "--trials", "3", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "NOT converged: stopped at its trial budget after 3 trials" in text
    assert f"continue with --out {out} --resume --trials N (N > 3)" in text
    last = json.loads((out / "summary.json").read_text())
    rule = last["legibility"]
    verdict = "legible" if rule["legible"] else "NOT legible"
    assert f"last trial 3 (not yet one movement per stroke): {verdict}, mean error" in text
    assert f"({rule['mean_error_pct']:.2f}%)" in text and f"of the {rule['letter_size_mm']:.0f} mm letter size" in text
    assert main(["learn", "--trials", "3", "--out", str(out), "--quiet"]) == 2  # refuses to overwrite
    assert f"choose another folder (--out, or out from Python), such as {out}-2" in capsys.readouterr().err
    # A bad value is named before the folder's state, which it would not get to use.
    assert main(["learn", "--trials", "3", "--size", "5x5", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "5" in err and "letter height" in err and "already holds" not in err
    assert main(["learn", "--trials", "5", "--out", str(out), "--quiet", "--resume"]) == 0  # a larger budget
    assert len((out / "trials.jsonl").read_text().splitlines()) == 5
    assert "trials = 5\n" in (out / "config.toml").read_text()  # the budget the folder's summary reports
    assert json.loads((out / "summary.json").read_text())["budget"] == 5
    assert main(["learn", "--trials", "5", "--seed", "1", "--out", str(out), "--quiet", "--resume"]) == 2


def test_config_prints_the_preset_with_overrides(capsys):
    assert main(["config", "--preset", "paper", "--set", "seed=3", "--set", "planner=baseline"]) == 0
    text = capsys.readouterr().out
    assert "seed = 3\n" in text and 'planner = "baseline"\n' in text and 'kind = "paper"' in text


def test_the_global_model_reaches_config_and_suite(capsys, tmp_path):
    arm = tmp_path / "arm.xml"
    arm.write_text((Path(__file__).parents[1] / "models" / "arm.xml").read_text())
    assert main(["--model", str(arm), "config"]) == 0
    assert f'model = "{arm}"' in capsys.readouterr().out
    suite = ["suite", "a", "--seeds", "0", "--out", str(tmp_path / "s")]
    assert main(["--model", str(tmp_path / "none.xml"), *suite]) == 2
    assert "none.xml" in capsys.readouterr().err  # refused before any run, naming the file
    assert not (tmp_path / "s").exists()
    assert main(["--model", str(arm), "suite", "a", "--agents", "cma"]) == 2
    assert "--model" in capsys.readouterr().err


def test_a_mistyped_option_is_named_with_the_nearest_one_and_its_commands_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["learn", "--leter", "sun"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --leter sun; did you mean --letter? (see viapoint learn --help)" in err
    with pytest.raises(SystemExit):
        main(["learn", "--zzzz"])
    assert "unrecognized arguments: --zzzz (see viapoint learn --help)" in capsys.readouterr().err  # nothing near
    with pytest.raises(SystemExit):
        main(["learn", "-trials", "3", "--modle", "m.xml"])
    err = capsys.readouterr().err  # one dash, and a global option in the command's place
    assert "did you mean --trials or --model (before the command)?" in err
    with pytest.raises(SystemExit):
        main(["learn", "--", "--letter", "b"])
    assert "did you mean" not in capsys.readouterr().err  # a name spelled right is not corrected


def test_learn_takes_a_trial_budget_or_auto():
    parser = build_parser()
    assert parser.parse_args(["learn", "--trials", "auto"]).trials == "auto"
    assert parser.parse_args(["learn", "--trials", "40"]).trials == 40


def test_suite_refuses_a_config_file_beside_a_preset(capsys):
    assert main(["suite", "a", "--config", "base.toml", "--preset", "paper"]) == 2
    assert "give --config or --preset, not both" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, named",
    [
        (["learn", "--size", "-5x10"], "'-5x10'"),  # a negative size is a value, not an option
        (["learn", "--trials", "0"], "'0'"),
        (["learn", "--seed", "abc"], "'abc'"),
    ],
)
def test_a_usage_error_is_one_line_naming_the_value(args, named, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(args)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and named in err
    assert err.startswith("viapoint learn: error: ") and "(see viapoint learn --help)" in err


def test_a_preset_run_gets_its_own_default_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["learn", "--trials", "2", "--quiet"]) == 0
    assert main(["learn", "--preset", "paper", "--trials", "2", "--quiet"]) == 0
    assert (tmp_path / "runs" / "a-seed0" / "summary.json").is_file()
    assert (tmp_path / "runs" / "a-paper-seed0" / "summary.json").is_file()
    assert "--resume --trials N" in capsys.readouterr().out  # 2 trials do not converge; the hint says how to go on


def test_a_size_the_workspace_cannot_hold_is_named(tmp_path, capsys):
    assert main(["learn", "--size", "900x900", "--trials", "2", "--out", str(tmp_path / "run")]) == 2
    assert "at size 900 x 900 mm the text leaves the workspace" in capsys.readouterr().err


def test_a_resumed_run_goes_on_with_its_own_configuration(tmp_path, capsys):
    out = str(tmp_path / "hi")
    assert main(["learn", "--letter", "hi", "--seed", "3", "--trials", "2", "--quiet", "--out", out]) == 0
    assert main(["learn", "--resume", "--trials", "4", "--quiet", "--out", out]) == 0
    summary = json.loads((tmp_path / "hi" / "summary.json").read_text())
    assert (summary["source"], summary["seed"], summary["trials"]) == ("hi", 3, 4)
    assert main(["learn", "--resume", "--seed", "4", "--trials", "5", "--quiet", "--out", out]) == 2
    assert "differing fields: seed: 3 -> 4" in capsys.readouterr().err  # a flag still changes it, and is refused


def test_analyze_of_a_folder_says_it_is_a_folder(tmp_path, capsys):
    assert main(["analyze", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "is a folder, not a recording" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, named",
    [
        (["learn", "--letter", "o", "--set", "teaching.source=l"], "--letter and --set teaching.source=... both"),
        (["learn", "--seed", "5", "--set", "seed=7"], "--seed and --set seed=... both set seed"),
        (["learn", "--letter", "o", "--set", 'teaching={source="l"}'], "--set teaching=... both set teaching.source"),
        (["learn", "--seed", "5", "--set", "seed"], "an override is key=value, got 'seed'"),
        (["suite", "c", "--seeds", "0", "--set", "seed=5"], "--seeds and --set seed=... both set seed"),
        (["suite", "c", "--set", "teaching.source=b"], "the suite's sources and --set teaching.source=... both"),
        (["config", "--set", "model=models/arm.xml"], None),  # no flag beside it: taken
    ],
)
def test_a_set_of_a_field_that_a_flag_beside_it_sets_is_refused(args, named, tmp_path, capsys):
    code = main([*args, "--out", str(tmp_path / "run")] if args[0] != "config" else args)
    err = capsys.readouterr().err
    if named is None:
        assert code == 0 and not err
    else:
        assert code == 2 and named in err and not (tmp_path / "run").exists()
