"""Sweeps: a base configuration and axes of fields, expanded to runs and run on all cores or on Ray.

A sweep spec is TOML::

    preset = "paper"             # optional: the base starts from this named configuration
    [base]                       # any RunConfig fields (optional), over the preset
    trials = 300

    [axes]                       # the product of these ...
    seed = [0, 1, 2]
    "teaching.source" = ["a", "l"]

    [[runs]]                     # ... or these listed combinations (not both)
    "teaching.source" = "hello"
    seed = 0

Keys are dotted field paths (``agent.gamma``, ``stages.0.threshold_pct``),
quoted or written as TOML tables. Each run gets a folder ``SWEEP/runs/NAME``
(NAME from its varied fields) and a row in ``SWEEP/results.csv``. The sweep
folder keeps the spec (``sweep.toml``) and every run's resolved configuration
(``sweep.json``); a rerun with another spec into it is refused. A rerun
skips finished runs (those with a ``summary.json``) and resumes unfinished
ones; a failed run is recorded with its error (``error.txt`` in its folder,
the ``error`` column) and does not stop the others.

A run's name is one plain path component (:func:`viapoint.io.safe_component`),
and neither the sweep folder, ``runs/`` nor a run folder may be a symbolic
link: a sweep that finds one is refused before any run, so no run writes
outside the sweep folder.

Backends: ``local`` runs on a process pool of ``jobs`` workers; ``ray``
submits one Ray task per run with one CPU each, to a cluster at an address
or a local Ray instance. A Ray worker that sees the sweep folder (the same
machine or a shared filesystem) writes the run there; one that does not runs
it in a temporary folder and sends the run's files back to the driver.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import itertools
import json
import math
import multiprocessing
import os
import re
import secrets
import signal
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from viapoint.errors import InvalidInput, Terminated
from viapoint.experiments.config import RunConfig, assign, brief, differences, from_data, to_data, to_toml, value_at
from viapoint.experiments.summary import read_summary
from viapoint.io import atomic_write_bytes, atomic_write_text, check_component, read_bytes, real_folder, safe_component
from viapoint.limits import check_at_most
from viapoint.reader import parse_toml, read_json, read_text

SPEC = "sweep.toml"
RESOLVED = "sweep.json"
RESULTS = "results.csv"
ERROR = "error.txt"
RUNS = "runs"
#: Written by the driver; a Ray worker that can read it writes the run folder in place.
TOKEN = ".sweep-token"
BACKENDS = ("local", "ray")
SPEC_KEYS = ("preset", "base", "axes", "runs")
#: Format of sweep.json; another one is refused rather than misread.
SWEEP_FORMAT = 1
#: The outcome columns of results.csv, in order (per-stage columns follow, the error last).
OUTCOMES = (
    "converged",
    "trials",
    "trials_to_one_movement",
    "stage1_end_trial",
    "stage1_end_primitives",
    "final_via",
    "final_primitives",
    "final_mean_error_mm",
    "final_max_error_mm",
    "final_mean_error_pct",
    "final_max_error_pct",
    "legible",
    "speed_minima_first",
    "speed_minima_last",
    "wall_s",
    "cpu_s",
)


@dataclasses.dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: its name, the fields it varies, and its full configuration."""

    name: str
    varied: dict
    config: RunConfig


def run_name(varied: dict) -> str:
    """The folder name of a run that varies ``varied``: one safe path component."""
    parts = []
    for key, value in varied.items():
        short = key.split(".")[-1]
        text = value if isinstance(value, str) else json.dumps(value)
        parts.append(f"{short}-{text}")
    return safe_component("_".join(parts), fallback="base")


def run_folder(sweep: Path, name: str, create: bool = False) -> Path:
    """``sweep/runs/NAME``, checked: ``name`` one plain path component, and no folder from ``sweep`` down to
    the run's a symbolic link (created if ``create``); raises UnsafePath naming what is wrong."""
    check_component(name, "run name")
    return real_folder(Path(sweep) / RUNS / name, within=Path(sweep), create=create)


