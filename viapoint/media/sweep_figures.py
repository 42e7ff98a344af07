"""Figures across the runs of a sweep: Figs. 7 and 10 as median and interquartile band, Fig. 11 as box plots.

One panel per condition. Each title says how many runs the panel holds and
how many converged; the paper's numbers are drawn as marks where it gives one.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from viapoint.io import pyplot, save_figure

COLUMNS = 3


def _panels(plt, n: int, size=(5.2, 3.6)):
    cols = min(COLUMNS, n)
    rows = math.ceil(n / cols)
    # Constrained layout keeps the figure-wide legend outside the panels; one panel is widened for the title.
    fig, axes = plt.subplots(
        rows, cols, figsize=(max(7.5, size[0] * cols), size[1] * rows + 0.9), squeeze=False, layout="constrained"
    )
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def _band(ax, curve: dict, color: str, label: str):
    """Median line and interquartile band of a block curve; a faint step of how many runs it holds."""
    if not curve["trial"]:
        ax.text(0.5, 0.5, "no finished runs", ha="center", va="center", transform=ax.transAxes)
        return
    t = np.array(curve["trial"])
    ax.fill_between(t, curve["q25"], curve["q75"], color=color, alpha=0.25, lw=0, label="interquartile band")
    ax.plot(t, curve["median"], "-o", color=color, lw=1.6, ms=2.5, label=label)  # a lone block still shows
    twin = ax.twinx()
    twin.step(t, curve["runs"], where="mid", color="0.55", lw=0.8, alpha=0.7)
    twin.set_ylim(0, max(curve["runs"]) * 1.6 + 0.5)
    from matplotlib.ticker import MaxNLocator

    twin.yaxis.set_major_locator(MaxNLocator(integer=True))  # a count of runs
    twin.set_ylabel("runs in the band", fontsize=7, color="0.45")
    twin.tick_params(labelsize=7, colors="0.45")


def _legend(fig, axes):
    """One legend for the figure, of every label on any panel (the paper's marks are on some panels only)."""
    entries: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    if not entries:  # e.g. Fig. 11 with no finished run and no letter 'a'
        return
    fig.legend(
        list(entries.values()),
        list(entries),
        loc="outside lower center",
        ncol=min(3, len(entries)),
        fontsize=7,
        frameon=False,
    )


def _paper_letter(g: dict) -> bool:
    """The paper's numbers are of its letter 'a': they are drawn only on a panel of that letter."""
    return g.get("source") == "a"


def _paper_trial(ax, g: dict, trial: int, what: str) -> None:
    """The paper's trial of an event as a dashed line, on a panel of its letter."""
    if _paper_letter(g):
        ax.axvline(trial, color="C2", ls="--", lw=1, label=f"paper ('a'): {what}")


def _one_movement_stage(g: dict) -> int:
    """Position (from 1) of the last stage before the polish: where the paper's one movement is."""
    unpolished = [i for i, polish in enumerate(g["stage_polish"]) if not polish]
    return (unpolished[-1] if unpolished else len(g["stage_polish"]) - 1) + 1


def _ticks(g: dict) -> tuple[list[str], str]:
    """Tick labels of the stages, and the axis label, which says once what the counts are per."""
    ticks = [f"stage {i + 1}\n{counts}" for i, counts in enumerate(g["stage_counts"])]
    return ticks, f"stage (primitives, or one movement's via-points, {g['stage_unit']})" if g["stage_unit"] else "stage"


def _count(g: dict) -> str:
    text = f"{g['converged']} of {g['finished']} runs converged"
    missing = g["runs"] - g["finished"]
    return text + (f" ({missing} not finished)" if missing else "")


def write_sweep_figures(groups: list[dict], paper: dict, out: Path) -> dict[str, Path]:
    """``fig7_across_seeds.png``, ``fig10_across_seeds.png`` and ``fig11_across_seeds.png`` in ``out``."""
    plt = pyplot()
    out = Path(out)
    files = {}
    n = len(groups)

    fig, axes = _panels(plt, n)
    for ax, g in zip(axes, groups):
        curve = g["fig7"]
        _band(ax, curve, "C0", f"median over runs (means of {curve['block']} trials)")
        if g["threshold_mm"] is not None:  # one legend entry for every panel's line; each line says its value
            ax.axhline(g["threshold_mm"], color="C3", ls=":", lw=1, label="stage 1's switch threshold")
            ax.annotate(
                f"{g['threshold_mm']:.2f} mm",
                (1.0, g["threshold_mm"]),
                xycoords=("axes fraction", "data"),
                xytext=(-2, 2),
                textcoords="offset points",
                ha="right",
                va="bottom",
                fontsize=7,
                color="C3",
            )
        _paper_trial(ax, g, paper["stage1_end_trial"], f"stage 1 ends near trial {paper['stage1_end_trial']}")
        left = g["stage1_end_trial"]
        tail = f"stage 1 left by {left['n']} of {g['finished']}" + (
            f", median trial {left['median']:.0f}" if left["n"] else ""
        )
        ax.set(title=f"{g['label']}: {tail}", xlabel="trial", ylabel="mean position error [mm]")
        ax.title.set_fontsize(9)
    _legend(fig, axes)
    fig.suptitle("Fig. 7 across seeds: position error in stage 1 (point-to-point)", fontsize=11)
    files["fig7_across_seeds"] = save_figure(fig, out / "fig7_across_seeds.png")

    fig, axes = _panels(plt, n)
    for ax, g in zip(axes, groups):
        curve = g["fig10"]
        _band(ax, curve, "C0", f"median (means of {curve['block']} trials)")
        _paper_trial(
            ax, g, paper["trials_to_one_movement"], f"one movement after about {paper['trials_to_one_movement']} trials"
        )
        ends = g["stage1_end_trial"]
        if ends["n"]:
            ax.axvline(ends["median"], color="0.5", ls=":", lw=1, label="stage 1 end (median)")
        t1 = g["trials_to_one_movement"]
        tail = _count(g) + (f", median {t1['median']:.0f} trials" if t1["n"] else "")
        ax.set(title=f"{g['label']}: {tail}", xlabel="trial", ylabel="mean position error [mm]")
        ax.title.set_fontsize(9)
    _legend(fig, axes)
    fig.suptitle("Fig. 10 across seeds: position error over the whole run (the paper's falls)", fontsize=11)
    files["fig10_across_seeds"] = save_figure(fig, out / "fig10_across_seeds.png")

    fig, axes = _panels(plt, n, size=(5.2, 3.8))
    for ax, g in zip(axes, groups):
        data = [s["values"] for s in g["stage_end_via"]]
        x = np.arange(1, len(data) + 1)
        shown = [i for i, d in enumerate(data) if d]
        if shown:
            ax.boxplot([data[i] for i in shown], positions=x[shown], widths=0.5, showfliers=True)
        for i in shown:
            ax.text(x[i] + 0.3, np.median(data[i]), f"n={len(data[i])}", fontsize=7, va="center", color="0.4")
        if _paper_letter(g):
            ax.plot(
                [1, _one_movement_stage(g)],
                [paper["stage1_end_primitives"], paper["final_via"]],
                "x",
                color="C3",
                ms=9,
                mew=2,
                label=f"paper ('a'): {paper['stage1_end_primitives']} (stage 1), {paper['final_via']} (one movement)",
            )
        ticks, xlabel = _ticks(g)
        ax.set_xticks(x, ticks, fontsize=7)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_xlim(0.4, len(data) + 0.8)
        ax.margins(y=0.1)  # a box at a panel's top or bottom edge stays whole
        ax.set(title=f"{g['label']}: {_count(g)}", ylabel="via-points at the stage's end")
        ax.title.set_fontsize(9)
    _legend(fig, axes)
    fig.suptitle("Fig. 11 across seeds: via-points for the whole letter at the end of each stage", fontsize=11)
    files["fig11_across_seeds"] = save_figure(fig, out / "fig11_across_seeds.png")
    return files


def write_length_figure(rows: list[dict], path: Path) -> Path:
    """CPU time, trials and via-points of whole runs against the text's letters (log-log), one point per run and
    the median per text; phrases marked apart. ``rows``: dicts with text, letters, cpu_s, trials, interior_via."""
    plt = pyplot()
    done = [r for r in rows if not r.get("error")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    for ax, key, label in zip(
        axes, ("cpu_s", "trials", "interior_via"), ("CPU time, one core [s]", "trials", "interior via-points")
    ):
        for phrase, marker, name in ((False, "o", "words"), (True, "s", "phrase")):
            sel = [r for r in done if (" " in r["text"]) == phrase]
            if not sel:
                continue
            ax.plot(
                [r["letters"] for r in sel],
                [float(r[key]) for r in sel],
                marker,
                mfc="none",
                color="C0",
                alpha=0.6,
                label=f"{name}: a run",
            )
        texts = sorted({(r["letters"], r["text"]) for r in done})
        med = [float(np.median([float(r[key]) for r in done if r["text"] == t])) for _, t in texts]
        ax.plot([n for n, _ in texts], med, "C3-", lw=1.2, label="median over seeds")
        ax.set(xscale="log", yscale="log", xlabel="letters", ylabel=label, title=label)
    axes[0].legend(fontsize=7)
    return save_figure(fig, path)


def _seed_band(curves: list[list]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(trials, median, q25, q75) over seeds of best-so-far curves (None before a seed's first value; a run
    that stopped keeps its last), at the trials where any seed has a value."""
    n = max(len(c) for c in curves)
    values = np.full((len(curves), n), np.nan)
    for i, c in enumerate(curves):
        row = [np.nan if v is None else v for v in c]
        values[i, : len(row)] = row
        values[i, len(row) :] = row[-1] if row else np.nan
    seen = np.isfinite(values).any(axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # trials before some seed's first value
        med, q25, q75 = (np.nanpercentile(values[:, seen], q, axis=0) for q in (50, 25, 75))
    return np.arange(1, n + 1)[seen], med, q25, q75


def write_comparison_figure(rows: list[dict], path: Path, budget: str) -> Path:
    """Per case, the best mean error so far of one-movement trials against trials: the median over seeds and its
    interquartile band, one line per agent; solid: movements with at most the run's final count of interior
    via-points, dashed (where it differs): of any count."""
    plt = pyplot()
    cases = list(dict.fromkeys(r["source"] for r in rows if "curve" in r))
    agents = list(dict.fromkeys(r["agent"] for r in rows if "curve" in r))
    colors = {a: f"C{i}" for i, a in enumerate(agents)}
    fig, axes = _panels(plt, max(len(cases), 1))
    for ax, case in zip(axes, cases):
        for agent in agents:
            mine = [r for r in rows if r["source"] == case and r["agent"] == agent and "curve" in r]
            if not mine or not any(v is not None for r in mine for v in r["curve"]):
                continue
            t, med, q25, q75 = _seed_band([r["curve"] for r in mine])
            ax.fill_between(t, q25, q75, color=colors[agent], alpha=0.2, lw=0)
            seeds = f"{len(mine)} seed{'s' if len(mine) > 1 else ''}"
            ax.plot(t, med, color=colors[agent], lw=1.5, label=f"{agent} ({seeds})")
            anyc = [r.get("curve_any_count") or r["curve"] for r in mine]
            if anyc != [r["curve"] for r in mine]:
                t2, med2, _, _ = _seed_band(anyc)
                ax.plot(t2, med2, color=colors[agent], lw=0.9, ls="--", label=f"{agent}, any count")
        ax.set_yscale("log")
        ax.set_title(case, fontsize=9)
        ax.set_xlabel("trial", fontsize=8)
        ax.set_ylabel("best mean error so far [mm]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6, loc="upper right")
    fig.suptitle(
        "Best mean error so far of a trial of one primitive per stroke\n"
        "with at most the run's final count of interior via-points (dashed: any count);\n"
        "a run's final movement is its best by mean + 0.2 max, so its mean can lie above the curve\n"
        f"median and interquartile band over seeds; budget: {budget}",
        fontsize=9,
    )
    save_figure(fig, path)
    return path
