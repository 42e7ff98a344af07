"""The handwriting suite: letters, words and LASA shapes over seeds, each learner run beside greedy extraction.

For every run the table gives: converged, trials, via-points, the learner's
final mean and max error (in mm and as a percentage of the letter size),
whether it is legible, the greedy extraction's errors with the same number
of interior via-points (Wada & Kawato insertion on the same teaching
trajectory, scored by the same trial environment), their ratios, how many
interior via-points greedy extraction needs to be legible, whether learning
degraded within a stage, and the wall time.
"""

from __future__ import annotations

import dataclasses
import json
import os
import string
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, TeachingConfig, brief, from_toml, to_toml
from viapoint.experiments.sweep import SweepRun, interior_via, run_folder, run_name, run_sweep, write_results
from viapoint.io import atomic_write_text
from viapoint.learning.stages import Yardstick
from viapoint.limits import check_at_most
from viapoint.reader import read_json

LETTERS = tuple(string.ascii_lowercase)
#: Ten words of 3 to 7 letters: flat ones ('nun', 'mix', 'sun', 'minimum') and tall ones.
WORDS = ("nun", "mix", "sun", "wave", "hello", "quick", "brown", "jumps", "brave", "minimum")
#: Two phrases: spaces are pen lifts with a word gap.
PHRASES = ("hello world", "quick brown fox")
LASA = ("lasa:Sshape", "lasa:GShape", "lasa:NShape", "lasa:Worm", "lasa:heee", "lasa:Leaf_1")
#: Source groups the suite command names: ``letters``, ``words``, ``phrases``, ``lasa`` (the six above) and
#: ``lasa:all`` (all 30 shapes).
GROUPS = {"letters": LETTERS, "words": WORDS, "phrases": PHRASES, "lasa": LASA}
#: Trials over which "learning does not degrade" is checked within a stage.
DEGRADE_WINDOW = 50
#: Most interior via-points greedy extraction is given to become legible.
GREEDY_LIMIT = 200


def expand_sources(sources) -> list[str]:
    """Sources with group names (:data:`GROUPS`, ``lasa:all``) replaced by their members."""
    from viapoint.data import lasa

    out: list[str] = []
    for source in sources:
        if source == "lasa:all":
            out.extend(f"lasa:{shape}" for shape in lasa.shapes())
        else:
            out.extend(GROUPS.get(source, (source,)))
    return out


def suite_runs(sources, seeds, base: RunConfig) -> list[SweepRun]:
    """One run per source and seed; a source or seed given twice is refused (it would run once and be
    reported twice)."""
    sources, seeds = list(sources), list(seeds)
    if not sources or not seeds:
        raise InvalidInput(f"a suite needs at least one source and one seed, got {len(sources)} and {len(seeds)}")
    check_at_most(
        len(sources) * len(seeds), "MAX_SWEEP_RUNS", f"{len(sources)} sources x {len(seeds)} seeds: a run count of"
    )
    canonical = [_canonical(s) for s in sources]
    for values, what, shown in ((canonical, "source", sources), (seeds, "seed", seeds)):
        twice = next((i for i, v in enumerate(values) if v in values[:i]), None)
        if twice is not None:
            first = values.index(values[twice])
            same = "" if shown[first] == shown[twice] else f" (as {shown[first]!r} and {shown[twice]!r})"
            raise InvalidInput(f"{what} {brief(shown[twice])} is given twice{same}; give each {what} once")
    runs = []
    for source in sources:
        for seed in seeds:
            config = dataclasses.replace(base, seed=seed, teaching=dataclasses.replace(base.teaching, source=source))
            varied = {"teaching.source": source, "seed": seed}
            runs.append(SweepRun(run_name(varied), varied, config))
    return runs


def _canonical(source: str) -> str:
    """A source as one run would learn it: a LASA prefix in lower case, its default demonstration named."""
    from viapoint.data.sources import check_source, is_lasa

    source = check_source(source)
    return f"{source}:0" if is_lasa(source) and source.count(":") == 1 else source


def greedy_extraction(env, config: RunConfig, min_via: int, limit: int):
    """Greedy extraction on ``env``'s teaching trajectory from 0 interior via-points to ``min_via`` or more,
    until it is legible (by ``config``'s legibility rule) and under the last stage's threshold (the
    learner's acceptance), or has ``limit`` points.

    Returns (extraction, legible_via, accepted_via): the first count legible by the rule, and the first
    the learner would accept (legible and under the threshold); None where ``limit`` points are not enough.
    """
    from viapoint.learning.extract import extract

    yardstick = Yardstick.of(env.teaching, config.legibility)
    limit = min(limit, int(env.teaching.pen_down.sum()) - 2 * len(env.strokes))  # every pen-down sample
    threshold_mm = yardstick.threshold_mm(config.stages[-1])
    ex = extract(
        env,
        max_via=limit,
        threshold_mm=min(yardstick.rule.mean_pct / 100 * yardstick.letter_size_mm, threshold_mm),
        max_threshold_mm=yardstick.rule.max_pct / 100 * yardstick.letter_size_mm,
        min_via=min(min_via, limit),
    )
    errors = list(zip(ex.counts.tolist(), ex.mean_error_mm.tolist(), ex.max_error_mm.tolist()))
    legible = [c for c, m, x in errors if yardstick.legible_errors(m, x)]
    accepted = [c for c, m, x in errors if yardstick.legible_errors(m, x) and m < threshold_mm]
    return ex, (legible[0] if legible else None), (accepted[0] if accepted else None)


