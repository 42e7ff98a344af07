"""Run folders are data, have one writer, and survive kills: planted code, two processes, SIGKILL, torn files."""

import dataclasses
import fcntl
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from viapoint.cli import main
from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, TeachingConfig
from viapoint.experiments.runs import RunLock, learn

ROOT = Path(__file__).resolve().parents[1]
TRIALS = 4
CONFIG = RunConfig(seed=0, trials=TRIALS)
LEARN = ["learn", "--seed", "0", "--trials", str(TRIALS), "--quiet"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The folder of an uninterrupted run of CONFIG (no figures)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    learn(CONFIG, out, progress=False)
    return out


def _trials(out: Path) -> bytes:
    return (out / "trials.jsonl").read_bytes()


def _spawn(out: Path, *extra: str) -> subprocess.Popen:
    """``viapoint learn`` in its own process, running this checkout's code."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "viapoint.cli", *LEARN, "--out", str(out), *extra],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


# -- a run folder is data ----------------------------------------------------------------
class _Payload:
    """Unpickling this creates the file ``path``: had anything executed it, the file would exist."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _plant(out: Path, how: str, marker: Path) -> None:
    payload = pickle.dumps(_Payload(marker))
    if how == "pickle as checkpoint.npz":
        (out / "checkpoint.npz").write_bytes(payload)
    elif how == "object array in checkpoint.npz":
        with np.load(out / "checkpoint.npz", allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        np.savez(out / "checkpoint.npz", **arrays, evil=np.array([_Payload(marker)], dtype=object))
    elif how == "pickles beside an intact checkpoint":
        for name in ("checkpoint.pkl", "final.npz", "summary.json", "state.pkl"):
            (out / name).write_bytes(payload)


@pytest.mark.parametrize(
    "how", ["pickle as checkpoint.npz", "object array in checkpoint.npz", "pickles beside an intact checkpoint"]
)
def test_a_planted_pickle_is_never_executed_by_any_command(reference, tmp_path, capsys, how):
    marker = tmp_path / "payload-ran"
    pickle.loads(pickle.dumps(_Payload(marker))).close()  # the payload is live: loading it makes the file
    assert marker.exists()
    marker.unlink()
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    _plant(out, how, marker)
    intact = how == "pickles beside an intact checkpoint"

    code = main([*LEARN[:3], "--trials", str(TRIALS + 1), "--quiet", "--out", str(out), "--resume"])
    err = capsys.readouterr().err
    if intact:
        assert code == 0
        assert _trials(out).startswith(_trials(reference)) and len(_trials(out).splitlines()) == TRIALS + 1
    else:
        assert code == 2 and "checkpoint.npz is damaged or not a viapoint checkpoint" in err
    assert main(["render", str(out), "--size", "32x24", "--fps", "2", "--out", str(tmp_path / "v.gif")]) == 0
    for name in ("checkpoint.npz", "checkpoint.pkl", "final.npz"):
        if (out / name).exists():
            assert main(["analyze", str(out / name), "--out", str(tmp_path / "a")]) == 2
            assert (
                main(
                    [
                        "analyze",
                        str(reference / "trials.jsonl"),
                        "--teach",
                        str(out / name),
                        "--out",
                        str(tmp_path / "a"),
                    ]
                )
                == 2
            )
    assert not marker.exists()


def test_no_module_of_the_package_imports_pickle():
    import ast

    import viapoint

    offenders = []
    for path in Path(viapoint.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            offenders += [
                f"{path.name}: {n}" for n in names if n and n.split(".")[0] in ("pickle", "dill", "cloudpickle")
            ]
    assert offenders == []


# -- one writer per folder ----------------------------------------------------------------
def test_two_learn_processes_on_one_folder_one_fails_naming_the_other(reference, tmp_path):
    out = tmp_path / "run"
    procs = [_spawn(out), _spawn(out)]  # started together: their lock attempts overlap the other's run
    results = [(p, *p.communicate(timeout=300)) for p in procs]
    codes = sorted(p.returncode for p, _, _ in results)
    assert codes == [0, 2], [(p.returncode, e.decode()[-500:]) for p, _, e in results]
    ((winner, out_text, _),) = [r for r in results if r[0].returncode == 0]
    ((_, _, loser_err),) = [r for r in results if r[0].returncode == 2]
    assert f"is in use by another viapoint process (PID {winner.pid})" in loser_err.decode()
    assert "Traceback" not in loser_err.decode()
    assert _trials(out) == _trials(reference)
    assert json.loads((out / "summary.json").read_text())["trials"] == TRIALS


def test_a_held_lock_is_reported_with_its_pid_and_removed_when_released(reference, tmp_path):
    out = tmp_path / "run"
    with RunLock(out):
        assert (out / ".lock").read_text() == str(os.getpid())
        with pytest.raises(InvalidInput, match=rf"in use by another viapoint process \(PID {os.getpid()}\)"):
            learn(CONFIG, out, progress=False)
    assert not (out / ".lock").exists()
    learn(CONFIG, out, progress=False)
    assert _trials(out) == _trials(reference)
    assert not (out / ".lock").exists()  # a finished run leaves no lock behind


def test_a_lock_file_removed_between_its_opening_and_locking_is_not_held(tmp_path, monkeypatch):
    # As when the holder exits just after this process opened its file: the lock must be on the file there.
    out = tmp_path / "run"
    out.mkdir()
    real_flock, replaced = fcntl.flock, []

    def flock(f, op):
        if op & fcntl.LOCK_EX and not replaced:
            (out / ".lock").unlink()
            (out / ".lock").write_text("another")
            replaced.append(os.fstat(f.fileno()).st_ino)
        return real_flock(f, op)

    monkeypatch.setattr(fcntl, "flock", flock)
    with RunLock(out) as lock:
        assert lock._file is not None
        held = os.fstat(lock._file.fileno()).st_ino
        assert held != replaced[0]
        assert held == os.stat(out / ".lock").st_ino
        assert (out / ".lock").read_text() == str(os.getpid())
    assert not (out / ".lock").exists()


# -- kills ----------------------------------------------------------------------------
def _lines(out: Path) -> int:
    try:
        return (out / "trials.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


#: (moment, condition on (folder, seconds since the start), seconds to wait once it holds)
KILLS = [
    ("0.5 s after the start", lambda out, t: t >= 0.5, 0.0),
    ("as soon as the folder is locked", lambda out, t: (out / ".lock").exists(), 0.0),
    ("after trial 1", lambda out, t: _lines(out) >= 1, 0.0),
    ("after trial 3", lambda out, t: _lines(out) >= 3, 0.05),
    ("while the figures are written", lambda out, t: _lines(out) >= TRIALS, 0.4),
]


def test_a_killed_learn_always_resumes_to_the_uninterrupted_trials(reference, tmp_path, capsys):
    states = []
    for i, (moment, condition, wait) in enumerate(KILLS):
        out = tmp_path / f"run{i}"
        proc, start = _spawn(out), time.perf_counter()
        while not condition(out, time.perf_counter() - start):
            assert proc.poll() is None, f"{moment}: learn ended first: {proc.communicate()[1].decode()[-500:]}"
            time.sleep(0.001)
        time.sleep(wait)
        assert proc.poll() is None, f"{moment}: learn ended before the kill"
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
        states.append((moment, out.exists(), _lines(out), (out / "checkpoint.npz").exists()))
        if not out.exists():  # killed before it made the folder: there is nothing to resume
            with pytest.raises(InvalidInput, match="no run to resume"):
                learn(CONFIG, out, resume=True, progress=False)
            assert not out.exists()
            learn(CONFIG, out, progress=False)
        elif i == len(KILLS) - 1:  # the command line, figures and summary included
            assert main([*LEARN, "--out", str(out), "--resume"]) == 0
            assert json.loads((out / "summary.json").read_text())["trials"] == TRIALS
        else:
            learn(CONFIG, out, resume=True, progress=False)
        assert _trials(out) == _trials(reference), (moment, states[-1])
        assert not list(out.glob(".*.tmp")), moment
    # The kills did land at distinct stages: a folder without trials, and folders with some.
    assert any(exists and lines == 0 for _, exists, lines, _ in states), states
    assert any(lines >= 1 for _, _, lines, _ in states), states


@pytest.mark.parametrize(
    "left",
    [
        [".lock"],
        [".lock", "config.toml"],
        [".lock", "config.toml", "trials.jsonl", ".checkpoint.npz.0b1d2e3f.tmp"],
    ],
)
def test_a_folder_killed_before_its_first_checkpoint_restarts_from_trial_0(reference, tmp_path, caplog, left):
    out = tmp_path / "run"
    out.mkdir()
    for name in left:
        source = reference / name
        (out / name).write_bytes(source.read_bytes() if name == "config.toml" else b"")
    with caplog.at_level("WARNING", logger="viapoint.runs"):
        learn(CONFIG, out, resume=True, progress=False)
    assert "holds no checkpoint yet" in caplog.text
    assert _trials(out) == _trials(reference)
    assert not (out / ".checkpoint.npz.0b1d2e3f.tmp").exists()


def test_only_the_temporary_files_of_killed_writes_count_as_stale_not_a_users_own(tmp_path):
    from viapoint.experiments.runs import remove_stale_temporaries

    killed = [".config.toml.543a1399.tmp", ".video.partial.k1ll_3d9.mp4"]
    mine = [".notes.tmp", ".draft.partial", ".config.toml.xyz.tmp", "video.partial.abcdefgh.mp4"]
    for name in killed + mine:
        (tmp_path / name).write_text("x")
    assert sorted(p.name for p in remove_stale_temporaries(tmp_path)) == sorted(killed)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(mine)
    with pytest.raises(InvalidInput, match="holds no run but 4 other entries"):  # nor a new run
        learn(CONFIG, tmp_path, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(mine)


def test_resume_of_a_folder_without_a_run_leaves_it_untouched(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInput, match="no run to resume"):
        learn(CONFIG, tmp_path, resume=True, progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_a_run_that_fails_before_it_starts_leaves_no_folder_behind(tmp_path):
    # A valid configuration whose text does not fit its box: refused when the run places it.
    bad = dataclasses.replace(CONFIG, teaching=dataclasses.replace(CONFIG.teaching, source="minimum", size_mm=[20, 5]))
    with pytest.raises(InvalidInput, match="too small for 'minimum'"):
        learn(bad, tmp_path / "new", progress=False)
    assert not (tmp_path / "new").exists()
    (tmp_path / "mine").mkdir()  # a folder that was there before is left, lock file aside
    with pytest.raises(InvalidInput, match="too small for 'minimum'"):
        learn(bad, tmp_path / "mine", progress=False)
    assert (tmp_path / "mine").is_dir()


# -- damaged files -----------------------------------------------------------------------
def _npy_bytes(array: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _damage_header(out: Path, **changes) -> None:
    with np.load(out / "checkpoint.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(str(arrays["header"]))
    header["learner"].update(changes)
    arrays["header"] = np.array(json.dumps(header))
    np.savez(out / "checkpoint.npz", **arrays)


@pytest.mark.parametrize(
    "damage, message",
    [
        (
            lambda out: (out / "checkpoint.npz").write_bytes((out / "checkpoint.npz").read_bytes()[:300]),
            r"checkpoint.npz is damaged or not a viapoint checkpoint \(BadZipFile",
        ),
        (
            lambda out: (out / "checkpoint.npz").write_bytes(_npy_bytes(np.zeros(3))),
            "it holds a single ndarray, not an NPZ archive",
        ),
        (lambda out: _damage_header(out, stage=99), r"checkpoint.npz does not fit this run \(IndexError"),
        (lambda out: _damage_header(out, rng="seed"), r"checkpoint.npz does not fit this run"),
    ],
)
def test_a_damaged_checkpoint_is_a_clean_error(reference, tmp_path, damage, message):
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    damage(out)
    with pytest.raises(InvalidInput, match=message):
        learn(RunConfig(seed=0, trials=TRIALS + 1), out, resume=True, progress=False)


def test_a_corrupt_trial_line_is_found_before_any_trial_runs(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    lines = _trials(out).splitlines(keepends=True)
    lines[1] = b'{"trial": 2, "stage": "one"}\n'
    (out / "trials.jsonl").write_bytes(b"".join(lines))
    before = _trials(out)
    with pytest.raises(InvalidInput, match="trials.jsonl line 2"):
        learn(RunConfig(seed=0, trials=TRIALS + 20), out, resume=True, progress=False)
    assert _trials(out) == before  # refused at once: no trial was run or appended


def test_resume_refuses_a_changed_model_file_or_teaching_file(tmp_path):
    model = tmp_path / "arm.xml"
    shutil.copy(ROOT / "models" / "arm.xml", model)
    config = RunConfig(seed=0, trials=1, model=str(model))
    learn(config, tmp_path / "model-run", progress=False)
    model.write_text(model.read_text().replace('mass="1.1"', 'mass="1.2"'))
    with pytest.raises(InvalidInput, match=r"the compiled arm model changed since .* was started"):
        learn(RunConfig(seed=0, trials=2, model=str(model)), tmp_path / "model-run", resume=True, progress=False)

    from viapoint.data.letters import letter
    from viapoint.physics.arm import load_arm

    a = letter("a", load_arm())
    csv = tmp_path / "teach.csv"
    np.savetxt(csv, np.c_[a.t, a.pen], delimiter=",", header="t,x,y", comments="")
    config = dataclasses.replace(CONFIG, trials=1, teaching=TeachingConfig(source=str(csv)))
    learn(config, tmp_path / "csv-run", progress=False)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    data[60, 1] += 0.001  # one sample moved by 1 mm, same file name
    np.savetxt(csv, data, delimiter=",", header="t,x,y", comments="")
    with pytest.raises(InvalidInput, match=r"the teaching samples changed since .* was started"):
        learn(dataclasses.replace(config, trials=2), tmp_path / "csv-run", resume=True, progress=False)
