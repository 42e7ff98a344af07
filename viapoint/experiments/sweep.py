"""Sweeps: a base configuration and axes of fields, expanded to runs and run on all cores.

A sweep spec is TOML::

    [base]                       # any RunConfig fields (optional)
    trials = 300

    [axes]                       # the product of these ...
    seed = [0, 1, 2]
    "teaching.source" = ["a", "l"]

    [[runs]]                     # ... or these listed combinations (not both)
    "teaching.source" = "hello"
    seed = 0

Each run gets a folder ``SWEEP/runs/NAME`` (NAME from its varied fields) and
a row in ``SWEEP/results.csv``. A rerun skips finished runs (those with a
``summary.json``) and resumes unfinished ones; a failed run is recorded with
its error and does not stop the others.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import re
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, from_data, override, to_data, to_toml
from viapoint.io import atomic_write_text

SPEC = "sweep.toml"
RESULTS = "results.csv"


@dataclasses.dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: its name, the fields it varies, and its full configuration."""

    name: str
    varied: dict
    config: RunConfig


def _value_text(value) -> str:
    """A field value as an override's right-hand side (TOML)."""
    import tomli_w

    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def run_name(varied: dict) -> str:
    parts = []
    for key, value in varied.items():
        short = key.split(".")[-1]
        text = value if isinstance(value, str) else json.dumps(value)
        parts.append(f"{short}-{text}")
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", "_".join(parts)) or "base"


def expand(spec: dict, where: str = "sweep spec") -> list[SweepRun]:
    """The runs of a parsed sweep spec; errors name the bad key."""
    unknown = set(spec) - {"base", "axes", "runs"}
    if unknown:
        raise InvalidInput(f"{where}: unknown section {sorted(unknown)[0]!r}; a spec has [base], [axes] or [[runs]]")
    base = from_data(RunConfig, spec.get("base", {}), "base")
    axes, listed = spec.get("axes"), spec.get("runs")
    if axes is not None and listed is not None:
        raise InvalidInput(f"{where}: give [axes] or [[runs]], not both")
    if axes is not None:
        if not isinstance(axes, dict) or not axes:
            raise InvalidInput(f"{where}: [axes] must name at least one field")
        for key, values in axes.items():
            if not isinstance(values, list) or not values:
                raise InvalidInput(f"{where}: axis {key!r} must be a non-empty list of values")
        combos = [dict(zip(axes, values)) for values in itertools.product(*axes.values())]
    elif listed is not None:
        if not isinstance(listed, list) or not listed or not all(isinstance(r, dict) and r for r in listed):
            raise InvalidInput(f"{where}: [[runs]] must list tables of fields")
        combos = [dict(r) for r in listed]
    else:
        combos = [{}]
    runs, seen = [], {}
    for combo in combos:
        config = override(base, [f"{k}={_value_text(v)}" for k, v in combo.items()])
        key = to_toml(config)
        if key in seen:
            raise InvalidInput(f"{where}: duplicate run {combo} (same configuration as {seen[key]})")
        seen[key] = combo
        runs.append(SweepRun(run_name(combo), combo, config))
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise InvalidInput(f"{where}: two runs would share the folder name {next(n for n in names if names.count(n) > 1)!r}")
    return runs


def load_spec(path: Path) -> tuple[dict, list[SweepRun]]:
    path = Path(path)
    if not path.is_file():
        raise InvalidInput(f"sweep spec not found: {path}")
    try:
        spec = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInput(f"{path} is not valid TOML: {exc}") from None
    return spec, expand(spec, str(path))


# -- running --------------------------------------------------------------------
def run_one(config_toml: str, folder: str) -> dict:
    """Run (or resume, or skip if finished) one run in ``folder``; returns its outcome row.

    Takes plain data so it can run in another process or on a Ray worker.
    """
    from viapoint.experiments.config import from_toml
    from viapoint.experiments.runs import CHECKPOINT, SUMMARY, finish_run, learn

    folder = Path(folder)
    summary_path = folder / SUMMARY
    if summary_path.is_file():
        summary = json.loads(summary_path.read_text())
        return outcome_row(summary, cached=True)
    config = from_toml(config_toml)
    start = time.perf_counter()
    run = learn(config, folder, resume=(folder / CHECKPOINT).is_file(), progress=False)
    summary = finish_run(run, folder)
    summary["wall_s"] = time.perf_counter() - start
    atomic_write_text(summary_path, json.dumps(summary, indent=2))
    return outcome_row(summary, cached=False)


def outcome_row(summary: dict, cached: bool) -> dict:
    final = summary["final"]
    return {
        "converged": summary["converged"],
        "trials": summary["trials"],
        "trials_to_one_movement": summary["trials"] if summary["converged"] else None,
        "stage_first_trial": json.dumps(summary["stage_first_trial"]),
        "final_via": final["n_via"],
        "final_primitives": final["n_primitives"],
        "final_mean_error_mm": final["mean_error_mm"],
        "final_max_error_mm": final["max_error_mm"],
        "speed_minima_first": summary["first_minima"],
        "speed_minima_last": summary["last_minima"],
        "wall_s": summary.get("wall_s"),
        "error": "",
    }


def run_sweep(runs: list[SweepRun], out: Path, jobs: int = 1, progress: bool = True) -> list[dict]:
    """Run every run of a sweep on a local process pool of ``jobs`` workers; write ``results.csv``."""
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    tasks = {r.name: (to_toml(r.config), str(out / "runs" / r.name)) for r in runs}
    rows: dict[str, dict] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(runs), unit="run", dynamic_ncols=True)
    try:
        if jobs <= 1:
            for name, task in tasks.items():
                rows[name] = _guarded(run_one, *task)
                if bar is not None:
                    bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futures = {pool.submit(_guarded, run_one, *task): name for name, task in tasks.items()}
                for future in as_completed(futures):
                    rows[futures[future]] = future.result()
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    table = [{"run": r.name, **{k: _cell(v) for k, v in r.varied.items()}, **rows[r.name]} for r in runs]
    write_results(table, out / RESULTS)
    return table


def _guarded(fn, *args) -> dict:
    """``fn(*args)``, or a row recording its error: one failed run does not stop a sweep."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - recorded in the results, the sweep goes on
        return {"converged": None, "error": f"{type(exc).__name__}: {exc}"}


def _cell(value):
    return value if isinstance(value, (str, int, float, bool)) else json.dumps(value)


def write_results(table: list[dict], path: Path) -> None:
    columns: list[str] = []
    for row in table:
        columns += [k for k in row if k not in columns]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns)
    writer.writeheader()
    for row in table:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    atomic_write_text(path, buf.getvalue())


def spec_data(runs: list[SweepRun]) -> list[dict]:
    return [{"name": r.name, "varied": r.varied, "config": to_data(r.config)} for r in runs]