def greedy_curve(config_toml: str, min_via: int, limit: int) -> dict:
    """:func:`greedy_extraction` on a run's teaching trajectory, as JSON-able curves and counts."""
    from viapoint.experiments.runs import replay_env

    config = from_toml(config_toml)
    env = replay_env(config)
    yardstick = Yardstick.of(env.teaching, config.legibility)
    start = time.perf_counter()
    ex, legible_via, accepted_via = greedy_extraction(env, config, min_via, limit)
    return {
        "counts": ex.counts.tolist(),
        "mean": ex.mean_error_mm.tolist(),
        "max": ex.max_error_mm.tolist(),
        "legible_via": legible_via,
        "accepted_via": accepted_via,
        "letter_size_mm": yardstick.letter_size_mm,
        "strokes": int(len(env.strokes)),
        "K": int(env.K),
        "wall_s": time.perf_counter() - start,
    }


def degradation(records) -> float:
    """Worst ratio, over stages, of the last ``DEGRADE_WINDOW``-trial mean error to the stage's best such mean."""
    worst = 1.0
    for stage in sorted({r.stage for r in records}):
        err = np.array([r.mean_error_mm for r in records if r.stage == stage])
        w = min(DEGRADE_WINDOW, len(err))
        means = np.convolve(err, np.ones(w) / w, mode="valid")
        worst = max(worst, float(means[-1] / means.min()))
    return worst


def run_suite(
    sources,
    seeds,
    out: Path,
    base: RunConfig | None = None,
    jobs: int = 2,
    progress: bool = True,
    greedy_limit: int = GREEDY_LIMIT,
) -> list[dict]:
    """Run the learner on every source and seed, then greedy extraction per source; write the tables."""
    from viapoint.experiments.runs import read_trials

    out = Path(out)
    runs = suite_runs(sources, seeds, RunConfig() if base is None else base)
    table = run_sweep(runs, out, jobs=jobs, progress=progress)
    # Greedy, once per source, up to the largest interior count any seed ended with.
    need: dict[str, int] = {}
    for run, row in zip(runs, table):
        if row.get("final_via"):
            strokes = row["final_primitives"]
            need[run.varied["teaching.source"]] = max(
                need.get(run.varied["teaching.source"], 0), int(row["final_via"]) - int(strokes)
            )
    cache_path = out / "greedy.json"
    cache = _read_greedy(cache_path) if os.path.lexists(cache_path) else {}
    todo = {
        s: n
        for s, n in need.items()
        if s not in cache or "accepted_via" not in cache[s] or cache[s]["counts"][-1] < min(n, greedy_limit)
    }
    configs = {r.varied["teaching.source"]: r.config for r in runs}
    with ProcessPoolExecutor(max_workers=max(1, min(jobs, len(todo)))) as pool:
        futures = {s: pool.submit(greedy_curve, to_toml(configs[s]), n, greedy_limit) for s, n in todo.items()}
        for s, f in futures.items():
            cache[s] = f.result()
    atomic_write_text(cache_path, json.dumps(cache, indent=1))
    rows = []
    for run, row in zip(runs, table):
        source = run.varied["teaching.source"]
        entry = {
            "source": source,
            "seed": run.config.seed,
            **{
                k: row.get(k)
                for k in (
                    "converged",
                    "trials",
                    "final_via",
                    "final_primitives",
                    "final_mean_error_mm",
                    "final_max_error_mm",
                    "final_mean_error_pct",
                    "final_max_error_pct",
                    "legible",
                    "wall_s",
                    "error",
                )
            },
        }
        if row.get("final_via") and source in cache:
            g = cache[source]
            interior = interior_via(row)
            i = min(int(np.searchsorted(g["counts"], interior)), len(g["counts"]) - 1)
            entry.update(
                interior_via=interior,
                greedy_legible_via=g["legible_via"],
                greedy_accepted_via=g["accepted_via"],
                greedy_mean_mm=g["mean"][i],
                greedy_max_mm=g["max"][i],
                ratio_mean=row["final_mean_error_mm"] / g["mean"][i],
                ratio_max=row["final_max_error_mm"] / g["max"][i],
                degradation=degradation(read_trials(run_folder(out, run.name))),
            )
        rows.append(entry)
    write_results(rows, out / "suite.csv")
    atomic_write_text(out / "suite.md", markdown(rows) + "\n" + outcome_lines(outcomes(rows)))
    return rows


