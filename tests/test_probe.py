"""A hostile user's probe of every command: huge and degenerate numbers, deep and huge TOML and JSON,
diverging learning rates, damaged run and sweep folders, arrays too big to allocate, input that used to
give silently wrong output, and sizes that used to take gigabytes or hang.

Each case runs the command (in this process, or in a child process where memory and time must be
bounded from outside) and checks: the exit status, no traceback, a message naming the value (and the
limit), no file changed outside the case's own folder, and the wall time and peak memory.
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import shutil
import subprocess
import sys
import threading
import time
import tracemalloc
import zipfile
from collections.abc import Callable
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest

from viapoint.cli import main
from viapoint.errors import InvalidInput, LearningError
from viapoint.experiments.config import RunConfig
from viapoint.experiments.runs import learn_and_finish
from viapoint.experiments.sweep import open_sweep, parse_spec

ROOT = Path(__file__).resolve().parents[1]
NINES = "9" * 29  # 99999999999999999999999999999
DEEP = 50_000
SPEC = "[base]\ntrials = 2\n[axes]\nseed = [0]\n"
#: Bounds of an in-process case that is refused (most), and of one that does real work.
# Wall bounds catch a hang or work done before a refusal (each case takes a fraction of them on a quiet
# machine); they leave room for a loaded 2-core CI machine.
REFUSED_S, REFUSED_MB = 8.0, 150
WORK_S, WORK_MB = 30.0, 400
#: Bounds of a child process: its address space (mujoco and casadi reserve much more than they use), wall, RSS.
CHILD_AS_BYTES, CHILD_S, CHILD_MB = 3 << 30, 20.0, 600


# -- the folders a case starts from -----------------------------------------------------------------
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    """A finished two-trial run of the default letter (config, trials, checkpoint, summary)."""
    out = tmp_path_factory.mktemp("probe-source") / "run"
    learn_and_finish(RunConfig(trials=2), out, progress=False)
    return out


def _recording(rows: int = 300, fs: float = 250.0) -> np.ndarray:
    t = np.arange(rows) / fs
    return np.c_[t, 0.03 * np.sin(2 * np.pi * t), 0.4 + 0.02 * np.cos(2 * np.pi * t)]


def _csv(path: Path, first: str | None = None, header: str | None = None) -> None:
    lines = [",".join(repr(float(v)) for v in row) for row in _recording()]
    if first is not None:
        lines[0] = first
    path.write_text("\n".join(([header] if header else []) + lines) + "\n")


def _copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _set_last_line(run: Path, text: str) -> None:
    path = run / "trials.jsonl"
    lines = path.read_text().splitlines()
    lines[-1] = text
    path.write_text("\n".join(lines) + "\n")


def _change_last_record(run: Path, **changes) -> None:
    record = json.loads((run / "trials.jsonl").read_text().splitlines()[-1])
    record.update(changes)
    _set_last_line(run, json.dumps(record, separators=(",", ":")))


def _change_checkpoint(run: Path, change: Callable[[dict], None]) -> None:
    path = run / "checkpoint.npz"
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    change(arrays)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _sweep_folder(run: Path, folder: Path, summary: str | None = None) -> Path:
    runs = parse_spec(SPEC)
    open_sweep(folder, SPEC, runs)
    _copy_run(run, folder / "runs" / runs[0].name)
    if summary is not None:
        (folder / "runs" / runs[0].name / "summary.json").write_text(summary)
    return folder


def _npy_claiming(path: Path, shape: tuple, data: bytes = b"\0" * 48) -> None:
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False, "shape": shape})
        f.write(data)


def _points(n: int) -> list[str]:
    th = np.linspace(0, 2 * np.pi, n)
    return [f"{0.05 * np.cos(a):.4f},{0.4 + 0.05 * np.sin(a):.4f}" for a in th]


# -- setups: each writes what its case needs into the case's folder (the working directory) ----------
def _s_run(src, here):
    _copy_run(src, here / "run")


def _s_record(**changes):
    def setup(src, here):
        _change_last_record(_copy_run(src, here / "run"), **changes)

    return setup


def _s_line(text: str):
    def setup(src, here):
        _set_last_line(_copy_run(src, here / "run"), text)

    return setup


def _s_checkpoint(change):
    def setup(src, here):
        _change_checkpoint(_copy_run(src, here / "run"), change)

    return setup


def _s_checkpoint_member_claiming(src, here):
    run = _copy_run(src, here / "run")
    head = BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (10**11,)})
    with zipfile.ZipFile(run / "checkpoint.npz", "a") as z:
        z.writestr("agent.huge.npy", head.getvalue() + b"\0" * 64)


def _s_config(text: str, name: str = "run.toml"):
    def setup(src, here):
        (here / name).write_text(text)

    return setup


def _s_bytes(name: str, data: bytes):
    def setup(src, here):
        (here / name).write_bytes(data)

    return setup


def _s_run_config(text: str):
    def setup(src, here):
        (_copy_run(src, here / "run") / "config.toml").write_text(text)

    return setup


def _s_sweep(summary: str | None = None):
    def setup(src, here):
        _sweep_folder(src, here / "sweep", summary)

    return setup


def _s_resolved(text: str):
    def setup(src, here):
        _sweep_folder(src, here / "sweep")
        (here / "sweep" / "sweep.json").write_text(text)

    return setup


def _s_summary_field(path: tuple, value):
    def setup(src, here):
        folder = _sweep_folder(src, here / "sweep")
        summary_path = folder / "runs" / "seed-0" / "summary.json"
        data = json.loads(summary_path.read_text())
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        summary_path.write_text(json.dumps(data))

    return setup


def _s_npy_claiming(shape, data=b"\0" * 48, name="rec.npy"):
    def setup(src, here):
        _npy_claiming(here / name, shape, data)

    return setup


def _s_two_rows(span_s: float, suffix: str, name: str = "long"):
    def setup(src, here):
        rows = np.array([[0.0, 0.0, 0.4], [span_s, 0.01, 0.41]])
        if suffix == ".npy":
            np.save(here / f"{name}.npy", rows)
        else:
            (here / f"{name}.csv").write_text("t,x,y\n" + "".join(",".join(map(repr, r.tolist())) + "\n" for r in rows))

    return setup


def _s_csv(first: str | None = None, header: str | None = None):
    def setup(src, here):
        _csv(here / "rec.csv", first, header)

    return setup


def _s_sparse(name: str, size: int):
    def setup(src, here):
        with open(here / name, "wb") as f:
            f.truncate(size)

    return setup


def _s_long_record(count: int):
    def setup(src, here):
        _change_last_record(_copy_run(src, here / "run"), primitives=[[0, 1]] * count)

    return setup


def _taught(name: str):
    """An ``after`` check: the extraction was made on the teaching trajectory ``name``."""

    def after(here):
        assert json.loads((here / "out" / "extraction.json").read_text())["teaching"] == name

    return after


# -- the cases ------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Case:
    """One command: its arguments, the status and message it must give, and its bounds."""

    id: str
    args: tuple[str, ...]
    rc: int = 2
    names: tuple[str, ...] = ()
    setup: Callable | None = None
    child: bool = False  # in a child process, its memory bounded from outside
    seconds: float = REFUSED_S
    mb: float = REFUSED_MB
    after: Callable[[Path], None] | None = None  # checks what a valid case wrote into its folder


def C(id, args, names=(), **kw) -> Case:
    return Case(id, tuple(args.split()) if isinstance(args, str) else tuple(args), names=tuple(names), **kw)


LEARN = "learn --quiet --out run"
DUR = ("MAX_DURATION_S", "60 s")

TRACEBACK_CASES = [
    # Huge or degenerate numbers: named with their limit before any int() or allocation.
    C("learn-duration-1e308", f"{LEARN} --duration 1e308", ("1e+308", *DUR)),
    C("learn-duration-29-nines", f"{LEARN} --duration {NINES}", ("1e+29", *DUR)),
    C("learn-duration-300", f"{LEARN} --duration 300", ("300", *DUR)),
    C("learn-duration-61", f"{LEARN} --duration 61", ("61", *DUR)),
    C("check-duration-1e308", "check --out out --duration 1e308", ("1e+308", *DUR)),
    C("check-duration-29-nines", f"check --out out --duration {NINES}", ("1e+29", *DUR)),
    C("check-duration-3000", "check --out out --duration 3000", ("3000", *DUR)),
    C("check-duration-61", "check --out out --duration 61 --criterion hand_jerk", ("61", *DUR)),
    C("extract-duration-1e308", "extract --out out --duration 1e308", ("1e+308", *DUR)),
    C("extract-duration-29-nines", f"extract --out out --duration {NINES}", ("1e+29", *DUR)),
    C("extract-duration-300", "extract --out out --duration 300", ("300", *DUR)),
    C("render-plan-duration-1e308", "render --plan --out v.mp4 --duration 1e308", ("1e+308", *DUR)),
    C("render-plan-duration-29-nines", f"render --plan --out v.mp4 --duration {NINES}", ("1e+29", *DUR)),
    C("render-plan-duration-300", "render --plan --out v.mp4 --duration 300", ("300", *DUR)),
    C("render-plan-speed-1e-308", "render --plan --out v.mp4 --speed 1e-308", ("frames", "20000")),
    C("learn-size-1e308", f"{LEARN} --size 1e308x1e308", ("1e+308", "MAX_SIZE_MM", "1000 mm")),
    C("learn-size-1e308-wide", f"{LEARN} --size 1e308x10", ("1e+308", "MAX_SIZE_MM")),
    C("learn-size-2000", f"{LEARN} --size 2000x100", ("2000", "MAX_SIZE_MM")),
    C("extract-size-1e308", "extract --out out --size 1e308x1e308", ("1e+308", "MAX_SIZE_MM")),
    C(
        "analyze-teach-size-1e308",
        "analyze lasa:Sshape:0 --out out --teach a --size 1e308x1e308",
        ("1e+308", "MAX_SIZE_MM"),
    ),
    C("set-duration-1e308", f"{LEARN} --set teaching.duration_s=1e308", ("1e+308", *DUR)),
    C("set-size-1e308", [*LEARN.split(), "--set", "teaching.size_mm=[1e308, 1e308]"], ("1e+308", "MAX_SIZE_MM")),
    C("set-sample-dt-1e-300", f"{LEARN} --set teaching.sample_dt_s=1e-300", ("samples", "MAX_TEACHING_SAMPLES")),
    C("set-sample-dt-1e308", f"{LEARN} --set teaching.sample_dt_s=1e308", ("1e+308", *DUR)),
    C(
        "set-sample-dt-duration",
        f"{LEARN} --set teaching.sample_dt_s=0.002 --duration 10",
        ("5001", "MAX_TEACHING_SAMPLES", "3000"),
    ),
    C("learn-trials-huge", f"{LEARN} --trials 99999999999", ("99999999999", "MAX_TRIALS", "100000")),
    C("set-trials-30-digits", f"{LEARN} --set trials={'9' * 30}", ("30 digits", "MAX_TRIALS")),
    C("learn-workers-huge", f"{LEARN} --workers 100000", ("100000", "MAX_PROCESSES", "256")),
    C(
        "sweep-jobs-huge",
        "sweep spec.toml --out sw --jobs 100000 --quiet",
        ("100000", "MAX_PROCESSES"),
        setup=_s_config(SPEC, "spec.toml"),
    ),
    C("suite-jobs-huge", "suite a --seeds 0 --out su --quiet --jobs 100000", ("100000", "MAX_PROCESSES")),
    C("check-1001-points", ["check", "--out", "out", "--points", *_points(1001)], ("1001", "MAX_PLAN_POINTS")),
    C(
        "render-plan-1001-points",
        ["render", "--plan", "--out", "v.mp4", "--points", *_points(1001)],
        ("1001", "MAX_PLAN_POINTS"),
    ),
    C("extract-max-via-huge", "extract --out out --max-via 100000", ("100000", "MAX_EXTRACT_VIA", "200")),
    C("set-window-huge", f"{LEARN} --set window=1000000000", ("1000000000", "MAX_TRIALS")),
    C("set-stage-max-trials-huge", f"{LEARN} --set stages.0.max_trials=1000000000", ("1000000000", "MAX_TRIALS")),
    C(
        "set-stage-per-samples-huge",
        f"{LEARN} --set stages.0.per_samples=1000000000",
        ("1000000000", "MAX_STAGE_COUNT"),
    ),
    C("set-agent-reach-huge", f"{LEARN} --set agent.reach=1000000000", ("1000000000", "MAX_TEACHING_SAMPLES")),
    C("learn-seed-5000-digits", f"{LEARN} --seed {'9' * 5000}", ("invalid int value",)),
    # Deep or huge TOML: --set values, configuration files, sweep specs.
    C(
        "set-50000-nested-list",
        ["config", "--set", "agent.gamma=" + "[" * DEEP + "]" * DEEP],
        ("--set agent.gamma", "MAX_NESTING_DEPTH", "32 levels"),
    ),
    C(
        "set-50000-nested-table",
        ["config", "--set", "agent.gamma=" + "{a=" * DEEP + "1" + "}" * DEEP],
        ("--set agent.gamma", "MAX_NESTING_DEPTH"),
    ),
    C(
        "set-33-nested-list",
        ["config", "--set", "agent.gamma=" + "[" * 33 + "]" * 33],
        ("--set agent.gamma", "MAX_NESTING_DEPTH"),
    ),
    C("set-5000-digits", ["config", "--set", "seed=" + "1" * 5000], ("--set seed", "MAX_INTEGER_DIGITS", "40 digits")),
    C("set-41-digits", ["config", "--set", "seed=" + "1" * 41], ("41 digits", "MAX_INTEGER_DIGITS")),
    C(
        "set-5-mb-value",
        ["config", "--set", "teaching.source=" + "a" * 5_000_000],
        ("5000000 bytes", "MAX_CONFIG_BYTES"),
    ),
    C(
        "set-5000-char-string",
        ["config", "--set", 'teaching.source="' + "a" * 5000 + '"'],
        ("5000", "MAX_STRING_CHARS", "4096"),
    ),
    C("set-long-letter", ["config", "--set", "teaching.source=" + "a" * 41], ("41", "MAX_LETTER_CHARS", "40")),
    C(
        "config-deep-list",
        f"{LEARN} --config run.toml",
        ("run.toml", "MAX_NESTING_DEPTH"),
        setup=_s_config("seed = " + "[" * DEEP + "]" * DEEP),
    ),
    C(
        "config-deep-tables",
        f"{LEARN} --config run.toml",
        ("run.toml", "MAX_NESTING_DEPTH"),
        setup=_s_config("".join(f"[{'.'.join(['t'] * i)}]\n" for i in range(1, 60))),
    ),
    C(
        "config-900-nested",
        f"{LEARN} --config run.toml",
        ("run.toml", "MAX_NESTING_DEPTH"),
        setup=_s_config("seed = " + "[" * 900 + "]" * 900),
    ),
    C(
        "config-5000-digits",
        f"{LEARN} --config run.toml",
        ("run.toml", "MAX_INTEGER_DIGITS"),
        setup=_s_config("seed = " + "7" * 5000),
    ),
    C(
        "config-5-mb-string",
        f"{LEARN} --config run.toml",
        ("run.toml", "MAX_CONFIG_BYTES"),
        setup=_s_config('[teaching]\nsource = "' + "a" * 5_000_000 + '"\n'),
    ),
    C(
        "config-long-string",
        f"{LEARN} --config run.toml",
        ("teaching.source", "MAX_STRING_CHARS"),
        setup=_s_config('[teaching]\nsource = "' + "b" * 10_000 + '"\n'),
    ),
    C(
        "config-not-utf8",
        f"{LEARN} --config run.toml",
        ("run.toml", "UTF-8"),
        setup=_s_bytes("run.toml", b"seed = 1\n# \xff\xfe\n"),
    ),
    C(
        "suite-config-deep",
        "suite a --seeds 0 --out su --quiet --config run.toml",
        ("run.toml", "MAX_NESTING_DEPTH"),
        setup=_s_config("seed = " + "[" * DEEP + "]" * DEEP),
    ),
    C(
        "sweep-spec-deep",
        "sweep spec.toml --out sw --quiet",
        ("spec.toml", "MAX_NESTING_DEPTH"),
        setup=_s_config("[axes]\nseed = " + "[" * DEEP + "]" * DEEP, "spec.toml"),
    ),
    C(
        "sweep-spec-5000-digits",
        "sweep spec.toml --out sw --quiet",
        ("spec.toml", "MAX_INTEGER_DIGITS"),
        setup=_s_config("[axes]\nseed = [" + "3" * 5000 + "]\n", "spec.toml"),
    ),
    C(
        "sweep-spec-5-mb",
        "sweep spec.toml --out sw --quiet",
        ("spec.toml", "MAX_CONFIG_BYTES"),
        setup=_s_config('[base.teaching]\nsource = "' + "a" * 5_000_000 + '"\n', "spec.toml"),
    ),
    C(
        "sweep-spec-deep-tables",
        "sweep spec.toml --out sw --quiet",
        ("spec.toml", "MAX_NESTING_DEPTH"),
        setup=_s_config("".join(f"[axes.{'.'.join(['t'] * i)}]\n" for i in range(1, 60)), "spec.toml"),
    ),
    # Deep or huge JSON in run folders: trials.jsonl lines read by render and --resume, the checkpoint's header.
    C(
        "render-line-deep",
        "render run --out v.mp4",
        ("trials.jsonl line 2", "MAX_NESTING_DEPTH"),
        setup=_s_line("[" * DEEP + "]" * DEEP),
    ),
    C(
        "render-line-5000-digits",
        "render run --out v.mp4",
        ("trials.jsonl line 2", "MAX_INTEGER_DIGITS"),
        setup=_s_line('{"trial": ' + "2" * 5000 + "}"),
    ),
    C(
        "render-line-garbage",
        "render run --out v.mp4",
        ("trials.jsonl line 2", "not valid JSON"),
        setup=_s_line("{garbage"),
    ),
    C(
        "render-line-2-mb",
        "render run --out v.mp4",
        ("trials.jsonl line 2", "MAX_RECORD_LINE_BYTES"),
        setup=_s_line('{"trial": 2, "pad": "' + "x" * 2_000_000 + '"}'),
    ),
    C("render-line-list", "render run --out v.mp4", ("trials.jsonl line 2", "JSON object"), setup=_s_line("[1, 2]")),
    C(
        "resume-line-deep",
        f"{LEARN} --resume --trials 3",
        ("trials.jsonl line 2", "MAX_NESTING_DEPTH"),
        setup=_s_line("[" * DEEP + "]" * DEEP),
    ),
    C(
        "resume-line-5000-digits",
        f"{LEARN} --resume --trials 3",
        ("trials.jsonl line 2", "MAX_INTEGER_DIGITS"),
        setup=_s_line('{"trial": ' + "2" * 5000 + "}"),
    ),
    C(
        "resume-line-garbage",
        f"{LEARN} --resume --trials 3",
        ("trials.jsonl line 2", "not valid JSON"),
        setup=_s_line("{garbage"),
    ),
    C(
        "resume-line-2-mb",
        f"{LEARN} --resume --trials 3",
        ("trials.jsonl line 2", "MAX_RECORD_LINE_BYTES"),
        setup=_s_line('{"pad": "' + "x" * 2_000_000 + '"}'),
    ),
    C(
        "resume-header-deep",
        f"{LEARN} --resume --trials 3",
        ("checkpoint.npz", "MAX_NESTING_DEPTH"),
        setup=_s_checkpoint(lambda a: a.update(header=np.array("[" * DEEP + "]" * DEEP))),
    ),
    C(
        "resume-header-5000-digits",
        f"{LEARN} --resume --trials 3",
        ("checkpoint.npz", "MAX_INTEGER_DIGITS"),
        setup=_s_checkpoint(lambda a: a.update(header=np.array('{"format": ' + "1" * 5000 + "}"))),
    ),
    C(
        "resume-config-deep",
        f"{LEARN} --resume --trials 3",
        ("config.toml", "MAX_NESTING_DEPTH"),
        setup=_s_run_config("seed = " + "[" * DEEP + "]" * DEEP),
    ),
    C(
        "render-config-deep",
        "render run --out v.mp4",
        ("config.toml", "MAX_NESTING_DEPTH"),
        setup=_s_run_config("seed = " + "[" * DEEP + "]" * DEEP),
    ),
    # Learning rates that overflow, and checkpoints of non-finite weights.
    C("eta-actor-1e308", f"{LEARN} --set agent.eta_actor=1e308", ("1e+308", "MAX_LEARNING_RATE", "100")),
    C("eta-actor-101", f"{LEARN} --set agent.eta_actor=101", ("101", "MAX_LEARNING_RATE")),
    C("eta-preference-1e308", f"{LEARN} --set agent.eta_preference=1e308", ("1e+308", "MAX_LEARNING_RATE")),
    C("eta-critic-2", f"{LEARN} --set agent.eta_critic=2", ("eta_critic", "MAX_AVERAGING_RATE")),
    C("baseline-rate-5", f"{LEARN} --set agent.baseline_rate=5", ("baseline_rate", "MAX_AVERAGING_RATE")),
    C("initial-weight-1e308", f"{LEARN} --set agent.initial_weight=1e308", ("1e+308", "MAX_AGENT_GAIN")),
    C("suppression-gain-1e308", f"{LEARN} --set agent.G=1e308", ("1e+308", "MAX_AGENT_GAIN")),
    C("prob-floor-2", f"{LEARN} --set agent.prob_floor=2", ("prob_floor", "at most 1")),
    C("explore-fraction-2", f"{LEARN} --set agent.explore_fraction=2", ("explore_fraction", "at most 1")),
    C("eta-actor-inf", f"{LEARN} --set agent.eta_actor=inf", ("eta_actor", "finite")),
    C(
        "checkpoint-nan-actors",
        f"{LEARN} --resume --trials 3",
        ("checkpoint.npz", "actors", "NaN or inf"),
        setup=_s_checkpoint(lambda a: a.update({"agent.actors": a["agent.actors"] * np.nan})),
    ),
    C(
        "checkpoint-inf-critic",
        f"{LEARN} --resume --trials 3",
        ("checkpoint.npz", "critic", "NaN or inf"),
        setup=_s_checkpoint(lambda a: a.update({"agent.critic": a["agent.critic"] + np.inf})),
    ),
    C(
        "checkpoint-member-1e11",
        f"{LEARN} --resume --trials 3",
        ("checkpoint.npz", "MAX_CHECKPOINT_NUMBERS"),
        setup=_s_checkpoint_member_claiming,
    ),
    # Damaged sweep folders and summaries.
    C("report-sweep-json-garbage", "report sweep", ("sweep.json", "not valid JSON"), setup=_s_resolved("{garbage")),
    C("report-sweep-json-list", "report sweep", ("sweep.json", "damaged"), setup=_s_resolved("[]")),
    C("report-sweep-json-empty", "report sweep", ("sweep.json", "damaged"), setup=_s_resolved("{}")),
    C(
        "report-sweep-json-runs-text",
        "report sweep",
        ("sweep.json", "damaged"),
        setup=_s_resolved('{"format": 1, "runs": "x"}'),
    ),
    C(
        "report-sweep-json-format-2",
        "report sweep",
        ("sweep.json", "format 2"),
        setup=_s_resolved('{"format": 2, "runs": []}'),
    ),
    C(
        "report-sweep-json-name-number",
        "report sweep",
        ("sweep.json", "runs.0.name"),
        setup=_s_resolved('{"format": 1, "runs": [{"name": 3, "varied": {}, "config": {}}]}'),
    ),
    C(
        "report-sweep-json-bad-config",
        "report sweep",
        ("sweep.json", "runs.0.config", "seed"),
        setup=_s_resolved('{"format": 1, "runs": [{"name": "r", "varied": {}, "config": {"seed": -1}}]}'),
    ),
    C(
        "report-sweep-json-deep",
        "report sweep",
        ("sweep.json", "MAX_NESTING_DEPTH"),
        setup=_s_resolved("[" * DEEP + "]" * DEEP),
    ),
    C(
        "report-sweep-json-5000-digits",
        "report sweep",
        ("sweep.json", "MAX_INTEGER_DIGITS"),
        setup=_s_resolved('{"format": ' + "1" * 5000 + "}"),
    ),
    C(
        "sweep-rerun-sweep-json-garbage",
        "sweep sweep --quiet",
        ("sweep.json", "not valid JSON"),
        setup=_s_resolved("{garbage"),
    ),
    C("report-summary-empty", "report sweep", ("summary.json", "converged"), setup=_s_sweep("{}")),
    C("report-summary-list", "report sweep", ("summary.json", "object"), setup=_s_sweep("[]")),
    C("report-summary-garbage", "report sweep", ("summary.json", "not valid JSON"), setup=_s_sweep("{garb")),
    C(
        "report-summary-deep",
        "report sweep",
        ("summary.json", "MAX_NESTING_DEPTH"),
        setup=_s_sweep("[" * DEEP + "]" * DEEP),
    ),
    C(
        "report-summary-error-text",
        "report sweep",
        ("summary.json", "final.mean_error_mm"),
        setup=_s_summary_field(("final", "mean_error_mm"), "x"),
    ),
    C(
        "report-summary-trials-bool",
        "report sweep",
        ("summary.json", "trials"),
        setup=_s_summary_field(("trials",), True),
    ),
    C(
        "report-summary-stage-key",
        "report sweep",
        ("summary.json", "stage_first_trial"),
        setup=_s_summary_field(("stage_first_trial", "one"), 1),
    ),
    C(
        "report-summary-criteria-missing",
        "report sweep",
        ("summary.json", "criteria"),
        setup=_s_summary_field(("criteria",), {}),
    ),
    C("sweep-rerun-summary-empty", "sweep sweep --quiet --jobs 1", ("summary.json", "converged"), setup=_s_sweep("{}")),
    # Damaged trial records handed to render.
    C(
        "render-index-out-of-range",
        "render run --out v.mp4",
        ("line 2", "index 500", "129"),
        setup=_s_record(primitives=[[0, 500]]),
    ),
    C("render-index-negative", "render run --out v.mp4", ("line 2", "[-5, 3]"), setup=_s_record(primitives=[[-5, 3]])),
    C("render-index-decreasing", "render run --out v.mp4", ("line 2", "[9, 3]"), setup=_s_record(primitives=[[9, 3]])),
    C("render-index-alone", "render run --out v.mp4", ("line 2", "[7]"), setup=_s_record(primitives=[[7]])),
    C("render-unknown-stage", "render run --out v.mp4", ("line 2", "stage is 9", "1 to 5"), setup=_s_record(stage=9)),
    C("render-stage-0", "render run --out v.mp4", ("line 2", "stage is 0"), setup=_s_record(stage=0)),
    C(
        "render-no-primitives",
        "render run --out v.mp4",
        ("line 2", "primitives is empty"),
        setup=_s_record(primitives=[]),
    ),
    C(
        "render-100000-primitives",
        "render run --out v.mp4",
        ("line 2", "100000", "MAX_PRIMITIVES_PER_RECORD"),
        setup=_s_long_record(100_000),
        seconds=WORK_S,
    ),  # a 1 MB line is parsed before its count is refused
    C(
        "render-primitive-text",
        "render run --out v.mp4",
        ("line 2", "wrong type"),
        setup=_s_record(primitives=[["0", "9"]]),
    ),
    C(
        "render-montage-unknown-stage",
        "render run --montage --out v.mp4",
        ("line 2", "stage is 7"),
        setup=_s_record(stage=7),
    ),
    # Arrays too big to allocate: refused from the NPY header or the sample count, before numpy allocates.
    C(
        "analyze-npy-1e11-rows",
        "analyze rec.npy --out out",
        ("rec.npy", "100000000000", "MAX_RECORDING_ROWS"),
        setup=_s_npy_claiming((10**11, 3)),
    ),
    C(
        "learn-npy-1e11-rows",
        f"{LEARN} --letter rec.npy",
        ("rec.npy", "100000000000", "MAX_RECORDING_ROWS"),
        setup=_s_npy_claiming((10**11, 3)),
    ),
    C(
        "extract-npy-1e11-rows",
        "extract --out out --letter rec.npy",
        ("rec.npy", "MAX_RECORDING_ROWS"),
        setup=_s_npy_claiming((10**11, 3)),
    ),
    C(
        "analyze-npy-short-data",
        "analyze rec.npy --out out",
        ("rec.npy", "24000 bytes", "48 bytes"),
        setup=_s_npy_claiming((1000, 3)),
    ),
    C(
        "analyze-npy-bad-magic",
        "analyze rec.npy --out out",
        ("rec.npy", "not a numeric .npy"),
        setup=_s_bytes("rec.npy", b"\x93NUMPX" + b"\0" * 100),
    ),
    C(
        "learn-npy-spanning-1e5-s",
        f"{LEARN} --letter long.npy --size native",
        ("long.npy", "100000 s", *DUR, "100000 s apart: are the time stamps in milliseconds?"),
        setup=_s_two_rows(1e5, ".npy"),
    ),
    C(
        "learn-csv-spanning-1e5-s",
        f"{LEARN} --letter long.csv",
        ("long.csv", *DUR, "milliseconds"),
        setup=_s_two_rows(1e5, ".csv"),
    ),
    C(
        "extract-csv-spanning-1e5-s",
        "extract --out out --letter long.csv",
        ("long.csv", *DUR, "milliseconds"),
        setup=_s_two_rows(1e5, ".csv"),
    ),
    C("learn-recording-duration-1e5", f"{LEARN} --letter rec.csv --duration 100000", ("100000", *DUR), setup=_s_csv()),
    C(
        "analyze-csv-65-mib",
        "analyze big.csv --out out",
        ("big.csv", "MAX_RECORDING_BYTES"),
        setup=_s_sparse("big.csv", 65 << 20),
    ),
    C(
        "analyze-npy-65-mib",
        "analyze big.npy --out out",
        ("big.npy", "MAX_RECORDING_BYTES"),
        setup=_s_sparse("big.npy", 65 << 20),
    ),
    C(
        "learn-stage-tables-too-big",
        f"{LEARN} --set stages.0.cap=3000 --set stages.0.per_samples=1",
        ("stages.0", "MAX_AGENT_NUMBERS"),
    ),
]

SILENT_CASES = [
    # A path-like source is a file, never handwriting.
    C("learn-letter-rec-txt", f"{LEARN} --letter rec.txt", ("'rec.txt'", "file path", ".csv or .npy")),
    C("extract-letter-rec-txt", "extract --out out --letter rec.txt", ("'rec.txt'", "file path")),
    C(
        "learn-letter-existing-txt",
        f"{LEARN} --letter rec.txt",
        ("'rec.txt'", "file path"),
        setup=_s_config("0,0,0\n", "rec.txt"),
    ),
    C("learn-letter-folder-path", f"{LEARN} --letter data/run", ("'data/run'", "file path")),
    C("learn-letter-dot-slash", f"{LEARN} --letter ./a", ("'./a'", "file path")),
    C("learn-letter-backslash", [*LEARN.split(), "--letter", "C:\\rec"], ("file path",)),
    C("learn-letter-json", f"{LEARN} --letter points.json", ("'points.json'", "file path")),
    C("analyze-teach-rec-txt", "analyze lasa:Sshape:0 --out out --teach rec.txt", ("'rec.txt'", "file path")),
    C("learn-letter-missing-csv", f"{LEARN} --letter missing.csv", ("missing.csv", "not found")),
    C("learn-letter-5-mb", [*LEARN.split(), "--letter", "a" * 5_000_000], ("5000000", "MAX_STRING_CHARS")),
    C("learn-letter-41-chars", [*LEARN.split(), "--letter", "a" * 41], ("41", "MAX_LETTER_CHARS", "40")),
    # A LASA prefix in any case means LASA.
    C(
        "extract-upper-lasa",
        "extract --out out --max-via 0 --letter LASA:Sshape",
        ("extraction.json",),
        rc=0,
        seconds=WORK_S,
        mb=WORK_MB,
        after=_taught("lasa:Sshape:0"),
    ),
    C("config-mixed-lasa-demo", "config --set teaching.source=LaSa:Sshape:1", ('source = "lasa:Sshape:1"',), rc=0),
    C(
        "extract-lower-shape",
        "extract --out out --max-via 0 --letter lasa:sshape",
        ("extraction.json",),
        rc=0,
        seconds=WORK_S,
        mb=WORK_MB,
        after=_taught("lasa:Sshape:0"),
    ),
    C("analyze-upper-lasa", "analyze LASA:Nothing:0 --out out", ("unknown LASA shape 'Nothing'",)),
    C("extract-unknown-lasa-shape", "extract --out out --letter LASA:Nothing", ("'Nothing'", "Sshape")),
    # A too-short duration is refused, naming the shortest allowed, for letters as for recordings.
    C("learn-duration-1e-9", f"{LEARN} --duration 1e-9", ("1e-09", "MIN_TEACHING_SAMPLES", "0.04 s")),
    C("extract-duration-1e-9", "extract --out out --duration 1e-9", ("1e-09", "MIN_TEACHING_SAMPLES")),
    C("extract-duration-0.03", "extract --out out --duration 0.03", ("0.03", "MIN_TEACHING_SAMPLES")),
    C(
        "extract-duration-0.05-t",
        "extract --out out --letter t --duration 0.05",
        ("0.05", "'t'", "shortest stroke", "MIN_TEACHING_SAMPLES"),
    ),
    C(
        "recording-duration-1e-9",
        f"{LEARN} --letter rec.csv --duration 1e-9",
        ("1e-09", "MIN_TEACHING_SAMPLES"),
        setup=_s_csv(),
    ),
    C("set-duration-1e-9", f"{LEARN} --set teaching.duration_s=1e-9", ("1e-09", "MIN_TEACHING_SAMPLES")),
    # A cut-off must lie in [MIN_CUTOFF_HZ, Nyquist).
    C("analyze-cutoff-1e-308", "analyze lasa:Sshape:0 --out out --cutoff 1e-308", ("1e-308", "MIN_CUTOFF_HZ")),
    C("analyze-cutoff-0.1", "analyze lasa:Sshape:0 --out out --cutoff 0.1", ("0.1", "MIN_CUTOFF_HZ", "0.5 Hz")),
    C(
        "analyze-cutoff-1e308",
        "analyze rec.csv --out out --cutoff 1e308",
        ("1e+308", "Nyquist", "125 Hz"),
        setup=_s_csv(),
    ),
    C("analyze-cutoff-200", "analyze rec.csv --out out --cutoff 200", ("200", "Nyquist"), setup=_s_csv()),
    # One sweep field in two spellings is refused, whichever comes first.
    C(
        "sweep-axis-twice-quoted-first",
        "sweep spec.toml --out sw --quiet",
        ("'agent.gamma'", "twice"),
        setup=_s_config('[axes]\n"agent.gamma" = [0.1, 0.2]\nagent = {gamma = [0.3]}\n', "spec.toml"),
    ),
    C(
        "sweep-axis-twice-table-first",
        "sweep spec.toml --out sw --quiet",
        ("'agent.gamma'", "twice"),
        setup=_s_config('[axes]\nagent = {gamma = [0.3]}\n"agent.gamma" = [0.1, 0.2]\n', "spec.toml"),
    ),
    C(
        "sweep-axis-twice-subtable",
        "sweep spec.toml --out sw --quiet",
        ("'agent.gamma'", "twice"),
        setup=_s_config('[axes]\n"agent.gamma" = [0.1]\n[axes.agent]\ngamma = [0.3]\n', "spec.toml"),
    ),
    C(
        "sweep-axis-twice-stage",
        "sweep spec.toml --out sw --quiet",
        ("'stages.0.cap'", "twice"),
        setup=_s_config('[axes]\n"stages.0.cap" = [10]\nstages = {0 = {cap = [20]}}\n', "spec.toml"),
    ),
    C(
        "sweep-base-twice",
        "sweep spec.toml --out sw --quiet",
        ("'agent.gamma'", "twice"),
        setup=_s_config('[base]\n"agent.gamma" = 0.1\nagent = {gamma = 0.3}\n', "spec.toml"),
    ),
    C(
        "sweep-run-twice",
        "sweep spec.toml --out sw --quiet",
        ("'agent.gamma'", "twice"),
        setup=_s_config('[[runs]]\n"agent.gamma" = 0.1\nagent = {gamma = 0.3}\n', "spec.toml"),
    ),
    # A suite source or seed given twice is refused, not run once and reported twice.
    C("suite-source-twice", "suite a a --out su --quiet", ("'a'", "twice")),
    C("suite-seed-twice", "suite a --seeds 0 0 --out su --quiet", ("seed 0", "twice")),
    C(
        "suite-lasa-two-spellings",
        "suite lasa:Sshape LASA:Sshape:0 --out su --quiet",
        ("'lasa:Sshape'", "'LASA:Sshape:0'", "twice"),
    ),
    C(
        "suite-every-run-failed",  # a recording too short to learn fails in each run, not before
        "suite short.csv --seeds 0 1 --jobs 1 --out su --quiet",
        ("failed", "short.csv", "under the 3 samples (MIN_TEACHING_SAMPLES)"),
        rc=1,
        setup=_s_config("t,x,y\n0,0,0\n0.02,0.001,0\n", "short.csv"),
        seconds=WORK_S,
        mb=WORK_MB,
    ),
    C("suite-model-missing", "suite a --seeds 0 --out su --quiet --set model=nowhere.xml", ("nowhere.xml",)),
    C(
        "suite-no-seed-over-limit",
        ["suite", "a", "--out", "su", "--quiet", "--seeds", *map(str, range(10_001))],
        ("10001", "MAX_SWEEP_RUNS"),
    ),
    # Only a first CSV line of column names is a header; a typo in a data row is an error naming it.
    C(
        "csv-typo-in-first-row",
        "analyze rec.csv --out out",
        ("rec.csv", "line 1, column 2"),
        setup=_s_csv(first="0.0,0.1x,0.4"),
    ),
    C(
        "csv-empty-cell-in-first-row",
        "analyze rec.csv --out out",
        ("rec.csv", "line 1, column 2"),
        setup=_s_csv(first="0.0,,0.4"),
    ),
    C(
        "csv-words-in-first-row",
        "analyze rec.csv --out out",
        ("rec.csv", "line 1, column 3"),
        setup=_s_csv(first="1e-3,0.1,abc"),
    ),
    C(
        "csv-digit-led-first-row",
        "analyze rec.csv --out out",
        ("rec.csv", "line 1, column 1"),
        setup=_s_csv(first="0.1x,0.2y,0.4z"),
    ),
    C(
        "csv-header-names",
        "analyze rec.csv --out out",
        ("rec.csv", "speed minima"),
        rc=0,
        setup=_s_csv(header="t,x,y"),
        seconds=WORK_S,
        mb=WORK_MB,
    ),
    C(
        "csv-header-with-units",
        "analyze rec.csv --out out",
        ("rec.csv", "speed minima"),
        rc=0,
        setup=_s_csv(header="time [s],x [m],y [m]"),
        seconds=WORK_S,
        mb=WORK_MB,
    ),
    C(
        "learn-csv-typo-first-row",
        f"{LEARN} --letter rec.csv",
        ("rec.csv", "line 1, column 2"),
        setup=_s_csv(first="0.0,0.1x,0.4"),
    ),
]

MEMORY_CASES = [
    # The cases that took gigabytes or hung: in a child process, its address space bounded.
    C("child-learn-duration-300", f"{LEARN} --duration 300", ("300", *DUR), child=True),
    C("child-learn-duration-1e6", f"{LEARN} --duration 1e6", ("1e+06", *DUR), child=True),
    C(
        "child-learn-slots-1e9",
        f"{LEARN} --set stages.0.slots=1000000000",
        ("1000000000", "MAX_STAGE_COUNT"),
        child=True,
    ),
    C("child-learn-cap-1e9", f"{LEARN} --set stages.0.cap=1000000000", ("1000000000", "MAX_STAGE_COUNT"), child=True),
    C("child-check-duration-3000", "check --out out --duration 3000", ("3000", *DUR), child=True),
    C(
        "child-render-200000-primitives",
        "render run --out v.mp4",
        ("line 2", "MAX_RECORD_LINE_BYTES"),
        setup=_s_long_record(200_000),
        child=True,
    ),
    C(
        "child-config-5-mb-teaching-string",
        f"{LEARN} --config run.toml",
        ("run.toml", "MAX_CONFIG_BYTES"),
        setup=_s_config('[teaching]\nsource = "' + "a" * 5_000_000 + '"\n'),
        child=True,
    ),
    C(
        "child-sweep-1000-by-1000",
        "sweep spec.toml --out sw --quiet",
        ("1000 x 1000", "MAX_SWEEP_RUNS", "10000"),
        setup=_s_config(
            f'[axes]\nseed = {list(range(1000))}\n"agent.gamma" = {[i / 1000 for i in range(1000)]}\n', "spec.toml"
        ),
        child=True,
    ),
    C(
        "runs-list-over-limit",
        "sweep spec.toml --out sw --quiet",
        ("10001", "MAX_SWEEP_RUNS"),
        setup=_s_config("".join(f"[[runs]]\nseed = {i}\n" for i in range(10_001)), "spec.toml"),
    ),
    # More that used to grow with the input, bounded in this process.
    C(
        "recording-100-s",
        f"{LEARN} --letter slow.csv --set teaching.sample_dt_s=0.04",
        ("slow.csv", "100 s", *DUR),
        setup=_s_two_rows(100.0, ".csv", "slow"),
    ),
    C("letter-sample-dt-tiny", f"{LEARN} --set teaching.sample_dt_s=0.00002", ("'a'", "MAX_TEACHING_SAMPLES")),
    C("learn-trials-over-limit", f"{LEARN} --trials 100001", ("100001", "MAX_TRIALS")),
    C("set-stage-slots-3001", f"{LEARN} --set stages.2.slots=3001", ("3001", "MAX_STAGE_COUNT")),
    C("set-stage-cap-3001", f"{LEARN} --set stages.0.cap=3001", ("3001", "MAX_STAGE_COUNT")),
    C(
        "stage-slots-too-big-for-tables",
        f"{LEARN} --set stages.0.slots=3000 --set stages.0.cap=3000",
        ("stages.0", "MAX_AGENT_NUMBERS"),
    ),
    C(
        "sweep-product-over-limit",
        "sweep spec.toml --out sw --quiet",
        ("101 x 100", "MAX_SWEEP_RUNS"),
        setup=_s_config(
            f'[axes]\nseed = {list(range(101))}\n"agent.gamma" = {[i / 100 for i in range(100)]}\n', "spec.toml"
        ),
    ),
]

CASES = TRACEBACK_CASES + SILENT_CASES + MEMORY_CASES


# -- running a case ---------------------------------------------------------------------------------
def _files(root: Path, skip: Path | None = None) -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file under ``root`` (caches, virtual environments and ``skip`` left out: CI's
    ``.venv`` in the checkout holds some 40,000 files, which every case would walk twice)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [
            d
            for d in dirnames
            if d not in (".git", "__pycache__", ".pytest_cache")
            and not os.path.lexists(os.path.join(dirpath, d, "pyvenv.cfg"))
            and (skip is None or Path(dirpath, d) != skip)
        ]
        for name in filenames:
            path = Path(dirpath, name)
            try:
                st = path.lstat()
            except FileNotFoundError:
                continue
            out[str(path)] = (st.st_size, st.st_mtime_ns)
    return out


def _in_process(args, capsys) -> tuple[int, str, float, float]:
    """(status, output, seconds, peak MB) of ``viapoint ARGS`` in this process."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        status = main(list(args))
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    finally:
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    captured = capsys.readouterr()
    return status, captured.out + captured.err, seconds, peak


