"""Run folders: the one place where a learning run's files are written, read and resumed.

A run folder holds

* ``config.toml``: the resolved configuration (every field);
* ``trials.jsonl``: one :class:`~viapoint.learning.trial.TrialRecord` per line;
* ``checkpoint.npz``: the learner's state after a recent trial (at most
  ``CHECKPOINT_INTERVAL_S`` of work old, and after the last trial of a run),
  arrays only (read with ``allow_pickle=False``) plus a JSON header with the
  fingerprints of the compiled arm model and of the teaching samples;
* after a run: ``summary.json``, ``final.npz`` and the figures.

Run folders are data, never code: nothing here unpickles or imports what it
reads. A run folder and the files in it are never symbolic links: viapoint
neither writes nor reads through one (:mod:`viapoint.io`). One process at a
time writes a folder: an exclusive lock (``.lock``,
holding the writer's PID) is held for the whole run (with
:func:`learn_and_finish`, until its summary is written) and removed after it,
and a lock left by a killed process is taken over. A kill at any moment leaves a folder that
``resume`` continues bit for bit, or restarts cleanly from trial 0 when the
run was killed before its first checkpoint; temporary files of interrupted
writes are removed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import io
import json
import logging
import os
import time
import zipfile
from pathlib import Path
from typing import TextIO

import numpy as np

from viapoint.data.sources import teaching_trajectory
from viapoint.data.trajectory import Trajectory
from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, differences, from_toml, to_toml
from viapoint.io import (
    TEMPORARY_NAMES,
    atomic_write_bytes,
    atomic_write_text,
    open_regular,
    read_bytes,
    read_folder_text,
    real_folder,
)
from viapoint.learning.agent import BASELINE_KINDS, LEARNING_KINDS, TrialAgent, check_stages_fit, make_agent
from viapoint.learning.baselines import BaselineParams, CMAAgent, RandomSearchAgent
from viapoint.learning.learner import Learner
from viapoint.learning.search import PolishAgent
from viapoint.learning.stages import Yardstick, converged
from viapoint.learning.store import default_store_dir
from viapoint.learning.trial import TrialEnv, TrialRecord, default_workers
from viapoint.limits import MAX_CHECKPOINT_NUMBERS, MAX_RECORD_LINE_BYTES, limit_text
from viapoint.physics.arm import Arm, load_arm
from viapoint.physics.planner import PlannerSettings
from viapoint.reader import npy_header, parse_json

log = logging.getLogger("viapoint.runs")

CONFIG = "config.toml"
TRIALS = "trials.jsonl"
CHECKPOINT = "checkpoint.npz"
SUMMARY = "summary.json"
LOCK = ".lock"
#: The classes of the agents a run was learned by, where they are not the configuration's (Python only).
AGENTS = "agents.json"
#: Format of checkpoint.npz; a different one is refused rather than misread.
CHECKPOINT_FORMAT = 1
#: Wall time [s] between checkpoints. A checkpoint costs an fsync and a rename (measured 4-9 ms
#: here, 1.2 s of a 131-trial run when written after every trial); trials written after the
#: last one are rerun identically on resume.
CHECKPOINT_INTERVAL_S = 1.0


@dataclasses.dataclass(frozen=True, eq=False)
class Run:
    """The objects of one run, built from its configuration."""

    config: RunConfig
    arm: Arm
    teaching: Trajectory
    env: TrialEnv
    learner: Learner


class _DefaultStore:
    """The type of :data:`DEFAULT_STORE`."""

    def __repr__(self) -> str:
        return "DEFAULT_STORE"


#: ``store=DEFAULT_STORE``: the primitive store :func:`viapoint.learning.store.default_store_dir` names
#: (``$VIAPOINT_PRIMITIVE_CACHE``, else the per-user cache).
DEFAULT_STORE = _DefaultStore()
Store = Path | str | None | _DefaultStore


def _store_dir(store: Store) -> Path | None:
    return default_store_dir() if isinstance(store, _DefaultStore) else None if store is None else Path(store)


def build(
    config: RunConfig,
    workers: int | None = None,
    store: Store = DEFAULT_STORE,
    settings: PlannerSettings | None = None,
    arm: Arm | None = None,
    agent: TrialAgent | None = None,
    polish: TrialAgent | None = None,
) -> Run:
    """Arm, teaching trajectory, trial environment and learner of ``config``.

    ``workers`` processes compute each trial's new primitives (default 1:
    :func:`~viapoint.learning.trial.default_workers`). ``store``: the folder of the on-disk primitive
    store, None for none, or :data:`DEFAULT_STORE` (see :func:`viapoint.learning.store.default_store_dir`).
    Neither changes a result. ``settings`` replaces the configuration's planner settings and ``arm`` the
    arm of its model file (e.g. :func:`viapoint.physics.arm.with_timestep`); both change results, and a
    run built with them is not one that ``config`` describes: use it in memory (:func:`learn_in_memory`).
    ``agent`` and ``polish``: your own :class:`~viapoint.learning.agent.TrialAgent` for the learning stages
    and for the polish stages, in place of those ``config`` names.
    """
    for role, given in (("agent", agent), ("polish", polish)):
        if given is not None and not isinstance(given, TrialAgent):
            missing = [m for m in ("begin_stage", "choose", "update", "state", "load_state") if not hasattr(given, m)]
            raise InvalidInput(f"{role}={type(given).__name__} is not a TrialAgent: it lacks {', '.join(missing)}")
    env = replay_env(config, workers, store=store, settings=settings, arm=arm)
    check_stages_fit(config.stages, env.strokes, env.K)  # before the first trial, not at the stage that fails
    if agent is None or polish is None:  # the configuration's, for the roles not given
        if config.agent.kind in LEARNING_KINDS:
            agent = make_agent(config.agent) if agent is None else agent
            polish = PolishAgent(config.search) if polish is None else polish
        else:  # a baseline searches the one stage of its run
            named = make_search_agent(config.agent.kind, config.baseline)
            agent, polish = (named if agent is None else agent), (named if polish is None else polish)
    learner = Learner(
        env,
        agent,
        config.stages,
        config.seed,
        config.window,
        config.budget(env.K),
        config.legibility,
        polish=polish,
    )
    return Run(config, env.arm, env.teaching, env, learner)


def make_search_agent(kind: str, params: BaselineParams = BaselineParams()):
    """The baseline agent ``kind`` (``agent.kind``: one of :data:`~viapoint.learning.agent.BASELINE_KINDS`)."""
    if kind == "random":
        return RandomSearchAgent(params)
    if kind in ("cma", "cma_count"):
        return CMAAgent(params, search_count=kind == "cma_count")
    if kind == "ppo":
        from viapoint.learning.ppo import PPOAgent  # torch, only when asked for

        return PPOAgent(params)
    raise InvalidInput(f"unknown baseline agent {kind!r}; choose one of {list(BASELINE_KINDS)}")


def replay_env(
    config: RunConfig,
    workers: int | None = 1,
    store: Store = DEFAULT_STORE,
    settings: PlannerSettings | None = None,
    arm: Arm | None = None,
) -> TrialEnv:
    """The trial environment of a run, e.g. to replay its records (``store``, ``settings``, ``arm``: see
    :func:`build`)."""
    arm = load_arm(config.model_path) if arm is None else arm
    teaching = placed_teaching(config, arm)
    return TrialEnv(
        arm,
        teaching,
        config.criterion,
        alpha=config.reward.alpha,
        tau_ref=config.reward.tau_ref_s,
        workers=default_workers() if workers is None else workers,
        store=_store_dir(store),
        settings=config.planner_settings if settings is None else settings,
        whole_max_weight=config.reward.whole_max_weight,
        whole_point_power=config.reward.whole_point_power,
    )


def placed_teaching(config: RunConfig, arm: Arm) -> Trajectory:
    """The teaching trajectory of ``config`` (its ``[teaching]`` block) placed for ``arm``."""
    t = config.teaching
    return teaching_trajectory(t.source, arm, size=t.size_m, duration=t.duration, sample_dt=t.sample_dt_s)


def learn_in_memory(run: Run) -> list[TrialRecord]:
    """Every trial of a built run to its end, in this process and without files; closes its environment."""
    budget = run.config.budget(run.env.K)
    records = []
    try:
        while not run.learner.done(budget):
            records.append(run.learner.step())
    finally:
        run.env.close()
    return records


# -- the lock ---------------------------------------------------------------------
class RunLock:
    """An exclusive ``flock`` on ``folder/.lock`` that names its holder's PID.

    The kernel drops the lock when its process dies, so a lock file left by a
    killed process is simply taken over; a holder that exits removes it. The
    folder must be a real one and the lock a regular file with no other name (a
    link is refused, never written through).
    """

    def __init__(self, folder: Path):
        self.path = Path(folder) / LOCK
        self._file: TextIO | None = None

    def __enter__(self) -> RunLock:
        real_folder(self.path.parent)
        while True:
            f = self._try_lock()
            # A holder removes the file as it exits: a lock taken on a file no longer at the path
            # would not exclude the next process, which creates a new one. Take the one there.
            try:
                here = os.stat(self.path, follow_symlinks=False)
            except FileNotFoundError:
                here = None
            held = os.fstat(f.fileno())
            if here is not None and (here.st_dev, here.st_ino) == (held.st_dev, held.st_ino):
                break
            f.close()
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        self._file = f
        return self

    def _try_lock(self) -> TextIO:
        """The lock file, opened and locked; raises InvalidInput naming the holder if another process holds it."""
        fd = open_regular(self.path, os.O_RDWR | os.O_CREAT, what="lock file", single_link=True)
        f = os.fdopen(fd, "r+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                f.close()
                raise
            holder = _holder(f)
            f.close()
            raise InvalidInput(
                f"{self.path.parent} is in use by another viapoint process (PID {holder}); "
                "wait for it or choose another folder (--out, or out from Python)"
            ) from None
        return f

    def __exit__(self, *exc) -> None:
        if self._file is not None:
            # Removed while still held: a process that opened it meanwhile finds it gone and retries.
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            fcntl.flock(self._file, fcntl.LOCK_UN)
            self._file.close()
            self._file = None


def _holder(f) -> str:
    """The PID in a lock file held by another process (which writes it just after locking)."""
    for _ in range(50):
        f.seek(0)
        text = f.read().strip()
        if text:
            return text
        time.sleep(0.01)
    return "unknown"


def stale_temporaries(folder: Path) -> list[Path]:
    """The temporary files that writes left in ``folder`` when their process was killed before the
    rename (:data:`viapoint.io.TEMPORARY_NAMES`): they hold no result."""
    return sorted(
        p for p in Path(folder).glob(".*") if any(n.fullmatch(p.name) for n in TEMPORARY_NAMES) and p.is_file()
    )


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete :func:`stale_temporaries` (call under the lock)."""
    stale = stale_temporaries(folder)
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