# -- the spec ---------------------------------------------------------------------
def flatten(table: dict, where: str, prefix: str = "") -> dict:
    """Nested TOML tables as dotted keys: ``{"agent": {"gamma": [..]}}`` -> ``{"agent.gamma": [..]}``."""
    out = {}
    for key, value in table.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            if not value:
                raise InvalidInput(f"{where}: {dotted!r} is an empty table")
            inner = flatten(value, where, dotted)
        else:
            inner = {dotted: value}
        for k, v in inner.items():
            if k in out:  # "agent.gamma" and agent = {gamma = ...}: two spellings of one field
                raise InvalidInput(
                    f"{where}: the field {k!r} is given twice (once as a quoted dotted key, once as a table); keep one"
                )
            out[k] = v
    return out


def base_config(spec: dict, where: str = "sweep spec") -> RunConfig:
    """The spec's base configuration: its preset (or the defaults), then ``[base]``."""
    from viapoint.experiments.presets import preset

    name = spec.get("preset", "default")
    if not isinstance(name, str):
        raise InvalidInput(f"{where}: preset must be a name, got {name!r}")
    try:
        config = preset(name)
    except InvalidInput as exc:
        raise InvalidInput(f"{where}: {exc}") from None
    base = spec.get("base", {})
    if not isinstance(base, dict):
        raise InvalidInput(f"{where}: [base] must be a table of fields, got {base!r}")
    try:
        return assign(config, flatten(base, where))
    except InvalidInput as exc:
        raise InvalidInput(f"{where} [base]: {exc}") from None


def expand(spec: dict, where: str = "sweep spec") -> list[SweepRun]:
    """The runs of a parsed sweep spec; errors name the bad key and value."""
    unknown = sorted(set(spec) - set(SPEC_KEYS))
    if unknown:
        raise InvalidInput(f"{where}: unknown key {unknown[0]!r}; a spec has preset, [base], [axes] or [[runs]]")
    base = base_config(spec, where)
    axes, listed = spec.get("axes"), spec.get("runs")
    if axes is not None and listed is not None:
        raise InvalidInput(f"{where}: give [axes] or [[runs]], not both")
    if axes is not None:
        if not isinstance(axes, dict) or not axes:
            raise InvalidInput(f"{where}: [axes] must name at least one field")
        axes = flatten(axes, where)
        for key, values in axes.items():
            if not isinstance(values, list) or not values:
                raise InvalidInput(f"{where}: axis {key!r} must be a non-empty list of values, got {brief(values)}")
        count = math.prod(len(v) for v in axes.values())  # before a single run is expanded
        check_at_most(
            count,
            "MAX_SWEEP_RUNS",
            f"{where}: the product of the axes' lengths "
            f"({' x '.join(str(len(v)) for v in axes.values())}), a run count of",
        )
        for key, values in axes.items():
            for value in values:  # each value alone first, so an error names its axis
                _assign(base, {key: value}, f"{where}: axis {key!r} value {brief(value)}")
        combos = [dict(zip(axes, values)) for values in itertools.product(*axes.values())]
    elif listed is not None:
        if not isinstance(listed, list) or not listed or not all(isinstance(r, dict) and r for r in listed):
            raise InvalidInput(f"{where}: [[runs]] must list non-empty tables of fields")
        check_at_most(len(listed), "MAX_SWEEP_RUNS", f"{where}: [[runs]] lists a run count of")
        combos = [flatten(r, where) for r in listed]
    else:
        combos = [{}]
    runs: list[SweepRun] = []
    seen: dict[str, dict] = {}  # the combination of each configuration (as TOML)
    for i, combo in enumerate(combos):
        config = _absolute_paths(_assign(base, combo, f"{where}: run {i + 1} {combo}"))
        key = to_toml(config)
        if key in seen:
            raise InvalidInput(f"{where}: duplicate run {combo}: the same configuration as {seen[key]}")
        seen[key] = combo
        runs.append(SweepRun(run_name(combo), combo, config))
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise InvalidInput(
            f"{where}: two runs would share the folder name {next(n for n in names if names.count(n) > 1)!r}"
        )
    return runs


