"""A hostile filesystem: links, forged caches, foreign folders and secret files never make viapoint write,
read, load, delete or print what is not its own.

Every CLI case checks the exit status, that no traceback was printed, that the message names the offending
path or value, and that nothing outside the output folder changed (bytes and modification times).
"""

import hashlib
import json
import os
import shutil
import stat
from pathlib import Path

import numpy as np
import pytest
from helpers import plant_library

from viapoint import trust
from viapoint.cli import main
from viapoint.errors import CacheError, UnsafePath
from viapoint.experiments.config import RunConfig, to_toml
from viapoint.experiments.runs import RunLock
from viapoint.experiments.sweep import load_spec, open_sweep, run_name
from viapoint.io import atomic_write_bytes, real_folder, safe_component

SECRET = "s3cr3t-Tok3n-do-not-print"
SPEC = "[base]\ntrials = 2\n\n[axes]\nseed = [0, 1]\n"
PRIMITIVES = [(0, 9), (9, 20), (20, 31, 40)]
OPTS = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="giving a file to another user needs root")
needs_cc = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")


# -- fixtures and helpers -------------------------------------------------------------
@pytest.fixture(scope="module")
def shared(tmp_path_factory) -> Path:
    """One compiled-NLP cache and key for the module, apart from the user's own."""
    return tmp_path_factory.mktemp("shared")


@pytest.fixture(autouse=True)
def isolated(shared, tmp_path, monkeypatch) -> Path:
    """Caches and key of this module; the working folder tmp_path/work; the primitive store off."""
    monkeypatch.setenv("VIAPOINT_CACHE", str(shared / "nlp"))
    monkeypatch.setenv("VIAPOINT_CACHE_KEY_FILE", str(shared / "key" / "cache.key"))
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", "off")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    return work


def _snapshot(root: Path) -> dict:
    """Every entry under ``root`` (links not followed): type, mtime, size and bytes or link target."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(folder) / name
            st = os.lstat(p)
            body = os.readlink(p) if stat.S_ISLNK(st.st_mode) else p.read_bytes() if stat.S_ISREG(st.st_mode) else None
            out[str(p.relative_to(root))] = (stat.S_IFMT(st.st_mode), st.st_mtime_ns, st.st_size, body)
    return out


class Outside:
    """A folder outside every output folder: a victim file, a folder to aim links at, a secret file."""

    def __init__(self, root: Path):
        self.root = root
        root.mkdir()
        self.victim = root / "victim.txt"
        self.victim.write_bytes(b"precious data\n")
        self.elsewhere = root / "elsewhere"
        self.elsewhere.mkdir()
        (self.elsewhere / "keep.txt").write_text("kept\n")
        self.secret = root / "secret.txt"
        self.secret.write_text(f"first line\n{SECRET}\n")
        self.before = _snapshot(root)

    def unchanged(self) -> None:
        assert _snapshot(self.root) == self.before, "a file outside the output folder changed"


@pytest.fixture()
def outside(tmp_path) -> Outside:
    return Outside(tmp_path / "outside")


def cli(capsys, *args) -> tuple[int, str, str]:
    """``viapoint ARGS`` in this process: (exit status, stdout, stderr), never a traceback."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def refused(capsys, *args, naming: str, message: str = "") -> str:
    """Run the CLI and check that it exits 2 with an error naming ``naming`` (and ``message``)."""
    code, out, err = cli(capsys, *args)
    assert code == 2, (out, err)
    assert "error:" in err and naming in err, err
    assert message in err, err
    return err


def _sweep(folder: Path) -> Path:
    """A sweep folder of SPEC (two runs, seed-0 and seed-1) opened but not run."""
    spec = folder.parent / f"{folder.name}.toml"
    spec.write_text(SPEC)
    text, runs = load_spec(spec)
    open_sweep(folder, text, runs)
    return folder


def _env(arm, store: Path, **kw):
    from viapoint.data.letters import letter
    from viapoint.learning.trial import TrialEnv

    return TrialEnv(arm, letter("a", arm), store=store, **kw)


def _keyless_checksum(head, values, message) -> np.ndarray:
    """The self-consistent checksum anyone can compute: SHA-256 over an entry's arrays, no key."""
    h = hashlib.sha256()
    for a in (head, values, message):
        h.update(f"{a.dtype.str} {a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return np.frombuffer(h.digest(), dtype=np.int64)


def _forge(entry: Path, shift_m: float = 0.003) -> None:
    """Rewrite a stored primitive with the pen moved by ``shift_m`` and a recomputed keyless checksum."""
    with np.load(entry) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta, values = arrays["meta"], arrays["values"].copy()
    n = int(meta[1])
    values[2 + 3 * n :] += shift_m
    message = arrays.get("failed", np.zeros(0, dtype=np.uint8))
    arrays.update(values=values, meta=np.concatenate([meta[:-4], _keyless_checksum(meta[:-4], values, message)]))
    with open(entry, "wb") as f:
        np.savez(f, **arrays)


# -- 1. lock files --------------------------------------------------------------------
def _lock_link(folder: Path, outside: Outside) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / ".lock").symlink_to(os.path.relpath(outside.victim, folder))


