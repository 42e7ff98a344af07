"""The report of a sweep: the paper's figures across seeds, a table per condition, beside the paper's numbers.

A condition is one combination of the sweep's varied fields other than the
seed (one letter, one criterion, ...); its runs are the seeds. For each
condition the report gives Fig. 7 (stage-1 error) and Fig. 10 (whole-run
error) as the median and interquartile band over its runs, Fig. 11
(via-points needed at the end of each stage) as box plots, and a table row:
how many runs converged, trials to one movement, the end of stage 1, the
final movement, speed minima and how many runs hold each of the paper's
findings (a)-(e). ``report.md`` and ``report.json`` hold the same numbers.
Only finished runs (with a ``summary.json``) enter the numbers; unfinished
and failed runs are counted and named. Run names must be plain folder names
inside the sweep folder, and no run folder or file read may be a symbolic
link: a report reads nothing from outside its sweep folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, differences, value_at
from viapoint.io import atomic_write_text, open_regular, real_folder

REPORT_MD = "report.md"
REPORT_JSON = "report.json"
#: The paper's numbers for its one run on the letter 'a' (Tokunaga & Wada).
PAPER = {
    "stage1_end_trial": 87,  # Fig. 8: stage 1 ends near trial 87 ...
    "stage1_end_primitives": 22,  # ... with 22 primitives
    "final_via": 10,  # Fig. 9: one movement through 10 via-points
    "trials_to_one_movement": 300,  # Fig. 10: about 300 trials in all
    "error_falls": True,  # Fig. 10: the position error falls over the run
    "via_fall_stage_to_stage": True,  # Fig. 11: the via-points needed fall from stage to stage
}
#: The paper's findings checked on each run (see :func:`viapoint.experiments.summary.paper_criteria`).
FINDINGS = {
    "a": "stage-1 error falls at least 2x within 100 trials and stage 1 is left",
    "b": "one movement within 500 trials",
    "c": "at most 12 via-points per stroke at most 4 mm mean error",
    "d": "via-points needed fall from stage to stage",
    "e": "fewer speed minima at the end than at the start",
}


# -- reading a sweep ----------------------------------------------------------------
def load_runs(sweep: Path) -> list[dict]:
    """Every run of a sweep folder: name, varied fields, config, status and, when finished, summary and records.

    Reads ``sweep.json``; a folder without one (a suite) is read from its runs' ``config.toml``, the
    varied fields being those that differ between them.
    """
    from viapoint.experiments.runs import SUMMARY, TRIALS, read_trials, run_config
    from viapoint.experiments.summary import read_summary
    from viapoint.experiments.sweep import ERROR, RESOLVED, RUNS, stored_runs

    sweep = Path(sweep)
    if not sweep.is_dir():
        raise InvalidInput(f"sweep folder not found: {sweep}")
    real_folder(sweep / RUNS, within=sweep, create=False)
    if os.path.lexists(sweep / RESOLVED):
        runs = [(r.name, r.varied, r.config) for r in stored_runs(sweep)]
    else:
        folders = sorted(
            real_folder(p, within=sweep, create=False)
            for p in (sweep / RUNS).glob("*")
            if os.path.lexists(p / "config.toml")
        )
        if not folders:
            raise InvalidInput(f"{sweep} holds neither {RESOLVED} nor run folders under {RUNS}/: not a sweep folder")
        configs = [run_config(p) for p in folders]
        keys = sorted({d.split(":")[0] for c in configs[1:] for d in differences(configs[0], c)})
        runs = [(p.name, {k: value_at(c, k) for k in keys}, c) for p, c in zip(folders, configs)]
    out = []
    for name, varied, config in runs:  # names are plain folder names (checked by stored_runs, or listed)
        folder = real_folder(sweep / RUNS / name, within=sweep, create=False)
        entry = {
            "name": name,
            "varied": varied,
            "config": config,
            "status": "missing",
            "error": None,
            "summary": None,
            "records": None,
        }
        if os.path.lexists(folder / SUMMARY):
            entry.update(status="finished", summary=read_summary(folder / SUMMARY), records=read_trials(folder))
        elif os.path.lexists(folder / ERROR):
            text = _tail(folder / ERROR).strip().splitlines()
            entry.update(status="failed", error=text[-1] if text else "unknown error")
        elif os.path.lexists(folder / TRIALS):
            entry["status"] = "unfinished"
        out.append(entry)
    return out


def _tail(path: Path, size: int = 4096) -> str:
    """The last ``size`` bytes of a file as text (an error's last line; the file may be large or not UTF-8)."""
    with os.fdopen(open_regular(path, what="run error"), "rb") as f:  # never through a link
        f.seek(max(0, f.seek(0, 2) - size))
        return f.read().decode("utf-8", "replace")


def conditions(runs: list[dict]) -> list[tuple[str, dict, list[dict]]]:
    """(label, fields, runs) per combination of the varied fields other than the seed, in sweep order."""
    from viapoint.experiments.sweep import varied_values

    keys = list(dict.fromkeys(k for r in runs for k in r["varied"] if k != "seed"))
    shorts = [k.split(".")[-1] for k in keys]
    names = [s if shorts.count(s) == 1 else k for s, k in zip(shorts, keys)]
    sources = {r["config"].teaching.source for r in runs}
    alone = f"source {next(iter(sources))}" if len(sources) == 1 else "all runs"  # no field but the seed varies
    groups: dict[str, tuple[dict, list]] = {}
    for r in runs:
        fields = varied_values(r["varied"], r["config"], keys)
        label = ", ".join(f"{n} {_text(v)}" for n, v in zip(names, fields.values())) or alone
        groups.setdefault(label, (fields, []))[1].append(r)
    return [(label, fields, members) for label, (fields, members) in groups.items()]


def _text(value) -> str:
    return value if isinstance(value, str) else json.dumps(value)


# -- numbers ----------------------------------------------------------------------
def spread(values) -> dict:
    """Median and quartiles of the values that exist (None where there are none)."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if len(v) == 0:
        return {"n": 0, "median": None, "q25": None, "q75": None, "values": []}
    q25, med, q75 = np.percentile(v, [25, 50, 75])
    return {"n": int(len(v)), "median": float(med), "q25": float(q25), "q75": float(q75), "values": v.tolist()}


def block_curves(series: list[np.ndarray], size: int) -> dict:
    """Per-run block means of ``size`` trials, then median and quartiles over the runs that reach each block."""
    blocks = []
    for s in series:
        n = len(s) // size * size
        blocks.append(np.asarray(s[:n], dtype=float).reshape(-1, size).mean(axis=1) if n else np.array([]))
    length = max((len(b) for b in blocks), default=0)
    trial, med, q25, q75, count = [], [], [], [], []
    for i in range(length):
        v = np.array([b[i] for b in blocks if len(b) > i])
        a, m, c = np.percentile(v, [25, 50, 75])
        trial.append(i * size + (size + 1) / 2)
        med.append(float(m))
        q25.append(float(a))
        q75.append(float(c))
        count.append(int(len(v)))
    return {"block": size, "trial": trial, "median": med, "q25": q25, "q75": q75, "runs": count}


def condition_numbers(label: str, fields: dict, members: list[dict]) -> dict:
    """The table row and the curves of one condition."""
    done = [r for r in members if r["status"] == "finished"]
    window = members[0]["config"].window
    stages = len(members[0]["config"].stages)
    rows = [_run_numbers(r) for r in done]
    stage1 = [r["records"] for r in done]
    findings = {k: sum(1 for r in done if r["summary"]["criteria"][f"{k}_holds"]) for k in FINDINGS}
    return {
        "label": label,
        "fields": fields,
        "runs": len(members),
        "finished": len(done),
        "converged": sum(1 for r in rows if r["converged"]),
        "one_movement": sum(1 for r in rows if r["one_movement"]),
        "legible": sum(1 for r in rows if r["legible"]),
        "unfinished": [r["name"] for r in members if r["status"] in ("unfinished", "missing")],
        "failed": {r["name"]: r["error"] for r in members if r["status"] == "failed"},
        "stages": stages,
        **_stage_names(members[0]["config"]),
        "source": members[0]["config"].teaching.source,
        "threshold_mm": done[0]["summary"]["stage_thresholds_mm"][0] if done else None,
        "trials_to_one_movement": spread(r["trials_to_one_movement"] for r in rows),
        "trials": spread(r["trials"] for r in rows),
        "stage1_end_trial": spread(r["stage1_end_trial"] for r in rows),
        "stage1_end_primitives": spread(r["stage1_end_primitives"] for r in rows),
        "stage_end_via": [spread(r["stage_end_via"][s] for r in rows) for s in range(stages)],
        "final_via": spread(r["final_via"] for r in rows),
        "final_mean_error_mm": spread(r["final_mean_error_mm"] for r in rows),
        "final_max_error_mm": spread(r["final_max_error_mm"] for r in rows),
        "speed_minima_first": spread(r["speed_minima_first"] for r in rows),
        "speed_minima_last": spread(r["speed_minima_last"] for r in rows),
        "wall_s": spread(r["wall_s"] for r in rows),
        "findings_held": findings,
        "fig7": block_curves([np.array([x.mean_error_mm for x in rec if x.stage == 1]) for rec in stage1], window),
        "fig10": block_curves([np.array([x.mean_error_mm for x in rec]) for rec in stage1], window),
    }


def _stage_names(config: RunConfig) -> dict:
    """How the figures name the stages.

    ``stage_counts``: each stage's via-points per primitive and primitives, on two lines ("1 via", "x 30 prim";
    "10 via", "one movement"; or "polish"). ``stage_polish``: which stages are polish stages. ``stage_unit``:
    the samples of a stroke that the count which scales (the primitives, or one movement's via-points) is
    given per, where every stage that scales shares it ("" where none scales or they differ).
    """
    counts = [
        "polish" if s.polish else (f"{s.slots} via\none movement" if s.cap == 1 else f"{s.slots} via\nx {s.cap} prim")
        for s in config.stages
    ]
    scaled = {s.per_samples for s in config.stages if s.per_samples and not s.polish}
    return {
        "stage_counts": counts,
        "stage_polish": [s.polish for s in config.stages],
        "stage_unit": f"per {scaled.pop()} samples of a stroke" if len(scaled) == 1 else "",
    }


def _run_numbers(run: dict) -> dict:
    """One finished run's numbers, from its summary (the same as its results.csv row)."""
    from viapoint.experiments.summary import ended_on_one_movement
    from viapoint.experiments.sweep import outcome_row

    row = outcome_row(run["summary"])
    stages = len(run["config"].stages)
    return {
        **row,
        "name": run["name"],
        "varied": run["varied"],
        "stage_end_via": [row.get(f"stage{s + 1}_end_via") for s in range(stages)],
        "one_movement": ended_on_one_movement(run["summary"]),  # converged or not
    }


# -- writing ----------------------------------------------------------------------
def write_report(sweep: Path, out: Path | None = None) -> dict[str, Path]:
    """Figures, ``report.md`` and ``report.json`` of a sweep folder, into ``out`` (default the folder)."""
    from viapoint.media.sweep_figures import write_sweep_figures

    sweep = Path(sweep)
    out = Path(out) if out is not None else sweep
    runs = load_runs(sweep)
    groups = [condition_numbers(*c) for c in conditions(runs)]
    files = write_sweep_figures(groups, PAPER, out)
    per_run = [
        {k: v for k, v in _run_numbers(r).items() if k != "error"}
        if r["status"] == "finished"
        else {"name": r["name"], "varied": r["varied"], "status": r["status"], "error": r["error"]}
        for r in runs
    ]
    data = {
        "sweep": sweep.resolve().name,
        "runs": len(runs),
        "finished": sum(1 for r in runs if r["status"] == "finished"),
        "converged": sum(g["converged"] for g in groups),
        "failed": sum(len(g["failed"]) for g in groups),
        "paper": PAPER,
        "findings": FINDINGS,
        "conditions": groups,
        "per_run": per_run,
        "figures": {k: p.name for k, p in files.items()},
    }
    atomic_write_text(out / REPORT_JSON, json.dumps(data, indent=1))
    atomic_write_text(out / REPORT_MD, markdown(data))
    return {**files, "report_json": out / REPORT_JSON, "report_md": out / REPORT_MD}


def _iqr(s: dict, fmt: str = ".0f") -> str:
    if not s["n"]:
        return "-"
    med, lo, hi = (format(s[k], fmt) for k in ("median", "q25", "q75"))
    return med if lo == hi else f"{med} [{lo}-{hi}]"


def markdown(data: dict) -> str:
    groups = data["conditions"]
    lines = [
        f"# Sweep {data['sweep']}",
        "",
        f"{data['runs']} runs in {len(groups)} condition{'s' if len(groups) != 1 else ''}: "
        f"{data['finished']} finished, {data['converged']} of them converged; "
        f"{data['failed']} failed, {data['runs'] - data['finished'] - data['failed']} unfinished.",
        "A run converged when its last stage settled under its threshold on one movement per stroke, legible "
        "where its configuration requires it; a run whose budget ran out first did not, even if it ended on one "
        "movement. Trials to one movement are those of the converged runs. Via-points at a stage's end are the "
        "mean over its last window of trials, '-' for a stage the run was still in when it stopped.",
        "Numbers are medians [interquartile range] over each condition's finished runs; the paper's row is "
        "its one run on the letter 'a'.",
        "",
        "## Per condition",
        "",
        "| condition | runs | converged | ended on one movement | legible | trials to one movement "
        "| end of stage 1: trial, primitives | via-points at each stage's end | final via-points "
        "| final mean / max error [mm] | speed minima first -> last | findings a-e held | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in groups:
        via = " -> ".join(_iqr(s, ".1f") if s["n"] else "-" for s in g["stage_end_via"])
        held = " ".join(f"{k} {n}/{g['finished']}" for k, n in g["findings_held"].items())
        lines.append(
            f"| {g['label']} | {g['runs']} | {g['converged']} of {g['finished']} "
            f"| {g['one_movement']} of {g['finished']} | {g['legible']} of {g['finished']} "
            f"| {_iqr(g['trials_to_one_movement'])} "
            f"| {_iqr(g['stage1_end_trial'])}, {_iqr(g['stage1_end_primitives'])} | {via} | {_iqr(g['final_via'])} "
            f"| {_iqr(g['final_mean_error_mm'], '.2f')} / {_iqr(g['final_max_error_mm'], '.2f')} "
            f"| {_iqr(g['speed_minima_first'])} -> {_iqr(g['speed_minima_last'])} | {held} | {_iqr(g['wall_s'])} |"
        )
    p = data["paper"]
    lines.append(
        f"| paper ('a', one run) | 1 | yes | yes | - | about {p['trials_to_one_movement']} "
        f"| {p['stage1_end_trial']}, {p['stage1_end_primitives']} | {p['stage1_end_primitives']} -> ... -> "
        f"{p['final_via']} (falls) | {p['final_via']} | - | many -> few | - | - |"
    )
    lines += ["", "Findings: " + "; ".join(f"({k}) {v}" for k, v in data["findings"].items()) + ".", ""]
    problems = [(g["label"], n, e) for g in groups for n, e in g["failed"].items()]
    unfinished = [n for g in groups for n in g["unfinished"]]
    if problems or unfinished:
        lines += ["## Not in the numbers", ""]
        lines += [f"- {n} ({label}): failed: {e}" for label, n, e in problems]
        lines += [f"- {n}: unfinished (rerun the sweep to complete it)" for n in unfinished]
        lines.append("")
    lines += [
        "## Per run",
        "",
        "| run | converged | ended on one movement | legible | trials | end of stage 1: trial, primitives "
        "| via-points at each stage's end | final via-points | final mean / max error [mm] "
        "| speed minima first -> last | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in data["per_run"]:
        if "converged" not in r:
            lines.append(f"| {r['name']} | {r['status']}{': ' + r['error'] if r['error'] else ''} | | | | | | | | | |")
            continue
        via = " -> ".join("-" if v is None else f"{v:.1f}" for v in r["stage_end_via"])
        s1 = "-" if r["stage1_end_trial"] is None else f"{r['stage1_end_trial']}, {r['stage1_end_primitives']}"
        wall = "-" if r["wall_s"] is None else f"{r['wall_s']:.0f}"
        lines.append(
            f"| {r['name']} | {'yes' if r['converged'] else 'NO'} | {'yes' if r['one_movement'] else 'NO'} "
            f"| {'yes' if r['legible'] else 'NO'} "
            f"| {r['trials']} | {s1} | {via} "
            f"| {r['final_via']} | {r['final_mean_error_mm']:.2f} / {r['final_max_error_mm']:.2f} "
            f"| {r['speed_minima_first']} -> {r['speed_minima_last']} | {wall} |"
        )
    lines += ["", "## Figures", ""]
    lines += [f"![{k}]({v})" for k, v in data["figures"].items()]
    return "\n".join(lines) + "\n"