def _assign(config: RunConfig, values: dict, where: str) -> RunConfig:
    try:
        return assign(config, values)
    except InvalidInput as exc:
        raise InvalidInput(f"{where}: {exc}") from None


def _absolute_paths(config: RunConfig) -> RunConfig:
    """Relative model and recording paths made absolute, so a worker anywhere finds them."""
    from viapoint.data.sources import is_recording

    changes: dict[str, Any] = {}
    if config.model != "default" and not Path(config.model).is_absolute():
        changes["model"] = str(Path(config.model).resolve())
    source = config.teaching.source
    if is_recording(source) and not Path(source).is_absolute():
        changes["teaching"] = dataclasses.replace(config.teaching, source=str(Path(source).resolve()))
    return dataclasses.replace(config, **changes) if changes else config


def parse_spec(text: str, where: str = "sweep spec") -> list[SweepRun]:
    # A [[runs]] header per run: too many are refused before the spec is parsed (which costs ~1 ms a table).
    check_at_most(len(re.findall(r"^\s*\[\[\s*runs\s*\]\]", text, re.M)), "MAX_SWEEP_RUNS", f"{where}: a run count of")
    return expand(parse_toml(text, where), where)


def load_spec(path: str | Path) -> tuple[str, list[SweepRun]]:
    """(text, runs) of a sweep spec file, or of the ``sweep.toml`` a sweep folder keeps."""
    path = Path(path)
    if path.is_dir():
        path = path / SPEC
    text = read_text(path, "sweep spec", "MAX_CONFIG_BYTES")
    return text, parse_spec(text, str(path))


def spec_data(runs: list[SweepRun]) -> list[dict]:
    return [{"name": r.name, "varied": r.varied, "config": to_data(r.config)} for r in runs]


def open_sweep(out: Path, text: str, runs: list[SweepRun]) -> None:
    """Store the spec in ``out``, or check that ``out`` already holds this same sweep (naming a difference)."""
    out = Path(out)
    if out.exists() and not out.is_dir() and not out.is_symlink():
        raise InvalidInput(f"--out {out} is a file, not a folder")
    real_folder(out, create=False)
    stored = out / RESOLVED
    if os.path.lexists(stored):
        old_runs = {r["name"]: r for r in read_resolved(out)}
        changed = sweep_differences(old_runs, {r.name: r for r in runs})
        if changed:
            more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
            raise InvalidInput(
                f"{out} holds a different sweep: "
                + "; ".join(changed[:3])
                + more
                + f". Rerun it with its own spec ({out / SPEC}) or choose another --out"
            )
        return
    if out.is_dir() and any(out.iterdir()):
        raise InvalidInput(f"{out} is not empty and holds no sweep ({RESOLVED}); choose another --out")
    real_folder(out)
    atomic_write_text(out / SPEC, text)
    atomic_write_text(stored, json.dumps({"format": SWEEP_FORMAT, "runs": spec_data(runs)}, indent=1))


def sweep_differences(old: dict, new: dict) -> list[str]:
    """Lines naming how two sweeps differ: runs only in one, fields that differ in a shared run."""
    out = []
    for name in (n for n in new if n in old):
        out += [f"run {name}: {d}" for d in differences(old[name]["config"], to_data(new[name].config))]
    out += [f"run {n} is not in the new spec" for n in old if n not in new]
    out += [f"run {n} is new" for n in new if n not in old]
    return out


def read_resolved(out: Path) -> list[dict]:
    """The run entries of ``out/sweep.json`` ({name, varied, config}); raises InvalidInput naming the file
    and the field when it is damaged."""
    path = Path(out) / RESOLVED
    if not os.path.lexists(path):
        raise InvalidInput(f"{out} holds no {RESOLVED}: not a sweep folder")
    data = read_json(path, RESOLVED, follow_links=False)
    if not isinstance(data, dict) or not isinstance(data.get("runs"), list):
        raise InvalidInput(
            f'{path} is damaged: it must be an object with a list "runs"; choose another --out or delete it'
        )
    if data.get("format") != SWEEP_FORMAT:
        raise InvalidInput(f"{path} has sweep format {brief(data.get('format'))}, this viapoint reads {SWEEP_FORMAT}")
    check_at_most(len(data["runs"]), "MAX_SWEEP_RUNS", f"{path}: a run count of")
    for i, r in enumerate(data["runs"]):
        fields = {"name": str, "varied": dict, "config": dict}
        bad = [k for k, kind in fields.items() if not isinstance(r, dict) or not isinstance(r.get(k), kind)]
        if bad:
            raise InvalidInput(f"{path} is damaged: runs.{i}.{bad[0]} must be a {fields[bad[0]].__name__}")
    return data["runs"]