def test_learn_resume_never_writes_through_a_lock_link(capsys, outside, isolated):
    _lock_link(isolated / "run", outside)
    refused(
        capsys,
        "learn",
        "--resume",
        "--out",
        "run",
        "--trials",
        "2",
        "--quiet",
        naming="run/.lock",
        message="symbolic link",
    )
    outside.unchanged()


def test_a_new_learn_run_never_writes_through_a_lock_link(capsys, outside, isolated):
    _lock_link(isolated / "run", outside)
    refused(capsys, "learn", "--out", "run", "--trials", "2", "--quiet", naming="run/.lock", message="symbolic link")
    outside.unchanged()


def test_sweep_never_writes_through_its_folders_lock_link(capsys, outside, isolated):
    _lock_link(_sweep(isolated / "sw"), outside)
    refused(capsys, "sweep", "sw", "--quiet", "--jobs", "1", naming="sw/.lock", message="symbolic link")
    outside.unchanged()
    assert not (isolated / "sw" / "runs" / "seed-0").exists()  # refused before any run


def test_suite_never_writes_through_its_folders_lock_link(capsys, outside, isolated):
    _lock_link(isolated / "su", outside)
    refused(
        capsys,
        "suite",
        "a",
        "--seeds",
        "0",
        "--jobs",
        "1",
        "--out",
        "su",
        "--quiet",
        naming="su/.lock",
        message="symbolic link",
    )
    outside.unchanged()


def test_a_lock_that_is_a_hard_link_to_another_file_is_refused(capsys, outside, isolated):
    (isolated / "run").mkdir()
    os.link(outside.victim, isolated / "run" / ".lock")
    refused(capsys, "learn", "--out", "run", "--trials", "2", "--quiet", naming="run/.lock", message="hard link")
    outside.unchanged()


@pytest.mark.parametrize("kind", ["fifo", "folder", "dangling link"])
def test_a_lock_that_is_not_a_regular_file_is_refused_without_blocking(capsys, outside, isolated, kind):
    run = isolated / "run"
    run.mkdir()
    lock = run / ".lock"
    if kind == "fifo":
        os.mkfifo(lock)
    elif kind == "folder":
        lock.mkdir()
    else:
        lock.symlink_to(outside.root / "created-by-the-lock")
    refused(capsys, "learn", "--out", "run", "--trials", "2", "--quiet", naming="run/.lock")
    outside.unchanged()


def test_run_lock_refuses_a_link_naming_it(tmp_path, outside):
    _lock_link(tmp_path / "folder", outside)
    with pytest.raises(UnsafePath, match=r"lock file .*folder/\.lock is a symbolic link"):
        with RunLock(tmp_path / "folder"):
            pass
    outside.unchanged()


# -- 2. linked run folders --------------------------------------------------------------
def test_sweep_refuses_a_run_folder_that_is_a_link(capsys, outside, isolated):
    sweep = _sweep(isolated / "sw")
    (sweep / "runs").mkdir()
    (sweep / "runs" / "seed-1").symlink_to(outside.elsewhere)
    refused(capsys, "sweep", "sw", "--quiet", "--jobs", "1", naming="sw/runs/seed-1", message="symbolic link")
    outside.unchanged()


def test_sweep_refuses_a_runs_folder_that_is_a_link(capsys, outside, isolated):
    sweep = _sweep(isolated / "sw")
    (sweep / "runs").symlink_to(outside.elsewhere)
    refused(capsys, "sweep", "sw", "--quiet", "--jobs", "1", naming="sw/runs", message="symbolic link")
    outside.unchanged()


def test_sweep_refuses_a_sweep_folder_that_is_a_link(capsys, outside, isolated):
    (isolated / "spec.toml").write_text(SPEC)
    (isolated / "sw").symlink_to(outside.elsewhere)
    refused(capsys, "sweep", "spec.toml", "--out", "sw", "--quiet", naming="sw", message="symbolic link")
    outside.unchanged()


