"""Agents side by side on the same cases, seeds and trial budgets: the learner against the baselines.

The default learner runs first, on every case and seed, and stops when it converges. Every other agent
(a preset: ``paper``, ``random``, ``cma``, ``cma_count``, ``ppo``) then gets, on the same case and seed,
the learner's trial count as its budget, and the baselines of a given count (``random``, ``cma``,
``ppo``) the learner's final interior via-point count as that count: information the learner had to
find itself. With ``budget``, every agent, the learner included, also runs at that one fixed budget.

Each run is an ordinary run folder (``report``, ``render`` read it), in one sweep folder per
budget: ``reference/`` (the learner), ``equal/`` and ``fixed_N/``. The tables give per case and agent
the final mean and max error, the interior via-points, legibility, the trials to the first legible
movement of one primitive per stroke and the wall time; the figure the best mean error so far of such
movements against trials, median and interquartile band over seeds, one line per agent.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, TeachingConfig, preset
from viapoint.experiments.suite import suite_runs
from viapoint.experiments.sweep import SweepRun, interior_via, run_folder, run_sweep, write_results
from viapoint.io import atomic_write_text
from viapoint.learning.stages import Legibility, Yardstick, one_movement

#: The agent every budget is measured on.
REFERENCE = "default"
#: The agents of a comparison by default (presets).
AGENTS = ("default", "paper", "random", "cma", "cma_count", "ppo")
#: The baselines that are given the learner's count of points.
GIVEN_COUNT = ("random", "cma", "ppo")
#: The comparison's cases: 'a' and five other letters, three words, three LASA shapes.
CASES = ("a", "b", "e", "m", "s", "z", "nun", "sun", "mix", "lasa:Sshape", "lasa:GShape", "lasa:Worm")
#: Cases nobody tuned on (compare seeds 100 and above on them).
HELD_OUT = ("k", "moon", "lasa:Angle:3")


def check_agents(agents) -> list[str]:
    """The agents as a list, each a preset, none twice."""
    from viapoint.experiments.config import PRESETS

    agents = list(agents)
    for i, name in enumerate(agents):
        if name not in PRESETS:
            raise InvalidInput(f"unknown agent {name!r}: an agent is a preset, one of {sorted(PRESETS)}")
        if name in agents[:i]:
            raise InvalidInput(f"agent {name!r} is given twice; give each agent once")
    if not agents:
        raise InvalidInput("a comparison needs at least one agent")
    return agents


def _varied(run: SweepRun, agent: str) -> dict:
    return {"agent": agent, **run.varied}


def _agent_runs(reference: list[SweepRun], rows: list[dict], agents, trials: int | None) -> list[SweepRun]:
    """Every agent's run per reference run: the reference's trial count (or ``trials``) as its budget."""
    out = []
    for ref, row in zip(reference, rows):
        if row.get("error") or row.get("trials") is None:
            continue  # no budget to give: the reference run failed (its row says why)
        interior = interior_via(row)
        for agent in agents:
            base = preset(agent)
            config = dataclasses.replace(
                base,
                seed=ref.config.seed,
                teaching=ref.config.teaching,
                trials=int(row["trials"]) if trials is None else int(trials),
            )
            if agent in GIVEN_COUNT:
                config = dataclasses.replace(config, baseline=dataclasses.replace(config.baseline, points=interior))
            name = f"{agent}_{ref.name}"
            out.append(SweepRun(name, _varied(ref, agent), config))
    return out


def run_comparison(
    sources,
    seeds,
    out: Path,
    agents=AGENTS,
    jobs: int = 2,
    budget: int | None = None,
    progress: bool = True,
) -> list[dict]:
    """Run the comparison (see the module) into ``out``; write its tables and figure; return its rows."""
    agents = check_agents(agents)
    out = Path(out)
    reference = suite_runs(sources, seeds, preset(REFERENCE))
    ref_rows = run_sweep(reference, out / "reference", jobs=jobs, progress=progress)
    equal = _agent_runs(reference, ref_rows, [a for a in agents if a != REFERENCE], None)
    # (budget label, sweep folder, runs); a fixed budget's folder names it, so another budget never reuses its runs
    phases: list[tuple[str, str, list[SweepRun]]] = [("equal", "reference", reference), ("equal", "equal", equal)]
    if budget is not None:
        phases.append((f"fixed {budget}", f"fixed_{budget}", _agent_runs(reference, ref_rows, agents, budget)))
    rows: list[dict] = []
    for label, folder, runs in phases:
        table = ref_rows if folder == "reference" else run_sweep(runs, out / folder, jobs=jobs, progress=progress)
        for run, row in zip(runs, table):
            agent = REFERENCE if folder == "reference" else run.varied["agent"]
            rows.append(_row(label, agent, run, row, out / folder))
    curve_keys = ("curve", "curve_any_count")
    write_results(
        [{k: v for k, v in r.items() if k not in curve_keys} for r in rows], out / "compare.csv", first=COLUMNS
    )
    atomic_write_text(out / "compare.md", markdown(rows))
    from viapoint.media.sweep_figures import write_comparison_figure

    for label in dict.fromkeys(r["budget"] for r in rows):
        name = "compare_equal.png" if label == "equal" else f"compare_fixed_{budget}.png"
        write_comparison_figure([r for r in rows if r["budget"] == label], out / name, budget_text(label))
    curves = [{k: r[k] for k in ("budget", "agent", "source", "seed", *curve_keys)} for r in rows if "curve" in r]
    atomic_write_text(out / "curves.json", json.dumps(curves))
    return rows


def budget_text(label: str) -> str:
    """A budget label ("equal", "fixed N") in words."""
    if label == "equal":
        return "the learner's trial count"
    return f"one fixed budget of {label.split()[-1]} trials"


COLUMNS = (
    "budget",
    "agent",
    "source",
    "seed",
    "converged",
    "legible",
    "trials",
    "interior_via",
    "final_mean_error_mm",
    "final_max_error_mm",
    "final_mean_error_pct",
    "final_max_error_pct",
    "trials_to_legible",
    "best_mean_error_mm",
    "wall_s",
    "cpu_s",
)


def _row(label: str, agent: str, run: SweepRun, row: dict, sweep: Path) -> dict:
    """One run's comparison row, with its best-so-far curve and trials to legibility from its trials."""
    entry = {
        "budget": label,
        "agent": agent,
        "source": run.varied["teaching.source"],
        "seed": run.config.seed,
        "error": row.get("error") or "",
    }
    if entry["error"]:
        return entry
    outcomes = ("converged", "legible", "trials", "final_mean_error_mm", "final_max_error_mm")
    for key in (*outcomes, "final_mean_error_pct", "final_max_error_pct", "wall_s", "cpu_s"):
        entry[key] = row.get(key)
    entry["interior_via"] = interior_via(row)
    entry.update(_curve(run, run_folder(sweep, run.name)))
    return entry