#: Runs ``viapoint.cli`` and, at exit, writes the process's own peak RSS (``VmHWM``, of its memory after
#: exec): ``ru_maxrss`` of a forked child also counts the pages it shared with this test process before
#: exec, which is large once another test has imported torch.
CHILD_MAIN = """
import atexit, runpy, sys
path = sys.argv.pop(1)
def peak():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM:'):
            open(path, 'w').write(line.split()[1])
atexit.register(peak)
sys.argv[0] = 'viapoint'
runpy.run_module('viapoint.cli', run_name='__main__', alter_sys=True)
"""


def _child(args, cwd: Path) -> tuple[int, str, float, float]:
    """(status, output, seconds, peak RSS MB) of ``viapoint ARGS`` in a child process of bounded address space."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl", "VIAPOINT_PRIMITIVE_CACHE": "off"}
    log = cwd / ".child-output"
    peak_file = cwd / ".child-peak"

    def bound():
        resource.setrlimit(resource.RLIMIT_AS, (CHILD_AS_BYTES, CHILD_AS_BYTES))

    start = time.perf_counter()
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD_MAIN, str(peak_file), *args],
            cwd=cwd,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            preexec_fn=bound,
        )
        timer = threading.Timer(2 * CHILD_S, proc.kill)
        timer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)
    seconds = time.perf_counter() - start
    text = log.read_text(errors="replace")
    log.unlink()
    peak_mb = usage.ru_maxrss / 1024  # a killed child writes no peak of its own
    if peak_file.exists():
        peak_mb = int(peak_file.read_text() or 0) / 1024
        peak_file.unlink()
    return proc.returncode, text, seconds, peak_mb


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_probe(case: Case, finished_run, tmp_path, monkeypatch, capsys):
    here = tmp_path / "case"
    here.mkdir()
    if case.setup is not None:
        case.setup(finished_run, here)
    monkeypatch.chdir(here)
    outside = tmp_path.parent
    before = (_files(ROOT), _files(outside, skip=tmp_path))
    prepared = _files(here)
    if case.child:
        status, output, seconds, peak_mb = _child(case.args, here)
        seconds_bound, mb_bound = CHILD_S, CHILD_MB
    else:
        status, output, seconds, peak_mb = _in_process(case.args, capsys)
        seconds_bound, mb_bound = case.seconds, case.mb
    shown = output[-2000:]
    assert status == case.rc, shown
    assert "Traceback" not in output, shown
    for name in case.names:
        assert name in output, f"{name!r} not in: {shown}"
    assert (_files(ROOT), _files(outside, skip=tmp_path)) == before, "a file outside the case's folder changed"
    if status == 2:  # refused before the work: its own folder holds what it held (a resume's lock aside)
        after = _files(here)
        changed = sorted(
            p for p in set(after) | set(prepared) if after.get(p) != prepared.get(p) and Path(p).name != ".lock"
        )
        assert not changed, changed
    assert seconds <= seconds_bound, f"{seconds:.2f} s"
    assert peak_mb <= mb_bound, f"{peak_mb:.0f} MB"
    if case.after is not None:
        case.after(here)


# -- the agent itself refuses what it cannot learn from -------------------------------------------------
@pytest.mark.parametrize("kind", ["paper", "local_credit"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_an_agent_whose_weights_diverged_refuses_to_choose(kind, bad):
    from viapoint.learning.agent import AgentParams, make_agent
    from viapoint.learning.stages import DEFAULT_STAGES

    agent = make_agent(AgentParams(kind=kind))
    stage = DEFAULT_STAGES[0] if kind == "paper" else DEFAULT_STAGES[1]
    agent.begin_stage(stage, np.array([[0, 129]]), 130)
    if kind == "paper":
        agent.net.actors[0].weights[0, :] = bad
    else:
        agent.preference[0, 0, :] = bad
    with pytest.raises(LearningError, match="non-finite"), np.errstate(invalid="ignore"):
        agent.choose(np.random.default_rng(0))


def test_an_agent_state_of_nan_weights_is_refused_when_loaded():
    from viapoint.learning.agent import AgentParams, make_agent
    from viapoint.learning.stages import DEFAULT_STAGES

    agent = make_agent(AgentParams())
    agent.begin_stage(DEFAULT_STAGES[1], np.array([[0, 129]]), 130)
    state = agent.state()
    state["baseline"] = state["baseline"] + np.nan
    with pytest.raises(InvalidInput, match="baseline holds NaN or inf"):
        agent.load_state(state)