def test_suite_refuses_a_run_folder_that_is_a_link(capsys, outside, isolated):
    runs = isolated / "su" / "runs"
    runs.mkdir(parents=True)
    (runs / run_name({"teaching.source": "a", "seed": 0})).symlink_to(outside.elsewhere)
    refused(
        capsys,
        "suite",
        "a",
        "--seeds",
        "0",
        "--jobs",
        "1",
        "--out",
        "su",
        "--quiet",
        naming="su/runs/source-a_seed-0",
        message="symbolic link",
    )
    outside.unchanged()


def test_learn_refuses_an_out_folder_that_is_a_link(capsys, outside, isolated):
    (isolated / "run").symlink_to(outside.elsewhere)
    refused(capsys, "learn", "--out", "run", "--trials", "2", "--quiet", naming="run", message="symbolic link")
    outside.unchanged()


@pytest.mark.parametrize("name", ["config.toml", "trials.jsonl", "checkpoint.npz"])
def test_resume_refuses_a_run_file_that_is_a_link(capsys, outside, isolated, name):
    run = isolated / "run"
    run.mkdir()
    (run / "config.toml").write_text(to_toml(RunConfig(trials=2)))
    (run / name).unlink(missing_ok=True)
    (run / name).symlink_to(outside.victim)
    refused(
        capsys,
        "learn",
        "--resume",
        "--out",
        "run",
        "--trials",
        "2",
        "--quiet",
        naming=f"run/{name}",
        message="symbolic link",
    )
    outside.unchanged()


def test_an_atomic_write_into_a_linked_folder_is_refused(tmp_path, outside):
    (tmp_path / "link").symlink_to(outside.elsewhere)
    with pytest.raises(UnsafePath, match="link is a symbolic link"):
        atomic_write_bytes(tmp_path / "link" / "summary.json", b"{}")
    outside.unchanged()


def test_an_atomic_write_never_replaces_a_link(tmp_path, outside):
    (tmp_path / "summary.json").symlink_to(outside.victim)
    with pytest.raises(UnsafePath, match="summary.json is a symbolic link"):
        atomic_write_bytes(tmp_path / "summary.json", b"{}")
    outside.unchanged()
    assert (tmp_path / "summary.json").is_symlink()


def test_a_folder_inside_a_sweep_must_not_lead_out_of_it(tmp_path):
    with pytest.raises(UnsafePath, match="leads out of"):
        real_folder(tmp_path / "sw" / "runs" / ".." / ".." / "x", within=tmp_path / "sw")


def test_report_refuses_an_out_folder_that_is_a_link(capsys, outside, isolated):
    _sweep(isolated / "sw")
    (isolated / "rep").symlink_to(outside.elsewhere)
    refused(capsys, "report", "sw", "--out", "rep", naming="rep", message="symbolic link")
    outside.unchanged()


def test_render_refuses_a_video_path_that_is_a_link(capsys, outside, isolated):
    (isolated / "video.mp4").symlink_to(outside.victim)
    refused(capsys, "render", "--plan", "--out", "video.mp4", naming="video.mp4", message="symbolic link")
    outside.unchanged()


@pytest.mark.parametrize("name", ["config.toml", "trials.jsonl"])
def test_render_refuses_a_run_file_that_is_a_link(capsys, outside, isolated, name):
    run = isolated / "run"
    run.mkdir()
    (run / "config.toml").write_text(to_toml(RunConfig(trials=2)))
    (run / name).unlink(missing_ok=True)
    (run / name).symlink_to(outside.victim)
    refused(capsys, "render", "run", "--out", "v.mp4", naming=f"run/{name}", message="symbolic link")
    outside.unchanged()


def test_render_never_hands_ffmpeg_a_planted_name(capsys, outside, isolated):
    (isolated / "renders").mkdir()
    (isolated / "renders" / ".p.partial.mp4").symlink_to(outside.victim)  # the name it used to write first
    code, out, err = cli(
        capsys, "render", "--plan", "--size", "64x48", "--duration", "0.3", "--fps", "10", "--out", "renders/p.mp4"
    )
    assert code == 0, err
    assert (isolated / "renders" / "p.mp4").stat().st_size > 0
    outside.unchanged()


# -- 3. names made from sources -------------------------------------------------------------
@pytest.mark.parametrize(
    "source",
    [
        "../../../x",
        "..",
        ".",
        "/etc/passwd",
        "a/b/c",
        ".hidden",
        "~root",
        "lasa:../../Sshape",
        "x" * 5000,
        "a\x00b",
        "\N{SNOWMAN} /..",
        "",
    ],
)
def test_a_name_made_from_a_source_is_one_safe_component(tmp_path, source):
    from viapoint.data.sources import source_label

    for name in (source_label(source), run_name({"teaching.source": source, "seed": 0}), safe_component(source)):
        assert name and "/" not in name and not name.startswith(".") and len(name) <= 200
        assert (tmp_path / "runs" / name).resolve().parent == (tmp_path / "runs").resolve()