def _curve(run: SweepRun, folder: Path) -> dict:
    """From a run's trials: the running best mean error [mm] of trials of one primitive per stroke with at most
    the run's final count of interior via-points (``curve``; None before the first), the same of any count
    (``curve_any_count``: the learner's one-movement stage starts with more points than its polish leaves),
    and the first legible such trial of any count."""
    from viapoint.experiments.runs import read_trials

    records = read_trials(folder)
    yardstick, strokes = _judge(run.config.teaching, run.config.model, run.config.legibility)
    final = records[-1].interior_via
    best = {"curve": np.inf, "curve_any_count": np.inf}
    curves: dict[str, list] = {k: [] for k in best}
    first = None
    for r in records:
        if one_movement(r, strokes):
            best["curve_any_count"] = min(best["curve_any_count"], r.mean_error_mm)
            if r.interior_via <= final:
                best["curve"] = min(best["curve"], r.mean_error_mm)
            if first is None and yardstick.legible(r):
                first = r.trial
        for k, v in best.items():
            curves[k].append(v if np.isfinite(v) else None)
    low = best["curve"]
    return {"trials_to_legible": first, "best_mean_error_mm": None if not np.isfinite(low) else low, **curves}


@functools.cache
def _judge(teaching: TeachingConfig, model: str, legibility: Legibility) -> tuple[Yardstick, int]:
    """The yardstick and stroke count of a placed teaching trajectory, once per case (every agent and
    budget of a case shares it)."""
    from viapoint.experiments.runs import placed_teaching
    from viapoint.physics.arm import load_arm

    config = RunConfig(teaching=teaching, model=model)
    placed = placed_teaching(config, load_arm(config.model_path))
    return Yardstick.of(placed, legibility), len(placed.strokes)


def _median(values) -> float | None:
    values = [float(v) for v in values if v is not None]
    return float(np.median(values)) if values else None