def stored_runs(out: Path) -> list[SweepRun]:
    """The runs a sweep folder was started with (from ``sweep.json``)."""
    path = Path(out) / RESOLVED
    out_runs = []
    for i, r in enumerate(read_resolved(out)):
        try:
            out_runs.append(
                SweepRun(
                    check_component(r["name"], f"{path}: run name"), r["varied"], from_data(RunConfig, r["config"])
                )
            )
        except InvalidInput as exc:
            raise InvalidInput(f"{path}: runs.{i}.config: {exc}") from None
    return out_runs


# -- one run ----------------------------------------------------------------------
def run_one(config_toml: str, folder: str | Path) -> dict:
    """Run (or resume, or skip if finished) one run in ``folder``; returns its outcome row.

    Takes plain data so it can run in another process or on a Ray worker.
    """
    from viapoint.experiments.config import from_toml
    from viapoint.experiments.runs import CHECKPOINT, CONFIG, SUMMARY, finish_run, learn

    folder = Path(folder)
    summary_path = folder / SUMMARY
    if os.path.lexists(summary_path):
        return outcome_row(read_summary(summary_path))
    config = from_toml(config_toml)
    start, cpu = time.perf_counter(), time.process_time()
    resume = os.path.lexists(folder / CHECKPOINT) or os.path.lexists(folder / CONFIG)
    # One process per run: the sweep's pool already fills the cores.
    run = learn(config, folder, resume=resume, progress=False, workers=1)
    summary = finish_run(run, folder)
    summary["wall_s"] = time.perf_counter() - start
    summary["cpu_s"] = time.process_time() - cpu  # below wall_s when the run shares its core
    atomic_write_text(summary_path, json.dumps(summary, indent=2))
    return outcome_row(summary)


def outcome_row(summary: dict) -> dict:
    """A run's outcomes as results.csv columns (see :data:`OUTCOMES`), from its summary."""
    final = summary["final"]
    first = {int(s): t for s, t in summary["stage_first_trial"].items()}
    row = {
        "converged": summary["converged"],
        "trials": summary["trials"],
        "trials_to_one_movement": summary["criteria"]["b_trials_to_one_movement"],
        "stage1_end_trial": first[2] - 1 if 2 in first else None,
        "stage1_end_primitives": summary["stage1_last"]["n_primitives"] if 2 in first else None,
        "final_via": final["n_via"],
        "final_primitives": final["n_primitives"],
        "final_mean_error_mm": final["mean_error_mm"],
        "final_max_error_mm": final["max_error_mm"],
        "final_mean_error_pct": summary["legibility"]["mean_error_pct"],
        "final_max_error_pct": summary["legibility"]["max_error_pct"],
        "legible": summary["legibility"]["legible"],
        "speed_minima_first": summary["first_minima"],
        "speed_minima_last": summary["last_minima"],
        "wall_s": summary.get("wall_s"),
        "cpu_s": summary.get("cpu_s"),
    }
    for s in sorted(first):
        # A stage ended when the next began, or, for the last stage reached, when the run converged.
        ended = first[s + 1] - 1 if s + 1 in first else (summary["trials"] if summary["converged"] else None)
        row[f"stage{s}_end_trial"] = ended
        row[f"stage{s}_end_via"] = summary["stage_end_via"][str(s)] if ended is not None else None
    row["error"] = ""
    return row


