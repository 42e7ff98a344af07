"""Sweeps: spec errors, the process pool and Ray giving the bytes of a run started alone, resume, failures, report."""

import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import viapoint
from viapoint.cli import main
from viapoint.errors import InvalidInput
from viapoint.experiments.presets import preset
from viapoint.experiments.sweep import load_spec, open_sweep, parse_spec, ray_runtime_env, ray_task, run_sweep

ROOT = Path(viapoint.__file__).resolve().parents[1]
#: 2 letters x 2 seeds, 5 trials; stages so loose that each is met after one trial (a window of one
#: trial also settles a polish stage at its first), so every run passes all five stages and
#: converges at trial 5.
SPEC = """
[base]
trials = 5
window = 1
"stages.0.threshold_pct" = 100.0
"stages.1.threshold_pct" = 100.0
"stages.2.threshold_pct" = 100.0
"stages.3.threshold_pct" = 100.0
"stages.4.threshold_pct" = 100.0
"legibility.required" = false

[axes]
teaching.source = ["a", "c"]
seed = [0, 1]
"""
NAMES = ["source-a_seed-0", "source-a_seed-1", "source-c_seed-0", "source-c_seed-1"]


def _trials(sweep: Path) -> dict[str, bytes]:
    return {n: (sweep / "runs" / n / "trials.jsonl").read_bytes() for n in NAMES}