#: The outcome rules: share of runs converged and legible, the learner's mean error against greedy's with
#: the same points (median, worst), its max error against greedy's, and degradation within a stage.
RULES = {
    "converged_and_legible": 0.95,
    "median_ratio_mean": 1.0,
    "worst_ratio_mean": 1.25,
    "worst_ratio_max": 1.5,
    "worst_degradation": 1.25,
}


def outcomes(rows: list[dict]) -> dict:
    """The suite's numbers for :data:`RULES`, and via-point economy: runs whose learner used no more interior
    via-points than greedy extraction needs to be legible by the rule, and than it needs to meet the learner's
    own acceptance (legible and under the last stage's threshold, a percentage of the letter height)."""
    done = [r for r in rows if not r.get("error") and "ratio_mean" in r]
    good = [r for r in rows if not r.get("error") and r.get("converged") and r.get("legible")]
    economy = [r for r in done if r.get("greedy_legible_via") is None or r["interior_via"] <= r["greedy_legible_via"]]
    accepted = [
        r for r in done if r.get("greedy_accepted_via") is None or r["interior_via"] <= r["greedy_accepted_via"]
    ]
    return {
        "runs": len(rows),
        "converged_and_legible": len(good) / max(len(rows), 1),
        "median_ratio_mean": float(np.median([r["ratio_mean"] for r in done])) if done else None,
        "worst_ratio_mean": max((r["ratio_mean"] for r in done), default=None),
        "worst_ratio_max": max((r["ratio_max"] for r in done), default=None),
        "worst_degradation": max((r["degradation"] for r in done), default=None),
        "no_more_via_than_greedy_needs": len(economy) / max(len(done), 1),
        "no_more_via_than_greedy_accepted": len(accepted) / max(len(done), 1),
    }


def outcome_lines(numbers: dict) -> str:
    """The outcome numbers as Markdown lines, each rule with its bound and whether it holds."""
    lines = [f"{numbers['runs']} runs."]
    for name, bound in RULES.items():
        value = numbers[name]
        if value is None:
            lines.append(f"- {name}: no finished run")
            continue
        holds = value >= bound if name == "converged_and_legible" else value <= bound
        lines.append(
            f"- {name}: {value:.3f} ({'holds' if holds else 'FAILS'}: "
            f"{'at least' if name == 'converged_and_legible' else 'at most'} {bound})"
        )
    lines.append(
        f"- no more interior via-points than greedy extraction needs to be legible: "
        f"{numbers['no_more_via_than_greedy_needs']:.0%} of runs"
    )
    lines.append(
        f"- no more interior via-points than greedy extraction needs to meet the learner's acceptance "
        f"(legible and under the last stage's threshold): {numbers['no_more_via_than_greedy_accepted']:.0%} of runs"
    )
    return "\n".join(lines) + "\n"


def _read_greedy(path: Path) -> dict:
    """greedy.json, each source's curve checked: a damaged entry is computed again, not trusted."""
    data = read_json(path, "greedy.json", follow_links=False)
    if not isinstance(data, dict):
        raise InvalidInput(f"{path} is damaged: it must be an object of curves by source; delete it")
    keep = {}
    for source, g in data.items():
        lists: list[Any] = [g.get(k) for k in ("counts", "mean", "max")] if isinstance(g, dict) else [None]
        if all(isinstance(v, list) and v and len(v) == len(lists[0]) for v in lists) and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for v in lists for x in v
        ):
            keep[source] = g
    return keep


def markdown(rows: list[dict]) -> str:
    lines = [
        "| source | seed | converged | legible | trials | via-points (interior) | greedy's for legible / accepted "
        "| learner mean / max [mm] | of letter size [%] | greedy mean / max [mm] | ratio mean / max "
        "| degradation | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['source']} | {r['seed']} | error: {r['error']} | | | | | | | | | | |")
            continue
        g = f"{r['greedy_mean_mm']:.2f} / {r['greedy_max_mm']:.2f}" if "greedy_mean_mm" in r else "-"
        ratio = f"{r['ratio_mean']:.2f} / {r['ratio_max']:.2f}" if "ratio_mean" in r else "-"
        needed = " / ".join(
            str(v) if v is not None else f"over {GREEDY_LIMIT}"
            for v in (r.get("greedy_legible_via"), r.get("greedy_accepted_via"))
        )
        lines.append(
            f"| {r['source']} | {r['seed']} | {'yes' if r['converged'] else 'NO'} | {'yes' if r['legible'] else 'NO'} "
            f"| {r['trials']} | {r['final_via']} ({r.get('interior_via', '-')}) "
            f"| {needed} "
            f"| {r['final_mean_error_mm']:.2f} / {r['final_max_error_mm']:.2f} "
            f"| {r['final_mean_error_pct']:.2f} / {r['final_max_error_pct']:.1f} | {g} | {ratio} "
            f"| {r.get('degradation', float('nan')):.2f} | {r['wall_s'] or 0:.0f} |"
        )
    return "\n".join(lines) + "\n"


def teaching_of(source: str) -> TeachingConfig:
    return dataclasses.replace(TeachingConfig(), source=source)