def interior_via(row: dict) -> int:
    """Interior via-points of a run's final movement, from its outcome row (``final_via`` counts each
    primitive's end too)."""
    return int(row["final_via"]) - int(row["final_primitives"])


def _guarded(fn, *args) -> dict:
    """``fn(*args)``, or a row recording its error: one failed run does not stop a sweep."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - recorded in the results, the sweep goes on
        return _error_row(f"{type(exc).__name__}: {exc}", traceback.format_exc())


def _error_row(error: str, trace: str = "") -> dict:
    return {"converged": None, "error": error, "traceback": trace or error}


def ray_task(config_toml: str, folder: str, token_path: str, token: str, files: dict) -> tuple[dict, dict | None, str]:
    """One run on a Ray worker: (row, the run's files if they must travel back, this worker's viapoint).

    In place when the worker reads the driver's token (it sees the sweep folder); otherwise in a
    temporary folder seeded with ``files`` (what an unfinished run had), whose files go back.
    """
    import viapoint

    try:
        in_place = Path(token_path).read_text() == token
    except OSError:
        in_place = False
    if in_place:
        return _guarded(run_one, config_toml, folder), None, viapoint.__file__
    with tempfile.TemporaryDirectory(prefix="viapoint-run-") as tmp:
        for name, data in files.items():
            atomic_write_bytes(Path(tmp) / name, data)
        row = _guarded(run_one, config_toml, tmp)
        back = {
            p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file() and not p.name.startswith(".")
        }
    return row, back, viapoint.__file__


#: Files an unfinished run needs to resume elsewhere.
RESUME_FILES = ("config.toml", "trials.jsonl", "checkpoint.npz")


# -- the sweep --------------------------------------------------------------------
def run_sweep(
    runs: list[SweepRun],
    out: Path,
    jobs: int = 1,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
) -> list[dict]:
    """Run every run of a sweep; write ``results.csv``; return its rows (with a ``status`` each).

    ``status`` is "finished" (ran now), "skipped" (finished before) or "failed". A run's ``wall_s``
    and ``cpu_s`` are the wall and CPU time of the call that finished it. Local workers start as
    Python's forkserver does, so a script that calls this needs the ``if __name__ == "__main__":``
    guard.
    """
    from viapoint.experiments.runs import SUMMARY, RunLock, remove_stale_temporaries

    check_backend(backend)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InvalidInput(f"jobs must be a positive integer, got {jobs!r}")
    check_at_most(jobs, "MAX_PROCESSES", "jobs:")
    check_at_most(len(runs), "MAX_SWEEP_RUNS", "a run count of")
    real_folder(Path(out) / RUNS, within=Path(out))  # the sweep folder itself is no link either
    out = Path(out).resolve()
    rows: dict[str, dict] = {}
    keys = list(dict.fromkeys(k for r in runs for k in r.varied))
    values = {r.name: varied_values(r.varied, r.config, keys) for r in runs}  # once: the table is rewritten often
    todo = []
    for r in runs:
        summary = run_folder(out, r.name) / SUMMARY  # every run folder checked before any run starts
        if os.path.lexists(summary):
            rows[r.name] = {**outcome_row(read_summary(summary)), "status": "skipped"}
        else:
            todo.append(r)
    with RunLock(out):  # one driver per sweep folder
        remove_stale_temporaries(out)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(runs), initial=len(rows), unit="run", dynamic_ncols=True, desc="sweep", disable=None)

        def done(name: str, row: dict) -> None:
            folder = out / RUNS / name
            if row.get("error"):
                run_folder(out, name, create=True)
                atomic_write_text(folder / ERROR, row.pop("traceback", row["error"]))
                row["status"] = "failed"
            else:
                (folder / ERROR).unlink(missing_ok=True)
                row["status"] = "finished"
            rows[name] = row
            _write_table(runs, rows, out, keys, values)  # a partial table survives an interrupted sweep
            if bar is not None:
                failed = sum(1 for r in rows.values() if r["status"] == "failed")
                bar.set_postfix(failed=failed, last=name)
                bar.update(1)

        try:
            with _termination_raises():
                if todo and backend == "ray":
                    _run_ray(todo, out, jobs, address, done)
                elif todo:
                    _run_local(todo, out, jobs, done)
        finally:
            if bar is not None:
                bar.close()
    return _write_table(runs, rows, out, keys, values)


@contextlib.contextmanager
def _termination_raises():
    """While the sweep runs, SIGTERM raises :class:`Terminated`, so the cleanup that stops the
    workers runs as it does for Ctrl-C (by default SIGTERM ends the driver at once and leaves its
    workers running, holding their run folders' locks). Only the main thread can set a handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum, frame):
        raise Terminated(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_local(todo: list[SweepRun], out: Path, jobs: int, done: Callable[[str, dict], None]) -> None:
    tasks = {r.name: (to_toml(r.config), str(out / RUNS / r.name)) for r in todo}
    if jobs == 1:
        for name, task in tasks.items():
            done(name, _guarded(run_one, *task))
        return
    with ProcessPoolExecutor(
        max_workers=min(jobs, len(tasks)),
        mp_context=_pool_context(),
        initializer=_end_with_driver,
        initargs=(os.getpid(),),
    ) as pool:
        futures = {pool.submit(_guarded, run_one, *task): name for name, task in tasks.items()}
        try:
            for future in as_completed(futures):
                try:
                    row = future.result()
                except Exception as exc:  # noqa: BLE001 - a worker that died takes only its runs
                    row = _error_row(f"{type(exc).__name__}: {exc}")
                done(futures[future], row)
        except BaseException:
            # An interrupted sweep stops its running runs too (their checkpoints let a rerun resume them):
            # the executor's own shutdown would wait for them, and has no public way to end its workers.
            for f in futures:
                f.cancel()
            for process in list((pool._processes or {}).values()):
                process.terminate()
            raise


#: How often a sweep's worker checks that its driver is alive [s].
DRIVER_POLL_S = 0.5


def _end_with_driver(driver: int) -> None:
    """In a sweep's worker: end the worker once the driver process ``driver`` is gone. A driver killed by
    SIGKILL runs no cleanup, and its workers would go on with their runs, holding their folders' locks (the
    fork server they are forked from lives as long as they do); ended, they leave checkpoints a rerun
    resumes."""

    def alive() -> bool:
        try:
            os.kill(driver, 0)
        except (ProcessLookupError, PermissionError):  # gone, or its number taken by another user's process
            return False
        return True

    def watch():
        while alive():
            time.sleep(DRIVER_POLL_S)
        os._exit(128 + signal.SIGKILL)

    threading.Thread(target=watch, name="viapoint-driver-watch", daemon=True).start()


def _pool_context():
    """Workers forked from a clean server that has imported the learner once.

    Not plain fork: a driver holding threads (Ray's, a progress bar's) must not be forked, and spawn
    would import the learner again in every worker.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(
        [
            "viapoint.experiments.runs",
            "viapoint.experiments.sweep",
            "viapoint.media.figures",
            "matplotlib.backends.backend_agg",
        ]
    )
    return ctx


def source_root() -> str | None:
    """The folder holding this viapoint's package when it runs from a source tree (not site-packages)."""
    import viapoint

    root = Path(viapoint.__file__).resolve().parents[1]
    return None if root.name in ("site-packages", "dist-packages") else str(root)


def start_ray(address: str | None, jobs: int) -> bool:
    """Connect to the Ray cluster at ``address``, or start a local instance of ``jobs`` CPUs.

    Returns whether this call started (and so must shut down) Ray; an initialized Ray is used as it is.
    """
    check_backend("ray", address)
    import ray

    if ray.is_initialized():
        return False
    options: dict[str, Any] = {"include_dashboard": False, "logging_level": "WARNING", "log_to_driver": False}
    try:
        if address:
            ray.init(address=address, **options)
        else:
            ray.init(address="local", num_cpus=jobs, **options)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise InvalidInput(f"cannot reach a Ray cluster at {address!r}: {exc}") from None
    return True


def check_backend(backend: str, address: str | None = None) -> None:
    """Refuse, before any work, a backend that cannot run: unknown, Ray not installed, no cluster at ``address``."""
    if backend not in BACKENDS:
        raise InvalidInput(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if address and backend != "ray":
        raise InvalidInput("--address is for --backend ray")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise InvalidInput("--backend ray needs Ray: pip install 'viapoint[ray]'") from None
        if address:
            _check_reachable(address)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A HOST:PORT that does not answer is an error now (Ray itself retries for minutes)."""
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", ray://... : left to Ray
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise InvalidInput(
            f"cannot reach a Ray cluster at {address!r} ({exc}); start one with "
            "`ray start --head` and pass the address it prints"
        ) from None


def ray_runtime_env() -> dict:
    """Workers import the driver's viapoint when it runs from a source tree (an installed one otherwise)."""
    root = source_root()
    if root is None:
        return {}
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    return {"env_vars": {"PYTHONPATH": path}}


def _run_ray(
    todo: list[SweepRun], out: Path, jobs: int, address: str | None, done: Callable[[str, dict], None]
) -> None:
    started = start_ray(address, jobs)
    import ray

    try:
        token = secrets.token_hex(16)
        atomic_write_text(out / TOKEN, token)
        remote = ray.remote(num_cpus=1, max_retries=0)(ray_task).options(runtime_env=ray_runtime_env())
        refs = {}
        for r in todo:
            folder = out / RUNS / r.name
            files = {n: read_bytes(folder / n, n) for n in RESUME_FILES if os.path.lexists(folder / n)}
            ref = remote.remote(to_toml(r.config), str(folder), str(out / TOKEN), token, files)
            refs[ref] = r.name
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    name = refs.pop(ref)
                    try:
                        row, results, _ = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - a lost worker fails its run, not the sweep
                        row, results = _error_row(f"{type(exc).__name__}: {exc}"), None
                    for fname, data in (results or {}).items():
                        atomic_write_bytes(
                            run_folder(out, name, create=True) / check_component(fname, "file name"), data
                        )
                    done(name, row)
        except BaseException:
            for ref in refs:
                ray.cancel(ref, force=True)
            raise
    finally:
        (out / TOKEN).unlink(missing_ok=True)
        if started:
            ray.shutdown()


# -- results.csv ------------------------------------------------------------------
#: Varied fields whose values are paths: shown as the spec gives them, not as the runs resolve them.
PATH_FIELDS = ("teaching.source", "model")


def varied_values(varied: dict, config: RunConfig, keys) -> dict:
    """A run's value of each of ``keys``, the fields its sweep varies: as its configuration holds it, so
    that ``1`` and ``1.0`` are one value and a ``[[runs]]`` entry that leaves a field out shows the base's
    (a path as the spec gives it; None where the configuration has no such field)."""
    data = to_data(config)
    return {k: varied[k] if k in PATH_FIELDS and k in varied else value_at(data, k) for k in keys}


def _write_table(
    runs: list[SweepRun], rows: dict[str, dict], out: Path, keys: list[str], values: dict[str, dict]
) -> list[dict]:
    """``results.csv`` from the finished ``rows``; ``keys``: the varied fields, ``values``: each run's
    :func:`varied_values` of them."""
    table = [
        {"run": r.name, **{k: _cell(v) for k, v in values[r.name].items()}, **rows[r.name]}
        for r in runs
        if r.name in rows
    ]
    write_results(
        [{k: v for k, v in row.items() if k != "status"} for row in table],
        out / RESULTS,
        first=["run", *keys, *OUTCOMES],
    )
    return table


def _cell(value):
    return value if isinstance(value, (str, int, float, bool)) else json.dumps(value)


def write_results(table: list[dict], path: Path, first: list[str] | tuple[str, ...] = ()) -> None:
    """Rows as CSV (atomic): the ``first`` columns in order, then the others as they appear, ``error`` last."""
    seen = [k for row in table for k in row]
    columns = [k for k in first if k in seen]
    columns += [k for k in dict.fromkeys(seen) if k not in columns and k != "error"]
    columns += ["error"] if "error" in seen else []
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in table:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    atomic_write_text(path, buf.getvalue())