def _results(sweep: Path) -> list[dict]:
    with open(sweep / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "small.toml"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def pool_sweep(spec_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pool") / "sweep"
    assert main(["sweep", str(spec_file), "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def ray_session():
    """One local Ray instance for every Ray test (its start-up is slow)."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


# -- the spec -------------------------------------------------------------------------
def test_spec_expands_to_the_product_with_names_and_full_configurations():
    runs = parse_spec(SPEC)
    assert [r.name for r in runs] == NAMES
    assert runs[1].varied == {"teaching.source": "a", "seed": 1}
    assert runs[2].config.teaching.source == "c" and runs[2].config.seed == 0
    assert all(r.config.trials == 5 and r.config.window == 1 for r in runs)
    assert [s.threshold_pct for s in runs[0].config.stages] == [100.0] * 5
    listed = parse_spec(
        'preset = "paper"\n[[runs]]\nteaching.source = "hello"\n[[runs]]\nseed = 2\n"agent.gamma" = 0.3\n'
    )
    assert [r.name for r in listed] == ["source-hello", "seed-2_gamma-0.3"]
    assert listed[0].config.agent.kind == "paper" and listed[1].config.agent.gamma == 0.3
    assert listed[1].config.teaching.source == "a"


def test_the_paper_spec_is_the_paper_preset_over_five_seeds():
    _, runs = load_spec(ROOT / "scripts" / "paper.toml")
    assert [r.name for r in runs] == [f"seed-{s}" for s in range(5)]
    assert [r.config for r in runs] == [dataclasses.replace(preset("paper"), seed=s) for s in range(5)]


@pytest.mark.parametrize(
    "text, message",
    [
        ("[axes]\nagent.foo = [1, 2]", r"axis 'agent.foo' value 1: unknown configuration key 'agent.foo'; agent takes"),
        ("[base]\ntrail = 3\n[axes]\nseed = [0]", r"\[base\]: unknown configuration key 'trail'"),
        ("[axis]\nseed = [0]", r"unknown key 'axis'"),
        ("[axes]\nseed = []", r"axis 'seed' must be a non-empty list of values"),
        ("[axes]\nseed = 3", r"axis 'seed' must be a non-empty list of values, got 3"),
        ('[axes]\nseed = [0, "one"]', r"axis 'seed' value 'one': seed must be an integer, got a string 'one'"),
        ('[axes]\n"stages.0.cap" = [2.5]', r"axis 'stages.0.cap' value 2.5: stages.0.cap must be an integer"),
        ("[axes]\nseed = [0, 1, 0]", r"duplicate run \{'seed': 0\}: the same configuration as \{'seed': 0\}"),
        ("[[runs]]\nseed = 1\n[[runs]]\nseed = 2\n[[runs]]\nseed = 1", r"duplicate run \{'seed': 1\}"),
        ("[axes]\ntrials = [5, 500]\n[[runs]]\nseed = 1", r"give \[axes\] or \[\[runs\]\], not both"),
        ('preset = "nope"', r"unknown preset 'nope'"),
        ("[axes\nseed = [0]", r"is not valid TOML"),
        (
            '[axes]\n"teaching.source" = ["a", "\u00e9"]',
            r"axis 'teaching.source' value '\u00e9': teaching: the Hershey 'scripts' font has no glyph for '\u00e9'",
        ),
    ],
)
def test_bad_specs_are_clean_errors_naming_the_key(text, message):
    with pytest.raises(InvalidInput, match=message):
        parse_spec(text, "spec.toml")


def test_a_sweep_folder_refuses_a_different_spec_and_names_the_difference(tmp_path, capsys):
    runs = parse_spec(SPEC)
    open_sweep(tmp_path / "s", SPEC, runs)
    assert (tmp_path / "s" / "sweep.toml").read_text() == SPEC
    open_sweep(tmp_path / "s", SPEC + "\n# a comment changes nothing\n", runs)  # the same sweep
    other = SPEC.replace("trials = 5", "trials = 6")
    with pytest.raises(InvalidInput, match=r"holds a different sweep: run source-a_seed-0: trials: 5 -> 6"):
        open_sweep(tmp_path / "s", other, parse_spec(other))
    fewer = SPEC.replace('["a", "c"]', '["a"]')
    with pytest.raises(InvalidInput, match=r"run source-c_seed-0 is not in the new spec"):
        open_sweep(tmp_path / "s", fewer, parse_spec(fewer))
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInput, match=r"is not empty and holds no sweep"):
        open_sweep(tmp_path / "busy", SPEC, runs)
    (tmp_path / "other.toml").write_text(other)
    assert main(["sweep", str(tmp_path / "other.toml"), "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert "trials: 5 -> 6" in capsys.readouterr().err


# -- running ----------------------------------------------------------------------------
def test_pool_sweep_runs_equal_the_same_runs_started_alone_with_learn(pool_sweep, tmp_path, capsys):
    rows = _results(pool_sweep)
    assert [r["run"] for r in rows] == NAMES
    assert [r["teaching.source"] for r in rows] == ["a", "a", "c", "c"] and [r["seed"] for r in rows] == list("0101")
    for r in rows:
        assert r["converged"] == "True" and r["trials"] == "5" and r["trials_to_one_movement"] == "3"
        assert (r["stage1_end_trial"], r["stage2_end_trial"], r["stage3_end_trial"]) == ("1", "2", "3")
        assert r["final_primitives"] == "1" and 5 <= int(r["final_via"]) <= 10 and r["error"] == ""
        assert float(r["final_mean_error_mm"]) < float(r["final_max_error_mm"])
        assert 0 < float(r["cpu_s"]) and 0 < float(r["wall_s"])
        summary = json.loads((pool_sweep / "runs" / r["run"] / "summary.json").read_text())
        assert int(r["final_via"]) == summary["final"]["n_via"]
        assert float(r["final_mean_error_mm"]) == summary["final"]["mean_error_mm"]
    trials = _trials(pool_sweep)
    assert len(set(trials.values())) == 4 and all(t.count(b"\n") == 5 for t in trials.values())
    for name in NAMES:
        alone = tmp_path / name
        assert (
            main(["learn", "--config", str(pool_sweep / "runs" / name / "config.toml"), "--out", str(alone), "--quiet"])
            == 0
        )
        assert (alone / "trials.jsonl").read_bytes() == trials[name], name
        assert (alone / "config.toml").read_bytes() == (pool_sweep / "runs" / name / "config.toml").read_bytes()
    # The same run from flags rather than the stored configuration.
    flags = ["--set", "window=1", "--set", "legibility.required=false"] + [
        a for s in range(5) for a in ("--set", f"stages.{s}.threshold_pct=100")
    ]
    assert (
        main(
            [
                "learn",
                "--letter",
                "c",
                "--seed",
                "1",
                "--trials",
                "5",
                *flags,
                "--out",
                str(tmp_path / "flags"),
                "--quiet",
            ]
        )
        == 0
    )
    assert (tmp_path / "flags" / "trials.jsonl").read_bytes() == trials["source-c_seed-1"]
    capsys.readouterr()
    assert main(["sweep", str(pool_sweep), "--quiet"]) == 0  # the folder alone resumes its own spec
    assert "0 ran now, 4 skipped (finished before), 0 failed; 4 converged" in capsys.readouterr().out


def test_ray_sweep_gives_the_same_bytes_as_the_process_pool(ray_session, spec_file, pool_sweep, tmp_path, capsys):
    out = tmp_path / "ray"
    assert main(["sweep", str(spec_file), "--out", str(out), "--backend", "ray", "--quiet"]) == 0
    assert "4 ran now" in capsys.readouterr().out
    assert _trials(out) == _trials(pool_sweep)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows]  # noqa: E731
    assert strip(_results(out)) == strip(_results(pool_sweep))
    assert not (out / ".sweep-token").exists()


def test_a_ray_worker_that_cannot_see_the_sweep_folder_sends_the_run_back(ray_session, pool_sweep, tmp_path):
    ray = ray_session
    name = "source-c_seed-1"
    config = (pool_sweep / "runs" / name / "config.toml").read_text()
    task = ray.remote(num_cpus=1, max_retries=0)(ray_task).options(runtime_env=ray_runtime_env())
    row, files, worker_viapoint = ray.get(
        task.remote(config, str(tmp_path / "elsewhere"), str(tmp_path / "no-token"), "x", {})
    )
    assert Path(worker_viapoint).resolve() == Path(viapoint.__file__).resolve()  # the worker ran this tree's code
    assert row["converged"] is True and row["error"] == ""
    assert files["trials.jsonl"] == _trials(pool_sweep)[name]
    assert {"config.toml", "checkpoint.npz", "summary.json", "final.npz", "fig10_whole_run_error.png"} <= set(files)
    assert not (tmp_path / "elsewhere").exists()


def _sweep_process(spec: Path, out: Path, jobs: int, stderr=subprocess.DEVNULL) -> subprocess.Popen:
    """`viapoint sweep` of this tree in a new session: the driver and its workers form one process group."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    return subprocess.Popen(
        [sys.executable, "-m", "viapoint.cli", "sweep", str(spec), "--out", str(out), "--jobs", str(jobs), "--quiet"],
        cwd=ROOT,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=stderr,
    )


def test_an_interrupted_sweep_reruns_only_what_is_unfinished(spec_file, pool_sweep, tmp_path, capsys):
    out = tmp_path / "killed"
    proc = _sweep_process(spec_file, out, jobs=1)
    first = out / "runs" / NAMES[0] / "summary.json"
    deadline = time.monotonic() + 240
    while not first.is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert first.is_file(), "the first run did not finish before the deadline"
    unfinished = [n for n in NAMES if not (out / "runs" / n / "summary.json").is_file()]
    assert unfinished, "the sweep finished before it was killed"
    before = {n: (out / "runs" / n / "trials.jsonl").read_bytes() for n in NAMES if n not in unfinished}
    stamp = first.stat().st_mtime_ns
    capsys.readouterr()
    assert main(["sweep", str(spec_file), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert f"{len(unfinished)} ran now, {4 - len(unfinished)} skipped (finished before), 0 failed" in printed
    assert first.stat().st_mtime_ns == stamp  # a finished run is not touched again
    assert all(_trials(out)[n] == b for n, b in before.items())
    assert _trials(out) == _trials(pool_sweep)
    assert [r["run"] for r in _results(out)] == NAMES


def test_a_failed_run_is_recorded_and_the_others_complete(tmp_path, capsys):
    spec = tmp_path / "mixed.toml"
    spec.write_text('[base]\ntrials = 2\n[[runs]]\nteaching.source = "c"\n[[runs]]\nteaching.source = "gone.csv"\n')
    out = tmp_path / "mixed"
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "2", "--quiet"]) == 1
    printed = capsys.readouterr().out
    assert "1 ran now, 0 skipped (finished before), 1 failed" in printed and "failed: source-gone.csv" in printed
    rows = {r["run"]: r for r in _results(out)}
    assert rows["source-c"]["error"] == "" and rows["source-c"]["trials"] == "2"
    assert "gone.csv" in rows["source-gone.csv"]["error"] and rows["source-gone.csv"]["converged"] == ""
    assert "Traceback" in (out / "runs" / "source-gone.csv" / "error.txt").read_text()
    # The stored configuration names the recording by its absolute path, so any worker finds it.
    assert json.loads((out / "sweep.json").read_text())["runs"][1]["config"]["teaching"]["source"] == str(
        (Path.cwd() / "gone.csv").resolve()
    )
    assert main(["report", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "2 runs in 2 conditions: 1 finished" in report and "source-gone.csv (source gone.csv): failed" in report


# -- the report ---------------------------------------------------------------------------
def test_report_gives_figures_tables_and_numbers_across_seeds(pool_sweep, tmp_path):
    out = tmp_path / "report"
    assert main(["report", str(pool_sweep), "--out", str(out)]) == 0
    for name in (
        "fig7_across_seeds.png",
        "fig10_across_seeds.png",
        "fig11_across_seeds.png",
        "report.md",
        "report.json",
    ):
        assert (out / name).stat().st_size > 0, name
    data = json.loads((out / "report.json").read_text())
    assert data["runs"] == 4 and data["finished"] == 4 and data["converged"] == 4 and data["failed"] == 0
    assert [g["label"] for g in data["conditions"]] == ["source a", "source c"]
    rows = {r["run"]: r for r in _results(pool_sweep)}
    for g, letter in zip(data["conditions"], "ac"):
        mine = [rows[f"source-{letter}_seed-{s}"] for s in (0, 1)]
        assert g["runs"] == 2 and g["converged"] == 2 and g["trials_to_one_movement"]["median"] == 3
        assert g["one_movement"] == sum(r["final_primitives"] == "1" for r in mine) == 2
        assert g["legible"] == sum(r["legible"] == "True" for r in mine)
        via = sorted(int(r["final_via"]) for r in mine)
        assert sorted(g["final_via"]["values"]) == via and g["final_via"]["median"] == sum(via) / 2
        assert [s["n"] for s in g["stage_end_via"]] == [2, 2, 2, 2, 2]
        assert g["fig10"]["trial"] == [1.0, 2.0, 3.0, 4.0, 5.0] and g["fig10"]["runs"] == [2, 2, 2, 2, 2]
        assert g["fig7"]["trial"] == [1.0]  # one stage-1 trial per run
        errors = [float(r["final_mean_error_mm"]) for r in mine]
        assert g["fig10"]["median"][-1] == pytest.approx(sum(errors) / 2)
        assert g["fig10"]["q25"][-1] == pytest.approx(min(errors) + 0.25 * abs(errors[0] - errors[1]))
    assert data["paper"]["stage1_end_trial"] == 87 and data["paper"]["final_via"] == 10
    md = (out / "report.md").read_text()
    assert "4 runs in 2 conditions: 4 finished, 4 of them converged" in md
    legible_a = data["conditions"][0]["legible"]
    assert f"| source a | 2 | 2 of 2 | 2 of 2 | {legible_a} of 2 | 3 |" in md
    assert "| paper ('a', one run) | 1 | yes | yes | - | about 300 | 87, 22 |" in md
    assert "a run whose budget ran out first did not, even if it ended on one movement" in md
    # The same sweep gives the same report, byte for byte.
    assert main(["report", str(pool_sweep), "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "report.json").read_bytes() == (out / "report.json").read_bytes()


def test_the_paper_s_marks_are_on_panels_of_its_letter_a_only_its_one_movement_before_the_polish(
    pool_sweep, tmp_path, monkeypatch
):
    import viapoint.media.sweep_figures as sweep_figures
    from viapoint.experiments.report import write_report

    drawn = {}
    monkeypatch.setattr(sweep_figures, "save_figure", lambda fig, path: drawn.setdefault(path.name, fig) and path)
    write_report(pool_sweep, tmp_path)

    def paper_marks(name):
        panels = [ax for ax in drawn[name].axes if ax.get_title()]  # the twin axes have no title
        return {
            ax.get_title().split(":")[0]: [
                [float(x) for x in line.get_xdata()]
                for line in ax.get_lines()
                if line.get_label().startswith("paper ('a')")
            ]
            for ax in panels
        }

    assert paper_marks("fig7_across_seeds.png") == {"source a": [[87, 87]], "source c": []}
    assert paper_marks("fig10_across_seeds.png") == {"source a": [[300, 300]], "source c": []}
    assert paper_marks("fig11_across_seeds.png") == {"source a": [[1, 3]], "source c": []}  # stage 3: one movement
    fig11 = [ax for ax in drawn["fig11_across_seeds.png"].axes if ax.get_title()][0]
    assert [t.get_text() for t in fig11.get_xticklabels()][::2] == [
        "stage 1\n1 via\nx 30 prim",
        "stage 3\n10 via\none movement",
        "stage 5\npolish",
    ]
    assert fig11.get_xlabel() == "stage (primitives, or one movement's via-points, per 130 samples of a stroke)"


def test_sweep_and_report_have_help(capsys):
    for command in ("sweep", "report"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "usage: viapoint " + command in capsys.readouterr().out


def test_run_sweep_refuses_a_bad_backend_or_job_count(tmp_path):
    with pytest.raises(InvalidInput, match="unknown backend 'slurm'"):
        run_sweep(parse_spec(SPEC), tmp_path, backend="slurm")
    with pytest.raises(InvalidInput, match="jobs must be a positive integer, got 0"):
        run_sweep(parse_spec(SPEC), tmp_path, jobs=0)


def test_report_tells_a_run_on_one_movement_from_a_converged_one(tmp_path):
    spec = tmp_path / "short.toml"
    spec.write_text('[base]\ntrials = 120\n[[runs]]\nteaching.source = "a"\n')  # ends in the one-movement stage
    out = tmp_path / "short"
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    (row,) = _results(out)
    assert row["converged"] == "False" and row["final_primitives"] == "1" and row["trials_to_one_movement"] == ""
    assert main(["report", str(out)]) == 0
    (g,) = json.loads((out / "report.json").read_text())["conditions"]
    assert (g["converged"], g["one_movement"], g["trials_to_one_movement"]["n"]) == (0, 1, 0)
    assert g["legible"] == (row["legible"] == "True")
    md = (out / "report.md").read_text()
    assert "1 finished, 0 of them converged" in md and f"| 1 | 0 of 1 | 1 of 1 | {g['legible']} of 1 | - |" in md
    assert "| source-a | NO | yes |" in md  # per run: not converged, ended on one movement


def test_report_reads_a_folder_of_runs_without_a_spec(pool_sweep, tmp_path):
    import shutil

    from viapoint.experiments.report import conditions, load_runs

    shutil.copytree(pool_sweep / "runs", tmp_path / "runs")  # e.g. the suite's folder: runs, no sweep.json
    runs = load_runs(tmp_path)
    assert [r["varied"] for r in runs][:2] == [{"seed": 0, "teaching.source": "a"}, {"seed": 1, "teaching.source": "a"}]
    assert [(label, len(members)) for label, _, members in conditions(runs)] == [("source a", 2), ("source c", 2)]
    with pytest.raises(InvalidInput, match="not a sweep folder"):
        load_runs(tmp_path / "runs")


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _long_sweep_under_way(tmp_path: Path, name: str, stderr=subprocess.DEVNULL):
    """(spec, out, driver) of a 2-run sweep started in its own process group, once both runs are writing trials."""
    spec = tmp_path / "long.toml"
    spec.write_text('[base]\ntrials = 1000\n[axes]\nteaching.source = ["l", "n"]\n')  # both converge by 500
    out = tmp_path / name
    proc = _sweep_process(spec, out, jobs=2, stderr=stderr)
    trials = [out / "runs" / run / "trials.jsonl" for run in ("source-l", "source-n")]
    deadline = time.monotonic() + 240
    while not all(t.is_file() and t.stat().st_size for t in trials) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()[1].decode()[-500:] if stderr is subprocess.PIPE else ""
        time.sleep(0.05)
    return spec, out, proc


def test_the_workers_of_a_killed_sweep_end_and_a_rerun_resumes_them(tmp_path, capsys):
    spec, out, proc = _long_sweep_under_way(tmp_path, "killed")
    proc.kill()  # SIGKILL: the driver runs no cleanup
    proc.wait(timeout=10)
    deadline = time.monotonic() + 20
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _group_alive(proc.pid), "a worker outlived its killed sweep"
    assert not any((out / "runs" / n / "summary.json").exists() for n in ("source-l", "source-n"))
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    assert "2 ran now, 0 skipped (finished before), 0 failed; 2 converged" in capsys.readouterr().out


def test_a_terminated_sweep_stops_its_workers_and_a_rerun_resumes_them(tmp_path, capsys):
    spec, out, proc = _long_sweep_under_way(tmp_path, "terminated", stderr=subprocess.PIPE)
    proc.send_signal(signal.SIGTERM)  # the driver only, as `kill PID` sends it
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM
    assert "interrupted" in err.decode()
    deadline = time.monotonic() + 10
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _group_alive(proc.pid), "a worker outlived its terminated sweep"
    assert not any((out / "runs" / n / "summary.json").exists() for n in ("source-l", "source-n"))
    # The workers' run locks went with them, so the rerun resumes both runs.
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    assert "2 ran now, 0 skipped (finished before), 0 failed; 2 converged" in capsys.readouterr().out


def test_a_sweep_into_a_log_draws_no_progress_bar(tmp_path, capsys):
    spec = tmp_path / "one.toml"
    spec.write_text(SPEC.replace('teaching.source = ["a", "c"]\nseed = [0, 1]', "seed = [0]"))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "sweep"), "--jobs", "1"]) == 0
    err = capsys.readouterr().err
    assert "sweep:" not in err and "\r" not in err  # stderr is not a terminal here, as in a log


def test_a_runs_entry_that_leaves_a_varied_field_out_is_reported_with_the_base_value(tmp_path):
    base = SPEC.split("[axes]")[0]
    spec = tmp_path / "runs.toml"
    spec.write_text(base + '[[runs]]\nteaching.source = "c"\n[[runs]]\nteaching.source = "c"\n"agent.gamma" = 0.3\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "sweep"), "--jobs", "1", "--quiet"]) == 0
    gammas = {r["run"]: r["agent.gamma"] for r in _results(tmp_path / "sweep")}
    assert gammas == {"source-c": str(preset("default").agent.gamma), "source-c_gamma-0.3": "0.3"}
    assert main(["report", str(tmp_path / "sweep"), "--out", str(tmp_path / "report")]) == 0
    labels = [g["label"] for g in json.loads((tmp_path / "report" / "report.json").read_text())["conditions"]]
    assert labels == [f"source c, gamma {preset('default').agent.gamma}", "source c, gamma 0.3"]


def test_a_runs_entry_s_values_are_shown_as_the_configuration_holds_them_and_a_missing_one_is_empty():
    from viapoint.experiments.report import conditions
    from viapoint.experiments.sweep import varied_values

    base = SPEC.split("[axes]")[0].replace("[base]\n", '[base]\n"agent.gamma" = 1.0\n')
    runs = parse_spec(
        base
        + '[[runs]]\nseed = 0\n"agent.gamma" = 1\n[[runs]]\nseed = 1\n[[runs]]\nseed = 2\n"stages.4.max_trials" = 9\n'
    )
    keys = ["seed", "agent.gamma", "stages.4.max_trials"]
    shown = [varied_values(r.varied, r.config, keys) for r in runs]
    assert [v["agent.gamma"] for v in shown] == [1.0, 1.0, 1.0]  # 1 and 1.0 are one value
    short = dataclasses.replace(runs[0].config, stages=runs[0].config.stages[:3])
    assert varied_values({}, short, keys)["stages.4.max_trials"] is None  # a stage it does not have
    groups = conditions([{"varied": r.varied, "config": r.config} for r in runs[:2]])
    assert [label for label, _, _ in groups] == ["gamma 1.0"]  # one condition over both seeds