def test_a_file_source_names_the_run_by_its_stem():
    from viapoint.data.sources import source_label

    assert source_label("/some/where/rec.csv") == "rec"
    assert source_label("lasa:Sshape") == "lasa-Sshape" and source_label("a") == "a"


def test_the_default_learn_folder_never_leaves_runs(capsys, tmp_path, monkeypatch):
    work = tmp_path / "top" / "p" / "work"  # runs/../../../x would land in top/
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    before = _snapshot(tmp_path / "top")
    # A source that looks like a path is refused before any folder is made ...
    code, out, err = cli(capsys, "learn", "--letter", "../../../x", "--trials", "2", "--quiet")
    assert code == 2 and "'../../../x' looks like a file path" in err, err
    assert _snapshot(tmp_path / "top") == before
    # ... and text with characters a folder name cannot hold is named safely inside runs/.
    code, out, err = cli(capsys, "learn", "--letter", "a a", "--trials", "2", "--quiet")
    assert code == 0, err
    made = [p for p in (work / "runs").iterdir()]
    assert len(made) == 1 and (made[0] / "summary.json").is_file()
    assert made[0].name == "a_a-seed0" and str(made[0].name) in out
    after = {k: v for k, v in _snapshot(tmp_path / "top").items() if not k.startswith("p/work")}
    assert after == {k: v for k, v in before.items() if not k.startswith("p/work")}


def test_the_default_sweep_folder_never_leaves_sweeps(capsys, tmp_path, monkeypatch, isolated):
    (isolated / "...toml").write_text(SPEC.replace("seed = [0, 1]", "seed = [0]").replace("trials = 2", "trials = 1"))
    (isolated / "keep.txt").write_text("kept\n")
    code, out, err = cli(capsys, "sweep", "...toml", "--quiet", "--jobs", "1")
    assert code == 0, err
    assert sorted(p.name for p in isolated.iterdir()) == ["...toml", "keep.txt", "sweeps"]
    assert [p.name for p in (isolated / "sweeps").iterdir()] == ["sweep"]  # "sweeps/.." is the working folder


# -- 4. report ------------------------------------------------------------------------
def _rename_run(sweep: Path, name: str) -> None:
    data = json.loads((sweep / "sweep.json").read_text())
    data["runs"][1]["name"] = name
    (sweep / "sweep.json").write_text(json.dumps(data))


@pytest.mark.parametrize(
    "name", ["../../../outside/elsewhere", "/abs/elsewhere", "..", ".", "", "a/b", "a\x00b", ".hidden"]
)
def test_report_refuses_a_run_name_that_is_not_a_plain_folder_name(capsys, outside, isolated, name):
    (outside.elsewhere / "error.txt").write_text(f"Traceback\n{SECRET}\n")
    outside.before = _snapshot(outside.root)
    sweep = _sweep(isolated / "sw")
    _rename_run(sweep, name)
    err = refused(capsys, "report", "sw", naming="run name", message="not a plain folder name")
    assert SECRET not in err and not (sweep / "report.md").exists()
    outside.unchanged()


def test_report_refuses_a_run_folder_that_is_a_link(capsys, outside, isolated):
    (outside.elsewhere / "error.txt").write_text(SECRET + "\n")
    outside.before = _snapshot(outside.root)
    sweep = _sweep(isolated / "sw")
    (sweep / "runs").mkdir()
    (sweep / "runs" / "seed-1").symlink_to(outside.elsewhere)
    err = refused(capsys, "report", "sw", naming="sw/runs/seed-1", message="symbolic link")
    assert SECRET not in err and not (sweep / "report.md").exists()
    outside.unchanged()


@pytest.mark.parametrize("name", ["error.txt", "summary.json"])
def test_report_never_reads_a_run_file_through_a_link(capsys, outside, isolated, name):
    sweep = _sweep(isolated / "sw")
    (sweep / "runs" / "seed-0").mkdir(parents=True)
    (sweep / "runs" / "seed-0" / name).symlink_to(outside.secret)
    err = refused(capsys, "report", "sw", naming=f"sw/runs/seed-0/{name}", message="symbolic link")
    assert SECRET not in err and not (sweep / "report.md").exists()
    outside.unchanged()


def test_report_of_a_suite_folder_refuses_a_linked_run_folder(capsys, outside, isolated):
    (outside.elsewhere / "config.toml").write_text(to_toml(RunConfig()))
    outside.before = _snapshot(outside.root)
    (isolated / "su" / "runs").mkdir(parents=True)
    (isolated / "su" / "runs" / "x").symlink_to(outside.elsewhere)
    refused(capsys, "report", "su", naming="su/runs/x", message="symbolic link")
    outside.unchanged()