# -- reading ------------------------------------------------------------------------
def run_config(out: Path) -> RunConfig:
    """The configuration of the run in ``out`` (a resume with a larger budget writes its new ``trials``)."""
    path = Path(out) / CONFIG
    if not os.path.lexists(out):
        raise InvalidInput(f"no run folder {out}: it does not exist")
    if not os.path.lexists(path):
        if os.path.isdir(Path(out) / "runs"):  # a sweep's or a suite's folder: its runs are inside
            raise InvalidInput(f"{out} holds no {CONFIG}: not a learn run folder; its runs are in {Path(out) / 'runs'}")
        raise InvalidInput(f"{out} holds no {CONFIG}: not a learn run folder")
    return from_toml(read_folder_text(path, "configuration file"), str(path))


def read_trials(out: Path, limit: int | None = None) -> list[TrialRecord]:
    """The records of ``out/trials.jsonl`` (the first ``limit``), each checked; raises naming a bad line."""
    path = Path(out) / TRIALS
    if not os.path.lexists(path):
        raise InvalidInput(f"{out} holds no {TRIALS}: not a learn run folder")
    records: list[TrialRecord] = []
    with os.fdopen(open_regular(path, what="trials file"), "rb") as f:
        n = 0
        while limit is None or len(records) < limit:
            raw = f.readline(MAX_RECORD_LINE_BYTES + 1)  # bounded: a line is never read whole before its check
            n += 1
            if not raw:
                break
            if len(raw) > MAX_RECORD_LINE_BYTES:
                raise InvalidInput(f"{path} line {n} is longer than the limit of {limit_text('MAX_RECORD_LINE_BYTES')}")
            try:
                line = raw.decode()
            except UnicodeDecodeError:
                raise InvalidInput(f"{path} line {n} is not text") from None
            if not line.endswith("\n"):
                break  # a line cut by a kill is not a record
            try:
                record = TrialRecord.from_json(line)
            except InvalidInput as exc:
                raise InvalidInput(f"{path} line {n}: {exc}") from None
            if record.trial != len(records) + 1:
                raise InvalidInput(f"{path} line {n} holds trial {record.trial}, expected {len(records) + 1}")
            records.append(record)
    return records


