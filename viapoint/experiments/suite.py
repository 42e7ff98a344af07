"""The handwriting suite: letters, words and LASA shapes over seeds, each learner run beside greedy extraction.

For every run the table gives: converged, trials, via-points, the learner's
final mean and max error, the greedy extraction's errors with the same number
of interior via-points (Wada & Kawato insertion on the same teaching
trajectory, scored by the same trial environment), their ratios, whether
learning degraded within a stage, and the wall time.
"""

from __future__ import annotations

import dataclasses
import json
import string
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, TeachingConfig, brief, from_toml, to_toml
from viapoint.experiments.sweep import SweepRun, run_name, run_sweep, write_results
from viapoint.io import atomic_write_text
from viapoint.limits import check_at_most
from viapoint.reader import read_json

LETTERS = tuple(string.ascii_lowercase)
WORDS = ("hello", "nun", "quick", "brown", "jumps")
LASA = ("lasa:Sshape", "lasa:GShape", "lasa:NShape", "lasa:Worm", "lasa:heee", "lasa:Leaf_1")
#: Trials over which "learning does not degrade" is checked within a stage.
DEGRADE_WINDOW = 50


def suite_runs(sources, seeds, base: RunConfig) -> list[SweepRun]:
    """One run per source and seed; a source or seed given twice is refused (it would run once and be
    reported twice)."""
    sources, seeds = list(sources), list(seeds)
    if not sources or not seeds:
        raise InvalidInput(f"a suite needs at least one source and one seed, got {len(sources)} and {len(seeds)}")
    check_at_most(len(sources) * len(seeds), "MAX_SWEEP_RUNS",
                  f"{len(sources)} sources x {len(seeds)} seeds: a run count of")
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
            config = dataclasses.replace(base, seed=seed,
                                         teaching=dataclasses.replace(base.teaching, source=source))
            varied = {"teaching.source": source, "seed": seed}
            runs.append(SweepRun(run_name(varied), varied, config))
    return runs


def _canonical(source: str) -> str:
    """A source as one run would learn it: a LASA prefix in lower case, its default demonstration named."""
    from viapoint.data.sources import check_source, is_lasa

    source = check_source(source)
    return f"{source}:0" if is_lasa(source) and source.count(":") == 1 else source


def greedy_curve(config_toml: str, max_via: int) -> dict:
    """Greedy extraction errors on a run's teaching trajectory, 0..max_via interior via-points."""
    from viapoint.analysis.extract import extract
    from viapoint.experiments.runs import replay_env

    config = from_toml(config_toml)
    env = replay_env(config)
    start = time.perf_counter()
    ex = extract(env, max_via=max_via)
    return {"counts": ex.counts.tolist(), "mean": ex.mean_error_mm.tolist(), "max": ex.max_error_mm.tolist(),
            "strokes": int(len(env.strokes)), "K": int(env.K), "wall_s": time.perf_counter() - start}


def degradation(records) -> float:
    """Worst ratio, over stages, of the last ``DEGRADE_WINDOW``-trial mean error to the stage's best such mean."""
    worst = 1.0
    for stage in sorted({r.stage for r in records}):
        err = np.array([r.mean_error_mm for r in records if r.stage == stage])
        w = min(DEGRADE_WINDOW, len(err))
        means = np.convolve(err, np.ones(w) / w, mode="valid")
        worst = max(worst, float(means[-1] / means.min()))
    return worst


def run_suite(sources, seeds, out: Path, base: RunConfig = RunConfig(), jobs: int = 2, progress: bool = True,
              greedy_limit: int = 80) -> list[dict]:
    """Run the learner on every source and seed, then greedy extraction per source; write the tables."""
    from viapoint.experiments.runs import read_trials

    out = Path(out)
    runs = suite_runs(sources, seeds, base)
    table = run_sweep(runs, out, jobs=jobs, progress=progress)
    # Greedy, once per source, up to the largest interior count any seed ended with.
    need: dict[str, int] = {}
    for run, row in zip(runs, table):
        if row.get("final_via"):
            strokes = row["final_primitives"]
            need[run.varied["teaching.source"]] = max(need.get(run.varied["teaching.source"], 0),
                                                      int(row["final_via"]) - int(strokes))
    cache_path = out / "greedy.json"
    cache = _read_greedy(cache_path) if cache_path.is_file() else {}
    todo = {s: n for s, n in need.items() if s not in cache or cache[s]["counts"][-1] < min(n, greedy_limit)}
    configs = {r.varied["teaching.source"]: r.config for r in runs}
    with ProcessPoolExecutor(max_workers=max(1, min(jobs, len(todo)))) as pool:
        futures = {s: pool.submit(greedy_curve, to_toml(configs[s]), min(n, greedy_limit)) for s, n in todo.items()}
        for s, f in futures.items():
            cache[s] = f.result()
    atomic_write_text(cache_path, json.dumps(cache, indent=1))
    rows = []
    for run, row in zip(runs, table):
        source = run.varied["teaching.source"]
        entry = {"source": source, "seed": run.config.seed, **{k: row.get(k) for k in (
            "converged", "trials", "final_via", "final_primitives", "final_mean_error_mm", "final_max_error_mm",
            "wall_s", "error")}}
        if row.get("final_via") and source in cache:
            g = cache[source]
            interior = int(row["final_via"]) - int(row["final_primitives"])
            i = min(int(np.searchsorted(g["counts"], interior)), len(g["counts"]) - 1)
            entry.update(interior_via=interior, greedy_mean_mm=g["mean"][i], greedy_max_mm=g["max"][i],
                         ratio_mean=row["final_mean_error_mm"] / g["mean"][i],
                         ratio_max=row["final_max_error_mm"] / g["max"][i],
                         degradation=degradation(read_trials(out / "runs" / run.name)))
        rows.append(entry)
    write_results(rows, out / "suite.csv")
    atomic_write_text(out / "suite.md", markdown(rows))
    return rows


def _read_greedy(path: Path) -> dict:
    """greedy.json, each source's curve checked: a damaged entry is computed again, not trusted."""
    data = read_json(path, "greedy.json")
    if not isinstance(data, dict):
        raise InvalidInput(f"{path} is damaged: it must be an object of curves by source; delete it")
    keep = {}
    for source, g in data.items():
        lists = [g.get(k) for k in ("counts", "mean", "max")] if isinstance(g, dict) else [None]
        if all(isinstance(v, list) and v and len(v) == len(lists[0]) for v in lists) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for v in lists for x in v):
            keep[source] = g
    return keep


def markdown(rows: list[dict]) -> str:
    lines = ["| source | seed | converged | trials | via-points | learner mean / max [mm] | greedy mean / max [mm] "
             "| ratio mean / max | degradation | wall [s] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['source']} | {r['seed']} | error: {r['error']} | | | | | | | |")
            continue
        g = (f"{r['greedy_mean_mm']:.2f} / {r['greedy_max_mm']:.2f}" if "greedy_mean_mm" in r else "-")
        ratio = (f"{r['ratio_mean']:.2f} / {r['ratio_max']:.2f}" if "ratio_mean" in r else "-")
        lines.append(
            f"| {r['source']} | {r['seed']} | {'yes' if r['converged'] else 'NO'} | {r['trials']} | {r['final_via']} "
            f"| {r['final_mean_error_mm']:.2f} / {r['final_max_error_mm']:.2f} | {g} | {ratio} "
            f"| {r.get('degradation', float('nan')):.2f} | {r['wall_s'] or 0:.0f} |")
    return "\n".join(lines) + "\n"


def teaching_of(source: str) -> TeachingConfig:
    return dataclasses.replace(TeachingConfig(), source=source)