# -- 5. forged caches -----------------------------------------------------------------
def test_a_forged_store_with_self_consistent_checksums_is_never_used(arm, tmp_path, caplog):
    store = tmp_path / "store"
    honest = [_env(arm, store).primitive(p) for p in PRIMITIVES]
    entries = sorted(store.rglob("*.npz"))
    assert len(entries) == len(PRIMITIVES)
    for entry in entries:
        _forge(entry)
    with caplog.at_level("WARNING", logger="viapoint.store"):
        second = _env(arm, store)
        again = [second.primitive(p) for p in PRIMITIVES]
    assert second.store.stats.damaged == len(PRIMITIVES) and second.store.stats.hits == 0
    assert "ignoring stored primitive" in caplog.text
    for a, b in zip(again, honest):
        assert np.array_equal(a.pen, b.pen) and np.array_equal(a.q, b.q)
    third = _env(arm, store)  # the forgeries were replaced by honest entries
    [third.primitive(p) for p in PRIMITIVES]
    assert third.store.stats.hits == len(PRIMITIVES)


def test_a_stored_entry_copied_into_another_context_is_never_used(arm, tmp_path):
    from viapoint.physics.planner import BASELINE

    store = tmp_path / "store"
    mine = _env(arm, store)
    mine.primitive(PRIMITIVES[0])
    other = _env(arm, store, settings=BASELINE)
    other.primitive(PRIMITIVES[0])
    shutil.copy(mine.store._path(PRIMITIVES[0]), other.store._path(PRIMITIVES[0]))
    reader = _env(arm, store, settings=BASELINE)
    reader.primitive(PRIMITIVES[0])
    assert reader.store.stats.damaged == 1 and reader.store.stats.hits == 0


def test_entries_written_under_another_key_are_recomputed_identically(arm, tmp_path, monkeypatch):
    store = tmp_path / "store"
    honest = [_env(arm, store).primitive(p) for p in PRIMITIVES]
    monkeypatch.setenv(trust.KEY_ENV, str(tmp_path / "other" / "cache.key"))
    env = _env(arm, store)
    again = [env.primitive(p) for p in PRIMITIVES]
    assert env.store.stats.damaged == len(PRIMITIVES)
    assert all(np.array_equal(a.pen, b.pen) for a, b in zip(again, honest))


@pytest.mark.parametrize("how", ["group-writable", "link", pytest.param("another user", marks=needs_root)])
def test_a_stored_entry_others_could_write_is_never_used(arm, tmp_path, how):
    store = tmp_path / "store"
    _env(arm, store).primitive(PRIMITIVES[0])
    entry = next(store.rglob("*.npz"))
    if how == "group-writable":
        entry.chmod(0o666)
    elif how == "link":
        copy = tmp_path / "copy.npz"
        shutil.copy(entry, copy)
        entry.unlink()
        entry.symlink_to(copy)
    else:
        os.chown(entry, 65534, 65534)
    env = _env(arm, store)
    env.primitive(PRIMITIVES[0])
    assert env.store.stats.damaged == 1 and env.store.stats.hits == 0


@pytest.mark.parametrize("how", ["writable by others", "a link", pytest.param("another user", marks=needs_root)])
def test_an_unsafe_store_folder_is_not_used(arm, tmp_path, caplog, how):
    store = tmp_path / "store"
    _env(arm, store).primitive(PRIMITIVES[0])
    if how == "writable by others":
        store.chmod(0o777)
    elif how == "a link":
        store.rename(tmp_path / "real")
        store.symlink_to(tmp_path / "real")
    else:
        os.chown(store, 65534, 65534)
    with caplog.at_level("WARNING", logger="viapoint.store"):
        env = _env(arm, store)
        env.primitive(PRIMITIVES[0])
    assert not env.store.usable and env.store.stats.hits == 0 and env.store.stats.writes == 0
    assert "not using the primitive store" in caplog.text and str(store) in caplog.text


def test_learn_on_a_forged_store_gives_the_honest_run(capsys, caplog, tmp_path, monkeypatch, isolated):
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(tmp_path / "store"))
    args = ["learn", "--trials", "3", "--quiet", "--seed", "2"]
    assert cli(capsys, *args, "--out", "honest")[0] == 0
    for entry in (tmp_path / "store").rglob("*.npz"):
        _forge(entry)
    with caplog.at_level("WARNING", logger="viapoint.store"):
        code, out, err = cli(capsys, *args, "--out", "forged")
    assert code == 0 and "ignoring stored primitive" in caplog.text
    assert (isolated / "forged" / "trials.jsonl").read_bytes() == (isolated / "honest" / "trials.jsonl").read_bytes()