def read_checkpoint(out: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(header, arrays) of ``out/checkpoint.npz``; raises InvalidInput if it is torn or not a checkpoint."""
    path = Path(out) / CHECKPOINT
    raw = read_bytes(path, "checkpoint")  # FileNotFoundError if missing; never through a link
    try:
        _check_npz_sizes(io.BytesIO(raw))
        loaded = np.load(io.BytesIO(raw), allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ValueError(f"it holds a single {type(loaded).__name__}, not an NPZ archive")
        with loaded as npz:
            arrays = {k: npz[k] for k in npz.files}
        header = parse_json(str(arrays.pop("header")), f"{path} header")
    except FileNotFoundError:
        raise
    except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise InvalidInput(
            f"{path} is damaged or not a viapoint checkpoint ({type(exc).__name__}: {exc}); "
            "delete it to restart the run from trial 0"
        ) from None
    if not isinstance(header, dict) or header.get("format") != CHECKPOINT_FORMAT:
        raise InvalidInput(
            f"{path} has checkpoint format {header.get('format') if isinstance(header, dict) else None}"
            f", this viapoint reads format {CHECKPOINT_FORMAT}"
        )
    return header, arrays


def _check_npz_sizes(archive: io.BytesIO) -> None:
    """Raise ValueError for a member whose NPY header claims more than MAX_CHECKPOINT_NUMBERS numbers or
    more bytes than the member holds, before numpy allocates it."""
    if not zipfile.is_zipfile(archive):
        return  # np.load says what it is
    with zipfile.ZipFile(archive) as z:
        for info in z.infolist():
            with z.open(info) as f:
                try:
                    shape, dtype, size = npy_header(f, info.filename)
                except InvalidInput as exc:
                    raise ValueError(str(exc)) from None
            count = size // max(dtype.itemsize, 1)
            if count > MAX_CHECKPOINT_NUMBERS or size > 8 * MAX_CHECKPOINT_NUMBERS:
                raise ValueError(
                    f"{info.filename} claims shape {shape}, over the limit of {limit_text('MAX_CHECKPOINT_NUMBERS')}"
                )
            if size > info.file_size:
                raise ValueError(f"{info.filename} claims shape {shape} ({size} bytes) in {info.file_size} bytes")


def _write_checkpoint(out: Path, run: Run) -> None:
    scalars, arrays = run.learner.state()
    header = {
        "format": CHECKPOINT_FORMAT,
        "learner": scalars,
        "model_fingerprint": run.arm.fingerprint(),
        "teaching_fingerprint": run.teaching.fingerprint(),
    }
    buf = io.BytesIO()
    # numpy's stub takes **arrays as possibly its allow_pickle flag
    np.savez(buf, header=np.array(json.dumps(header)), **arrays)  # type: ignore[arg-type]
    atomic_write_bytes(Path(out) / CHECKPOINT, buf.getvalue())


# -- running ------------------------------------------------------------------------
def learn(
    config: RunConfig,
    out: Path,
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
    workers: int | None = None,
    store: Store = DEFAULT_STORE,
    agent: TrialAgent | None = None,
    polish: TrialAgent | None = None,
) -> Run:
    """Run (or resume) the learning run of ``config`` in folder ``out``.

    ``resume`` continues a run from its checkpoint; the configuration must
    equal the stored one except for the trial budget, and the compiled model
    and the teaching samples must be unchanged. A folder that a killed run
    left before its first checkpoint is restarted from trial 0.
    ``stop_after`` ends this call after that many trials, leaving a resumable run.
    ``workers``, ``store``: see :func:`build` (the run's files depend on neither).
    ``agent``, ``polish``: your own agents (see :func:`build`); the folder's ``agents.json`` names their
    classes, and a resume must give agents of the same classes.
    """
    with _locked_folder(out, resume) as out:
        return _learn(config, out, resume, progress, stop_after, workers, store, agent, polish)


def learn_and_finish(
    config: RunConfig,
    out: Path,
    resume: bool = False,
    progress: bool = True,
    workers: int | None = None,
    store: Store = DEFAULT_STORE,
    agent: TrialAgent | None = None,
    polish: TrialAgent | None = None,
) -> tuple[Run, dict]:
    """:func:`learn`, then :func:`finish_run`, under one lock: (run, summary).

    No other process can change the folder between the last trial and the summary.
    """
    with _locked_folder(out, resume) as out:
        run = _learn(config, out, resume, progress, None, workers, store, agent, polish)
        return run, finish_run(run, out)


@contextlib.contextmanager
def _locked_folder(out, resume: bool):
    """The run folder (:func:`_folder`) with its lock held; a folder created here is removed again
    if the run fails before writing anything but its lock."""
    created = not Path(out).exists()
    out = _folder(out, resume)
    try:
        with RunLock(out):
            yield out
    except BaseException:
        try:
            if created and out.is_dir() and {p.name for p in out.iterdir()} <= {LOCK}:
                (out / LOCK).unlink(missing_ok=True)
                out.rmdir()
        except OSError:  # another process began using it: leave it
            pass
        raise


def _folder(out, resume: bool) -> Path:
    """The run folder, created for a new run; for ``resume`` it must hold a run (checked before locking it,
    so that a wrong --out is left as it was)."""
    out = Path(out)
    if out.exists() and not out.is_dir() and not out.is_symlink():
        raise InvalidInput(f"the run folder {out} is a file, not a folder")
    real_folder(out, create=False)  # a link is refused before anything is written
    if resume and not any(os.path.lexists(out / name) for name in (CHECKPOINT, CONFIG, LOCK)):
        raise InvalidInput(
            f"no run to resume in {out} (no {CHECKPOINT}); start one there without --resume (resume=False from Python)"
        )
    if not resume and out.is_dir() and not any(os.path.lexists(out / name) for name in (CHECKPOINT, CONFIG)):
        # A run killed while it wrote its first file leaves only a stale temporary, which a new run removes.
        stale = {p.name for p in stale_temporaries(out)}
        others = sorted(p.name for p in out.iterdir() if p.name != LOCK and p.name not in stale)
        if others:  # a run would overwrite its summary.json, figures and the like
            raise InvalidInput(
                f"the run folder {out} holds no run but {len(others)} other entries ({others[0]!r} first); "
                "a new run needs a new or empty folder: choose another (--out, or out from Python)"
            )
    return real_folder(out)


def _learn(
    config: RunConfig,
    out: Path,
    resume: bool,
    progress: bool,
    stop_after: int | None,
    workers: int | None = None,
    store: Store = DEFAULT_STORE,
    agent: TrialAgent | None = None,
    polish: TrialAgent | None = None,
) -> Run:
    """:func:`learn` with the lock held."""
    remove_stale_temporaries(out)
    trials_path = out / TRIALS
    has_checkpoint = os.path.lexists(out / CHECKPOINT)
    run = build(config, workers, store, agent=agent, polish=polish)  # a bad value is named before the folder
    if not resume and (has_checkpoint or (os.path.lexists(trials_path) and trials_path.lstat().st_size > 0)):
        raise InvalidInput(
            f"{out} already holds a run; resume it (--resume, or resume=True from Python) or choose another "
            f"folder (--out, or out from Python){_free_sibling(out)}"
        )
    stored = _check_same_config(out, config) if resume and os.path.lexists(out / CONFIG) else None
    given_agents = agent_names(agent, polish)
    if resume and has_checkpoint:
        _check_same_agents(out, given_agents)  # before a checkpoint of other agents is loaded into these
        _restore(run, out)
        budget = config.budget(run.env.K)
        if run.learner.trial > budget:
            raise InvalidInput(
                f"resuming with a budget of {budget} trials: the run in {out} has done {run.learner.trial} "
                "already; give a larger budget (--trials, or the configuration's trials) to continue it"
            )
        if run.learner.converged:  # its budget stays the one it converged under
            log.warning("%s converged at trial %d already: nothing to learn", out, run.learner.trial)
            if stored is not None:
                run = dataclasses.replace(run, config=dataclasses.replace(run.config, trials=stored.trials))
        elif stored is None or stored.trials != config.trials:  # the folder says the budget it runs to
            atomic_write_text(out / CONFIG, to_toml(config))
    elif resume:  # a run killed before its first checkpoint: nothing to keep
        log.warning("%s holds no checkpoint yet (its run was stopped before trial 1): restarting from trial 0", out)
    if run.learner.trial == 0:
        atomic_write_text(out / CONFIG, to_toml(config))
        if given_agents:
            atomic_write_text(out / AGENTS, json.dumps(given_agents, indent=1))
        elif os.path.lexists(out / AGENTS):  # a restart from trial 0 with the configuration's agents
            os.unlink(out / AGENTS)
        atomic_write_bytes(trials_path, b"")
        _write_checkpoint(out, run)
    try:
        _loop(run, out, progress, stop_after)
    finally:
        run.env.close()
    return run


def _free_sibling(out: Path) -> str:
    """A refusal's hint: the first of ``out``-2, ``out``-3, ... that does not exist, or nothing for a root."""
    folder = Path(os.path.abspath(out))
    if not folder.name:
        return ""
    n = 2
    while os.path.lexists(folder.with_name(f"{folder.name}-{n}")):
        n += 1
    sibling = folder.with_name(f"{folder.name}-{n}")
    return f", such as {sibling if Path(out).is_absolute() else os.path.relpath(sibling)}"


def agent_names(agent: TrialAgent | None, polish: TrialAgent | None) -> dict[str, str]:
    """The class names of the agents given in place of the configuration's, by role: without their module,
    which is ``__main__`` in a script and the file's name where it is imported."""
    return {role: type(a).__qualname__ for role, a in (("agent", agent), ("polish", polish)) if a is not None}


def _check_same_agents(out: Path, given: dict[str, str]) -> None:
    """Refuse to resume a run with agents other than those it was learned by (``agents.json``)."""
    stored = (
        parse_json(read_folder_text(out / AGENTS, "agents file"), str(out / AGENTS))
        if os.path.lexists(out / AGENTS)
        else {}
    )
    if not (
        isinstance(stored, dict)
        and all(isinstance(v, str) for v in stored.values())
        and set(stored) <= {"agent", "polish"}
    ):
        raise InvalidInput(f"{out / AGENTS} is damaged: it must map agent and polish to class names")
    if stored == given:
        return

    def named(agents: dict[str, str]) -> str:
        return ", ".join(f"{role}={name}" for role, name in agents.items()) or "the configuration's agents"

    raise InvalidInput(
        f"cannot resume: {out} was learned by {named(stored)}, not {named(given)}; "
        + (
            "resume it from Python, with agents of those classes (viapoint.learn(..., resume=True, "
            + ", ".join(f"{role}=..." for role in stored)
            + "))"
            if stored
            else "resume it without agent= and polish="
        )
    )


def _check_same_config(out: Path, config: RunConfig) -> RunConfig:
    """The configuration stored in ``out``, if it is ``config`` but for the trial budget; else InvalidInput."""
    stored = run_config(out)
    changed = differences(stored, config, skip=("trials",))
    if changed:
        raise InvalidInput(
            f"cannot resume: {out} was started with another configuration; differing fields: " + "; ".join(changed)
        )
    return stored


def _restore(run: Run, out: Path) -> None:
    header, arrays = read_checkpoint(out)
    for key, now, what in (
        ("model_fingerprint", run.arm.fingerprint(), "the compiled arm model"),
        ("teaching_fingerprint", run.teaching.fingerprint(), "the teaching samples"),
    ):
        if header.get(key) != now:
            raise InvalidInput(
                f"--resume: {what} changed since {out} was started "
                f"({key} {str(header.get(key))[:12]} -> {now[:12]}); start a new run"
            )
    try:
        run.learner.load_state(header["learner"], arrays)
    except InvalidInput as exc:
        raise InvalidInput(f"{out / CHECKPOINT}: {exc}; delete it to restart the run from trial 0") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise InvalidInput(
            f"{out / CHECKPOINT} does not fit this run ({type(exc).__name__}: {exc}); "
            "delete it to restart the run from trial 0"
        ) from None
    n = run.learner.trial
    records = read_trials(out, limit=n)
    if len(records) != n:
        raise InvalidInput(f"--resume: {out / TRIALS} holds {len(records)} complete trials, the checkpoint {n}")
    # Trials written after the last checkpoint (a kill in between) are dropped and rerun identically.
    atomic_write_bytes(out / TRIALS, "".join(r.to_json() + "\n" for r in records).encode())


def _loop(run: Run, out: Path, progress: bool, stop_after: int | None) -> None:
    learner, budget = run.learner, run.config.budget(run.teaching.K)
    bar = None
    if progress:
        from tqdm import tqdm

        # disable=None: no bar where stderr is not a terminal, whose log would take every trial's redraw.
        bar = tqdm(total=budget, initial=min(learner.trial, budget), unit="trial", dynamic_ncols=True, disable=None)
    count = 0
    last_checkpoint = time.monotonic()
    try:
        trials = open_regular(out / TRIALS, os.O_WRONLY | os.O_APPEND, what="trials file", single_link=True)
        with os.fdopen(trials, "a") as f:
            while not learner.done(budget) and (stop_after is None or count < stop_after):
                record = learner.step()
                f.write(record.to_json() + "\n")
                f.flush()
                count += 1
                ending = learner.done(budget) or (stop_after is not None and count >= stop_after)
                if ending or time.monotonic() - last_checkpoint >= CHECKPOINT_INTERVAL_S:
                    _write_checkpoint(out, run)
                    last_checkpoint = time.monotonic()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(
                        stage=record.stage,
                        err=f"{record.mean_error_mm:.2f}mm",
                        via=record.n_via,
                        prims=record.n_primitives,
                    )
    finally:
        if bar is not None:
            bar.close()


def is_converged(records: list[TrialRecord], config: RunConfig, teaching: Trajectory) -> bool:
    """Whether the run of ``records`` on ``teaching`` converged (see :func:`viapoint.learning.stages.converged`)."""
    return converged(
        records, config.stages, Yardstick.of(teaching, config.legibility), config.window, len(teaching.strokes)
    )


def finish_run(run: Run, out: Path) -> dict:
    """Write figures, ``final.npz`` and ``summary.json`` of a finished (or stopped) run; return the summary."""
    from viapoint.experiments.summary import run_summary
    from viapoint.media.figures import write_figures, write_final, write_final_ink

    out = Path(out)
    records = read_trials(out)
    if not records:
        raise InvalidInput(f"{out / TRIALS} holds no trials")
    summary = run_summary(records, run.config, run.teaching)
    env, T, last = run.env, run.teaching, records[-1]
    write_figures(T, records, env.replay, run.config, summary, out)
    final = env.replay(last)
    write_final_ink(T, last, final, summary, out)
    plans = [env.planner.plan(T.pen[list(p)], times=T.t[list(p)] - T.t[p[0]]) for p in last.primitives]
    write_final(T, last, final, plans, out)
    atomic_write_text(out / SUMMARY, json.dumps(summary, indent=2))
    return summary


# -- replaying recorded trials: which to show, and their movements ----------------
def trial_movement(env: TrialEnv, record: TrialRecord, caption_text: str | None = None, stages=None):
    """The :class:`~viapoint.media.render.Movement` of a recorded learn trial, replayed on its trial
    environment (deterministic); captioned ``caption_text``, or by :func:`~viapoint.media.render.trial_caption`."""
    from viapoint.media.render import motion_movement, trial_caption

    motion = env.replay(record)
    text = trial_caption(record, stages) if caption_text is None else caption_text
    return motion_movement(motion, env.teaching, text)


def record_duration(env: TrialEnv, record: TrialRecord) -> float:
    """Upper bound [s] of the replayed movement of ``record`` (from its via-point times, without simulating)."""
    t = env.teaching.t
    first = min(p[0] for p in record.primitives)
    last = max(p[-1] for p in record.primitives)
    return float(t[last] - t[first]) + env.arm.timestep


def montage_records(records: list[TrialRecord], stages=None) -> list[tuple[str, TrialRecord]]:
    """The story of Figs. 8-9: first trial, end of stage 1, end of each later stage, final."""
    from viapoint.media.render import stage_text

    picks = [("first trial", records[0])]
    for s in sorted({r.stage for r in records}):
        last = [r for r in records if r.stage == s][-1]
        label = "end of stage 1 (point-to-point)" if s == 1 else f"end of stage {s} ({stage_text(last, stages)})"
        if last is records[-1]:
            label = "final movement"
        picks.append((label, last))
    return picks