def summarize(rows: list[dict]) -> list[dict]:
    """Per budget, case and agent: medians over seeds, and counts of converged and legible runs."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["budget"], r["source"], r["agent"]), []).append(r)
    out = []
    for (budget, source, agent), runs in groups.items():
        done = [r for r in runs if not r.get("error")]
        out.append(
            {
                "budget": budget,
                "source": source,
                "agent": agent,
                "runs": len(runs),
                "failed": len(runs) - len(done),
                "converged": sum(bool(r.get("converged")) for r in done),
                "legible": sum(bool(r.get("legible")) for r in done),
                **{
                    key: _median(r.get(key) for r in done)
                    for key in (
                        "trials",
                        "interior_via",
                        "final_mean_error_mm",
                        "final_max_error_mm",
                        "trials_to_legible",
                        "wall_s",
                        "cpu_s",
                    )
                },
                "never_legible": sum(r.get("trials_to_legible") is None for r in done),
            }
        )
    return out


def overall(rows: list[dict]) -> list[dict]:
    """Per budget and agent, over every case and seed: runs converged and legible, and its final mean error
    and interior via-points against the learner's on the same case and seed (median ratio, share lower)."""
    learner = {
        (r["source"], r["seed"]): r
        for r in rows
        if r["agent"] == REFERENCE and r["budget"] == "equal" and not r["error"]
    }
    out = []
    for budget in dict.fromkeys(r["budget"] for r in rows):
        for agent in dict.fromkeys(r["agent"] for r in rows if r["budget"] == budget):
            runs = [r for r in rows if r["budget"] == budget and r["agent"] == agent]
            done = [r for r in runs if not r["error"]]
            paired = [(r, learner[(r["source"], r["seed"])]) for r in done if (r["source"], r["seed"]) in learner]
            ratios = [r["final_mean_error_mm"] / ref["final_mean_error_mm"] for r, ref in paired]
            out.append(
                {
                    "budget": budget,
                    "agent": agent,
                    "runs": len(runs),
                    "failed": len(runs) - len(done),
                    "legible": sum(bool(r.get("converged")) and bool(r.get("legible")) for r in done),
                    "median_mean_ratio": _median(ratios),
                    "lower_mean": sum(x < 1 for x in ratios),
                    "fewer_via": sum(r["interior_via"] < ref["interior_via"] for r, ref in paired),
                    "more_via": sum(r["interior_via"] > ref["interior_via"] for r, ref in paired),
                    "paired": len(paired),
                    "trials_to_legible": _median(r.get("trials_to_legible") for r in done),
                }
            )
    return out


def overall_markdown(rows: list[dict]) -> str:
    """:func:`overall` as a table."""
    lines = [
        "| budget | agent | runs | converged and legible | mean error / learner's, median | lower mean error "
        "| fewer / more interior via-points | trials to legible, median |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for o in overall(rows):
        failed = f" ({o['failed']} failed)" if o["failed"] else ""
        lines.append(
            f"| {budget_text(o['budget'])} | {o['agent']} | {o['runs']}{failed} | {o['legible']} "
            f"| {_cell(o['median_mean_ratio'])} | {o['lower_mean']} of {o['paired']} "
            f"| {o['fewer_via']} / {o['more_via']} | {_cell(o['trials_to_legible'], 0)} |"
        )
    return "\n".join(lines) + "\n"


def _cell(value, digits: int = 2) -> str:
    if value is None:
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) and digits else f"{value:.0f}"


def markdown(rows: list[dict]) -> str:
    """One table per budget and case: an agent per row, medians over its seeds."""
    lines = ["## Over all cases and seeds\n", overall_markdown(rows)]
    summary = summarize(rows)
    for budget in dict.fromkeys(s["budget"] for s in summary):
        cases = list(dict.fromkeys(s["source"] for s in summary if s["budget"] == budget))
        lines.append(f"## Budget: {budget_text(budget)}\n")
        for source in cases:
            lines += [
                f"### {source}\n",
                "| agent | runs | converged | legible | trials | interior via-points | mean / max error [mm] "
                "| trials to legible | wall [s] | CPU [s] |",
                "|---|---|---|---|---|---|---|---|---|---|",
            ]
            for s in summary:
                if s["budget"] != budget or s["source"] != source:
                    continue
                never = f" ({s['never_legible']} never)" if s["never_legible"] else ""
                failed = f" ({s['failed']} failed)" if s["failed"] else ""
                lines.append(
                    f"| {s['agent']} | {s['runs']}{failed} "
                    f"| {s['converged']} | {s['legible']} | {_cell(s['trials'], 0)} | {_cell(s['interior_via'], 0)} "
                    f"| {_cell(s['final_mean_error_mm'])} / {_cell(s['final_max_error_mm'])} "
                    f"| {_cell(s['trials_to_legible'], 0)}{never} | {_cell(s['wall_s'], 0)} "
                    f"| {_cell(s['cpu_s'], 1)} |"
                )
            lines.append("")
    lines.append(
        "Medians over seeds. Trials to legible: the first trial of one primitive per stroke that is legible "
        "(never: runs without one). A baseline's final movement is its best, replayed; "
        "random, cma and ppo were given the learner's final count of interior via-points. Wall and CPU: per "
        "run; runs reuse primitives that earlier runs left in the primitive store unless they ran with "
        "VIAPOINT_PRIMITIVE_CACHE=off, so times compare only within a comparison run that way, and there the "
        "CPU times, since runs at once share the machine's cores.\n"
    )
    return "\n".join(lines)