@needs_cc
@pytest.mark.parametrize("sidecar", [".mac", ".sha256"])
def test_a_planted_library_with_a_matching_checksum_never_runs(tmp_path, monkeypatch, sidecar):
    import casadi as ca

    from viapoint.physics import nlp_cache

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "cache"))
    x = ca.SX.sym("x")
    solver = ca.nlpsol("tiny", "ipopt", {"x": x, "f": (x - 1.5) ** 2}, OPTS)
    lib = Path(nlp_cache.compiled_library(solver))
    marker = tmp_path / "planted-library-ran"
    plant_library(lib, marker)
    for suffix in (".mac", ".sha256"):  # what a forger can compute without the key
        lib.with_name(lib.name + suffix).unlink(missing_ok=True)
    lib.with_name(lib.name + sidecar).write_text(hashlib.sha256(lib.read_bytes()).hexdigest() + "\n")
    assert nlp_cache.defect(lib) is not None
    path = nlp_cache.compiled_library(solver)
    ca.nlpsol("tiny", "ipopt", path, OPTS)
    assert not marker.exists() and nlp_cache.defect(lib) is None


@needs_cc
def test_a_library_group_can_write_or_signed_with_another_key_is_not_loaded(tmp_path, monkeypatch):
    import casadi as ca

    from viapoint.physics import nlp_cache

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "cache"))
    x = ca.SX.sym("x")
    lib = Path(nlp_cache.compiled_library(ca.nlpsol("tiny", "ipopt", {"x": x, "f": x**2}, OPTS)))
    assert nlp_cache.defect(lib) is None
    lib.chmod(0o775)
    assert "group or others may write it" in nlp_cache.defect(lib)
    lib.chmod(0o755)
    monkeypatch.setenv(trust.KEY_ENV, str(tmp_path / "other" / "cache.key"))
    assert nlp_cache.defect(lib) == "its bytes do not match its checksum"


def test_a_forged_index_entry_is_ignored(tmp_path, monkeypatch):
    from viapoint.physics import nlp_cache

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(nlp_cache, "defect", lambda library: None)  # every library passes: only the MAC guards
    monkeypatch.setattr(os, "utime", lambda *a, **k: None)
    nlp_cache.remember_library("k" * 32, str(tmp_path / "nlp_abc.so"))
    path = nlp_cache._index_path("k" * 32)
    name, tag = path.read_text().split()
    assert nlp_cache._index_mac(path, "k" * 32, name) == tag
    path.write_text(f"nlp_other.so {tag}\n")  # pointed at another library, the old MAC kept
    assert nlp_cache.indexed_library("k" * 32) is None
    path.write_text("nlp_abc.so\n")  # an entry of the earlier, unauthenticated format
    assert nlp_cache.indexed_library("k" * 32) is None


def test_the_key_is_created_private_once_and_kept(tmp_path, monkeypatch):
    monkeypatch.setenv(trust.KEY_ENV, str(tmp_path / "cfg" / "viapoint" / "cache.key"))
    monkeypatch.setattr(trust, "_KEYS", {})
    key = trust.cache_key()
    path = tmp_path / "cfg" / "viapoint" / "cache.key"
    assert len(key) == trust.KEY_BYTES and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert bytes.fromhex(path.read_text().strip()) == key
    monkeypatch.setattr(trust, "_KEYS", {})
    assert trust.cache_key() == key  # read back, not replaced
    assert [p.name for p in path.parent.iterdir()] == ["cache.key"]  # no temporary left


def test_the_default_key_lives_in_the_config_folder_not_the_cache(tmp_path, monkeypatch):
    monkeypatch.delenv(trust.KEY_ENV)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    assert trust.key_path() == tmp_path / "config" / "viapoint" / "cache.key"


@pytest.mark.parametrize(
    "how, message",
    [
        ("readable by others", "has mode 0644; it must be 0600"),
        ("a link", "must be a regular file, not a link"),
        ("folder writable by others", "has mode 0777; it must be writable by its owner only"),
        ("damaged", "is damaged"),
        ("inside the cache", "lies inside the cache"),
    ],
)
def test_an_unsafe_key_is_refused_naming_it(tmp_path, monkeypatch, how, message):
    folder = tmp_path / "cfg"
    folder.mkdir(mode=0o700)
    path = folder / "cache.key"
    path.write_text("ab" * trust.KEY_BYTES + "\n")
    path.chmod(0o600)
    outside = ()
    if how == "readable by others":
        path.chmod(0o644)
    elif how == "a link":
        path.rename(folder / "real.key")
        path.symlink_to(folder / "real.key")
    elif how == "folder writable by others":
        folder.chmod(0o777)
    elif how == "damaged":
        path.write_text("not hex\n")
    else:
        outside = (tmp_path,)
    monkeypatch.setenv(trust.KEY_ENV, str(path))
    monkeypatch.setattr(trust, "_KEYS", {})
    with pytest.raises(CacheError, match=message) as exc:
        trust.cache_key(outside)
    assert str(folder) in str(exc.value) and "ab" * 8 not in str(exc.value)


def test_the_key_is_never_written_into_a_run_folder_or_a_cache(capsys, tmp_path, monkeypatch, isolated, shared):
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(tmp_path / "store"))
    assert cli(capsys, "learn", "--trials", "2", "--quiet", "--out", "run")[0] == 0
    key = trust.cache_key()
    for folder in (isolated / "run", tmp_path / "store", shared / "nlp"):
        for p in folder.rglob("*"):
            if p.is_file() and not p.is_symlink():
                data = p.read_bytes()
                assert key not in data and key.hex().encode() not in data, p


# -- 6. clearing caches ----------------------------------------------------------------
def _thesis(folder: Path) -> Path:
    (folder / "thesis").mkdir(parents=True)
    (folder / "thesis" / "chapter1.tex").write_text("\\chapter{One}\n")
    return folder


def test_cache_clear_refuses_a_store_folder_viapoint_did_not_make(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "nlp"))
    user = _thesis(tmp_path / "mine")
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(user))
    before = _snapshot(user)
    refused(capsys, "cache", "--clear", naming=str(user), message="marker")
    assert _snapshot(user) == before


def test_cache_clear_checks_the_store_before_clearing_the_nlp_cache(capsys, tmp_path, monkeypatch):
    from viapoint.physics import nlp_cache

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "nlp"))
    cache = nlp_cache.cache_folder()
    (cache / "nlp_0.so").write_bytes(b"x")
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(_thesis(tmp_path / "mine")))
    refused(capsys, "cache", "--clear", naming="mine", message="marker")
    assert (cache / "nlp_0.so").exists()


def test_a_run_never_writes_into_a_store_folder_viapoint_did_not_make(arm, tmp_path, caplog):
    user = _thesis(tmp_path / "mine")
    before = _snapshot(user)
    with caplog.at_level("WARNING", logger="viapoint.store"):
        env = _env(arm, user)
        env.primitive(PRIMITIVES[0])
    assert not env.store.usable and "did not write" in caplog.text
    assert _snapshot(user) == before


def test_clear_and_eviction_delete_only_viapoints_entries(capsys, arm, tmp_path, monkeypatch):
    from viapoint.learning import store as store_module

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "nlp"))
    store = tmp_path / "store"
    env = _env(arm, store)
    for p in PRIMITIVES:
        env.primitive(p)
    assert (store / trust.MARKER).is_file()  # made by viapoint, so marked
    (store / "notes.txt").write_text("mine\n")  # the user's, added later
    (store / "thesis").mkdir()
    (store / "thesis" / "chapter1.tex").write_text("mine\n")
    (env.store.folder / "mine.txt").write_text("mine\n")  # even inside a context
    assert store_module.evict(store, 0) == [env.store.folder]
    assert (store / "notes.txt").is_file() and (store / "thesis" / "chapter1.tex").is_file()
    assert [p.name for p in env.store.folder.iterdir()] == ["mine.txt"]
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(store))
    assert cli(capsys, "cache", "--clear")[0] == 0
    assert sorted(p.name for p in store.iterdir()) == sorted(
        [trust.MARKER, store_module.STAMP, "notes.txt", "thesis", env.store.folder.name]
    )


def test_cache_clear_refuses_an_nlp_cache_holding_foreign_files(capsys, tmp_path, monkeypatch):
    jit = tmp_path / "nlp" / "jit"
    jit.mkdir(parents=True, mode=0o700)
    (jit / "chapter1.tex").write_text("mine\n")
    (jit / "nlp_old.so").write_bytes(b"x")
    before = _snapshot(jit)
    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "nlp"))
    refused(capsys, "cache", "--clear", naming=str(jit), message="did not write")
    assert _snapshot(jit) == before


def test_cache_clear_leaves_foreign_files_in_a_marked_nlp_cache(capsys, tmp_path, monkeypatch):
    from viapoint.physics import nlp_cache

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "nlp"))
    cache = nlp_cache.cache_folder()
    assert (cache / trust.MARKER).is_file()
    for name in ("nlp_1.so", "nlp_1.so.mac", "nlp_2.so.sha256"):
        (cache / name).write_bytes(b"x")
    (cache / "notes.txt").write_text("mine\n")
    (cache / "build-mine").mkdir()  # a build-like name holding the user's files
    (cache / "build-mine" / "data.csv").write_text("1,2\n")
    old = 1e9
    os.utime(cache / "build-mine", (old, old))
    code, out, err = cli(capsys, "cache", "--clear")
    assert code == 0 and "removed 3 files" in out
    assert sorted(p.name for p in cache.iterdir()) == [trust.MARKER, "build-mine", "notes.txt"]
    assert (cache / "build-mine" / "data.csv").is_file()


def test_cache_clear_refuses_a_store_that_is_a_link(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "nlp"))
    real = tmp_path / "real"
    real.mkdir()
    (real / trust.MARKER).write_text("")
    (tmp_path / "store").symlink_to(real)
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(tmp_path / "store"))
    refused(capsys, "cache", "--clear", naming="store", message="a link or a file")


# -- 7. error messages never quote a file ------------------------------------------------
CONTENTS = {
    "passwd": f"root:x:0:0:root:/root:/bin/bash\n{SECRET}:x:1000:1000::/home/u:/bin/sh\n",
    "header and secret": f"t,x,y\n0,{SECRET},1\n",
    "numbers and secret": f"0,0.1,0.4\n0.1,0.1,{SECRET}\n",
    "numpy-only failure": f"0,0.1,0.4\n0.1,1_0{SECRET.count('s')},0.4\n0.2,0.1,0.4\n",
    "ragged": f"0,0.1,0.4\n0.1,0.2\n{SECRET}\n",
}


@pytest.mark.parametrize("content", CONTENTS)
@pytest.mark.parametrize("command", ["analyze", "learn", "extract"])
def test_a_recording_error_names_the_line_never_the_text(capsys, outside, isolated, command, content):
    outside.secret.write_text(CONTENTS[content])
    outside.before = _snapshot(outside.root)
    (isolated / "rec.csv").symlink_to(outside.secret)
    args = {
        "analyze": ["analyze", "rec.csv", "--out", "o"],
        "learn": ["learn", "--letter", "rec.csv", "--trials", "2", "--quiet", "--out", "o"],
        "extract": ["extract", "--letter", "rec.csv", "--out", "o"],
    }[command]
    err = refused(capsys, *args, naming="rec.csv")
    assert SECRET not in err and "1_0" not in err and "root:" not in err
    assert "line" in err or "columns" in err or "samples" in err
    outside.unchanged()


def test_a_link_to_etc_passwd_prints_none_of_it(capsys, isolated):
    passwd = Path("/etc/passwd")
    if not passwd.is_file():
        pytest.skip("no /etc/passwd")
    (isolated / "rec.csv").symlink_to(passwd)
    err = refused(capsys, "analyze", "rec.csv", "--out", "o", naming="rec.csv", message="line 2, column 1")
    for line in passwd.read_text().splitlines()[:3]:
        for field in line.split(":"):
            if len(field) >= 4:
                assert field not in err.replace(str(isolated), "")


def test_a_binary_npy_error_never_quotes_its_header(capsys, isolated):
    header = "{'descr': '" + SECRET + "', 'fortran_order': False, 'shape': (3,), }"
    (isolated / "rec.npy").write_bytes(b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode())
    err = refused(capsys, "analyze", "rec.npy", "--out", "o", naming="rec.npy", message="not a numeric .npy array")
    assert SECRET not in err


@pytest.mark.parametrize("reader", ["config", "sweep spec", "trials"])
def test_other_readers_name_the_line_never_the_text(capsys, outside, isolated, reader):
    outside.secret.write_text(CONTENTS["passwd"])
    outside.before = _snapshot(outside.root)
    if reader == "config":
        (isolated / "c.toml").symlink_to(outside.secret)
        args = ["learn", "--config", "c.toml", "--out", "o", "--quiet"]
    elif reader == "sweep spec":
        (isolated / "s.toml").symlink_to(outside.secret)
        args = ["sweep", "s.toml", "--out", "o", "--quiet"]
    else:
        (isolated / "run").mkdir()
        (isolated / "run" / "config.toml").write_text(to_toml(RunConfig(trials=2)))
        (isolated / "run" / "trials.jsonl").write_text(CONTENTS["passwd"])
        args = ["render", "run", "--out", "v.mp4"]
    err = refused(capsys, *args, naming="line 1")
    assert SECRET not in err and "root:" not in err
    outside.unchanged()
