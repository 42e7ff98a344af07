"""Figures: the paper's Figs. 7-12 of a learn run and its final.npz; analysis and extraction figures.

A run's figures are drawn from its trial records and the executed motions of
those trials: the caller replays them (``replay(record) -> motion``, a motion
with ``t``, ``q``, ``pen``, ``pen_down`` and ``via``); media never builds an
environment.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from viapoint.data.trajectory import Trajectory
from viapoint.io import atomic_write_bytes, pyplot, save_figure

#: A learn trial's record (viapoint.learning.trial.TrialRecord) and its executed motion
#: (viapoint.learning.trial.Motion); media reads their fields and imports neither.
TrialRecord = Any
Motion = Any
#: Up to this many analysed files, Figs. 4-5 name each file under its trial number.
NAMED_TRIALS = 8
#: A pen-down run of the pen within this extent [m] is drawn as a dot: a line so short cannot be seen.
DOT_M = 0.5e-3
Replay = Callable[[TrialRecord], Motion]


def block_means(values: np.ndarray, size: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Means of consecutive blocks of ``size`` trials: (block-centre trial numbers, means)."""
    n = len(values) // size * size
    if n == 0:
        return np.array([1.0]), np.array([np.mean(values)])
    means = np.asarray(values[:n]).reshape(-1, size).mean(axis=1)
    return np.arange(len(means)) * size + (size + 1) / 2, means


def _pen_down_lines(ax, pen: np.ndarray, down: np.ndarray, style: str, **kw):
    """Plot the pen-down runs of a path as separate lines (pen-up parts are not drawn)."""
    edges = np.flatnonzero(np.diff(np.r_[0, down.astype(int), 0]))
    runs = list(zip(edges[::2], edges[1::2]))
    # A pen that touches down and stands (a dot) leaves a line too short to see: draw it as a dot.
    dots = [bool(np.ptp(pen[a:b], axis=0).max() < DOT_M) for a, b in runs]
    labelled = dots.index(False) if False in dots else 0  # the legend shows a line where there is one
    for i, ((a, b), dot) in enumerate(zip(runs, dots)):
        ax.plot(
            pen[a:b, 0] * 1e3,
            pen[a:b, 1] * 1e3,
            style,
            **(kw if i == labelled else {k: v for k, v in kw.items() if k != "label"}),
            **({"marker": "o", "ms": 2 * kw.get("lw", 1.5)} if dot else {}),
        )


def _draw(ax, T: Trajectory, record: TrialRecord, motion: Motion, title: str):
    _pen_down_lines(ax, T.pen, T.pen_down, "--", color="0.6", lw=1.5, label="teaching")
    _pen_down_lines(ax, motion.pen, motion.pen_down, "C0-", lw=1.5, label="executed")
    via = motion.via
    ax.plot(T.pen[via, 0] * 1e3, T.pen[via, 1] * 1e3, "o", mfc="none", color="C3", label="via-points")
    ax.set(
        title=f"{title}\ntrial {record.trial}: {record.counts}, {record.mean_error_mm:.2f} mm",
        xlabel="x [mm]",
        ylabel="y [mm]",
    )
    ax.title.set_fontsize(9)
    ax.set_aspect("equal")


def _ink(ax, T: Trajectory, motion: Motion, teaching_lw: float, ink_lw: float, marker_size: float):
    """The executed ink over a broad grey teaching trajectory, with the movement's via-points."""
    _pen_down_lines(ax, T.pen, T.pen_down, "-", color="0.75", lw=teaching_lw, label="teaching", solid_capstyle="round")
    _pen_down_lines(ax, motion.pen, motion.pen_down, "C0-", lw=ink_lw, label="executed ink")
    via = motion.via
    ax.plot(T.pen[via, 0] * 1e3, T.pen[via, 1] * 1e3, "o", ms=marker_size, mfc="none", color="C3", label="via-points")


def errors_of_letter_size(mean_mm: float, max_mm: float, legibility: dict) -> str:
    """Both errors in mm and as shares of the letter size (a summary's ``legibility`` block), as the
    terminal and ``final_ink.png`` say them: "mean error 1.87 mm (2.46%), max 7.95 mm (10.4%)"."""
    return (
        f"mean error {mean_mm:.2f} mm ({legibility['mean_error_pct']:.2f}%), "
        f"max {max_mm:.2f} mm ({legibility['max_error_pct']:.1f}%)"
    )


def legibility_limits(legibility: dict) -> str:
    """The rule's limits as shares of the letter size: "(limits 2.5% / 12%)"."""
    return f"(limits {legibility['mean_limit_pct']:g}% / {legibility['max_limit_pct']:g}%)"


def write_final_ink(T: Trajectory, record: TrialRecord, motion: Motion, summary: dict, out: Path) -> Path:
    """The final movement's ink (``motion``, the replay of ``record``) over the teaching trajectory ``T``,
    with its via-points, both errors in mm and as a share of the letter size, and whether it is legible:
    ``final_ink.png`` in ``out``."""
    plt = pyplot()
    width, height = np.ptp(T.pen[T.pen_down], axis=0)
    aspect = float(np.clip(width / max(height, 1e-9), 0.6, 8.0))
    width_in = float(np.clip(4.0 * aspect, 6.0, 16.0))  # wide enough for the two-line title
    # The axes' height follows the ink, within a page.
    fig, ax = plt.subplots(figsize=(width_in + 1.0, min(width_in / aspect + 1.6, 9.0)))
    _ink(ax, T, motion, teaching_lw=4.0, ink_lw=1.4, marker_size=4)
    leg = summary["legibility"]
    verdict = "legible" if leg["legible"] else "NOT legible"
    ax.set(
        title=f"{T.name!r}: final movement, trial {record.trial}, {record.n_via} via-points "
        f"(each primitive's end among them; {record.n_primitives} "
        f"primitive{'s' if record.n_primitives != 1 else ''})\n"
        + errors_of_letter_size(record.mean_error_mm, record.max_error_mm, leg)
        + ("\n" if aspect < 2.0 else " ")  # a narrow figure takes the title on three lines
        + f"of the {leg['letter_size_mm']:.0f} mm letter size: {verdict} {legibility_limits(leg)}",
        xlabel="x [mm]",
        ylabel="y [mm]",
    )
    ax.title.set_fontsize(9)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="best")
    return save_figure(fig, Path(out) / "final_ink.png")


def _stage_label(stage, first: TrialRecord, last: TrialRecord) -> str:
    """A stage as its tick says it: its via-points per primitive (from its first to its last trial, where
    it grew), or that it polishes, with the via-points it pruned (its error rises as they go)."""
    if stage.polish:
        pruned = f" ({first.n_via} to {last.n_via} via)" if first.n_via != last.n_via else ""
        return stage.polish_name + pruned
    return f"{first.slots} via/prim" if first.slots == last.slots else f"{first.slots}-{last.slots} via/prim"


def outcome_line(summary: dict) -> str:
    """How the run ended, for figure titles: converged at trial N, or stopped without converging."""
    if summary["converged"]:
        at_budget = summary["trials"] == summary["budget"]
        spent = " (its budget: the polish stages use the trials it leaves)" if at_budget else ""
        return f"converged at trial {summary['trials']}{spent}"
    return f"NOT converged: stopped {summary['stopped']} after {summary['trials']} trials"


def write_figures(
    T: Trajectory, records: list[TrialRecord], replay: Replay, config, summary: dict, out: Path
) -> dict[str, Path]:
    """Figs. 7-12 of a run on teaching trajectory ``T`` as PNGs in ``out``; ``replay`` gives the executed
    motion of the few records drawn. Returns their paths by name."""
    plt = pyplot()
    out = Path(out)
    files = {}
    w = config.window
    stage = np.array([r.stage for r in records])
    err = np.array([r.mean_error_mm for r in records])
    trial = np.array([r.trial for r in records])
    first_of = {s: records[int(np.flatnonzero(stage == s)[0])] for s in np.unique(stage)}
    last_of = {s: records[int(np.flatnonzero(stage == s)[-1])] for s in np.unique(stage)}

    fig, ax = plt.subplots(figsize=(6, 4))
    s1 = stage == 1
    ax.plot(trial[s1], err[s1], ".", color="0.7", label="trial")
    x, m = block_means(err[s1], w)
    ax.plot(x, m, "C0-o", ms=3, label=f"mean of {w} trials")
    thr = summary["stage_thresholds_mm"][0]
    ax.axhline(thr, color="C3", ls=":", label=f"switch threshold {thr:.2f} mm")
    ax.set(title="Fig. 7: position error, stage 1 (point-to-point)", xlabel="trial", ylabel="mean position error [mm]")
    ax.legend(fontsize=8)
    files["fig7_stage1_error"] = save_figure(fig, out / "fig7_stage1_error.png")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    _draw(axes[0], T, records[0], replay(records[0]), "Fig. 8 left: first trial")
    _draw(axes[1], T, last_of[1], replay(last_of[1]), "Fig. 8 right: end of stage 1")
    axes[0].legend(fontsize=8)
    files["fig8_stage1_paths"] = save_figure(fig, out / "fig8_stage1_paths.png")

    later = [s for s in sorted(last_of) if s > 1]
    if later:
        fig, axes = plt.subplots(1, len(later), figsize=(5.5 * len(later), 4.2), squeeze=False)
        for ax, s in zip(axes[0], later):
            polish = f" ({config.stages[s - 1].polish_name})" if config.stages[s - 1].polish else ""
            _draw(ax, T, last_of[s], replay(last_of[s]), f"Fig. 9: {last_of[s].slots} via-points per primitive{polish}")
        axes[0][0].legend(fontsize=7)
        files["fig9_multi_via_paths"] = save_figure(fig, out / "fig9_multi_via_paths.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    x, m = block_means(err, w)
    ax.plot(x, m, "C0-o", ms=3)
    for row, s in enumerate(sorted(first_of)[1:]):
        ax.axvline(first_of[s].trial - 0.5, color="0.5", ls="--")
        # Each label on its own line: a stage can last only a few trials.
        ax.text(
            first_of[s].trial,
            m.max(),
            "\n" * row + f" {_stage_label(config.stages[s - 1], first_of[s], last_of[s])}",
            fontsize=8,
            va="top",
        )
    ax.set(
        title=f"Fig. 10: position error over the whole run (means of {w} trials)\n{outcome_line(summary)}",
        xlabel="trial",
        ylabel="mean position error [mm]",
    )
    ax.title.set_fontsize(10)
    files["fig10_whole_run_error"] = save_figure(fig, out / "fig10_whole_run_error.png")

    fig, ax = plt.subplots(figsize=(5.5, 4))
    stages = sorted(first_of)
    needed = [np.mean([r.n_via for r in records if r.stage == s][-w:]) for s in stages]
    mean = [np.mean([r.n_via for r in records if r.stage == s]) for s in stages]
    x = np.arange(len(stages))
    ax.bar(x - 0.2, needed, 0.4, color="C0", label=f"needed: last {w} trials of the stage")
    ax.bar(x + 0.2, mean, 0.4, color="C0", alpha=0.35, label="stage mean")
    for i, v in enumerate(needed):
        ax.text(i - 0.2, v, f"{v:.1f}", ha="center", va="bottom", fontsize=8)
    labels = [_stage_label(config.stages[s - 1], first_of[s], last_of[s]) for s in stages]
    ax.set_xticks(x, [label.replace(" ", "\n", 1) for label in labels], fontsize=8)  # two lines: 5 fit
    ax.set(title="Fig. 11: via-points for the whole letter, per stage", ylabel="via-points per trial")
    ax.legend(fontsize=8)
    files["fig11_via_per_stage"] = save_figure(fig, out / "fig11_via_per_stage.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    late = f"late (trial {records[-1].trial})"
    for rec, style, label in ((records[0], "C1-", "early (trial 1)"), (records[-1], "C0-", late)):
        motion = replay(rec)
        v = np.linalg.norm(np.gradient(motion.pen, motion.t, axis=0), axis=1)
        ax.plot(motion.t / motion.t[-1], v / v.max(), style, label=f"{label}: {rec.speed_minima} minima")
    ax.set(title="Fig. 12: normalized tangential speed", xlabel="normalized time", ylabel="normalized speed")
    ax.legend(fontsize=8)
    files["fig12_speed"] = save_figure(fig, out / "fig12_speed.png")
    return files


def write_final(T: Trajectory, record: TrialRecord, motion: Motion, plans: list, out: Path) -> Path:
    """``final.npz``: teaching trajectory ``T``, via-points, ``plans`` (one :class:`viapoint.Plan` per
    primitive of ``record``) and the executed path ``motion`` of ``record``."""
    via = motion.via
    offsets = [T.t[p[0]] for p in record.primitives]
    width = max(len(p) for p in record.primitives)
    buf = io.BytesIO()
    np.savez(
        buf,
        teaching_t=T.t,
        teaching_pen=T.pen,
        teaching_strokes=T.strokes,
        via_indices=via,
        via_points=T.pen[via],
        primitives=np.array(
            [np.pad(np.array(p, float), (0, width - len(p)), constant_values=np.nan) for p in record.primitives]
        ),
        plan_t=np.concatenate([o + p.t for o, p in zip(offsets, plans)]),
        plan_q=np.vstack([p.q for p in plans]),
        plan_tau=np.vstack([p.tau for p in plans]),
        plan_pen=np.vstack([p.pen for p in plans]),
        executed_t=motion.t,
        executed_pen=motion.pen,
        executed_pen_down=motion.pen_down,
        trial=record.trial,
        mean_error_mm=record.mean_error_mm,
    )
    path = Path(out) / "final.npz"
    atomic_write_bytes(path, buf.getvalue())
    return path


def write_analysis_figures(trials: list, filtered: list, minima: list, teaching, out: Path) -> dict:
    """Figs. 2-5 of the paper for analysed recordings (see :func:`viapoint.analysis.movement.analyze`).

    ``trials`` are TrialAnalysis results, ``filtered`` (t, pen) pairs, ``minima`` index arrays,
    ``teaching`` the trajectory they were compared with, or None.
    """
    from viapoint.analysis.movement import normalized_profile

    plt = pyplot()
    out = Path(out)
    files = {}
    picks = [0, len(trials) - 1] if len(trials) > 1 else [0]
    fig, axes = plt.subplots(1, len(picks), figsize=(5.5 * len(picks), 4.2), squeeze=False)
    for ax, i in zip(axes[0], picks):
        t, pen = filtered[i]
        if teaching is not None:
            _pen_down_lines(ax, teaching.pen, teaching.pen_down, "--", color="0.6", label=f"teaching {teaching.name}")
        ax.plot(pen[:, 0] * 1e3, pen[:, 1] * 1e3, "C0-", label="recorded (filtered)")
        ax.plot(pen[minima[i], 0] * 1e3, pen[minima[i], 1] * 1e3, "o", mfc="none", color="C3", label="speed minima")
        ax.set(title=f"Fig. 2: {trials[i].name}, {trials[i].minima} minima", xlabel="x [mm]", ylabel="y [mm]")
        ax.set_aspect("equal")
    axes[0][0].legend(fontsize=8)
    files["fig2_trajectory_minima"] = save_figure(fig, out / "fig2_trajectory_minima.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    for i, style in zip(picks, ("C1-", "C0-")):
        tn, vn = normalized_profile(*filtered[i])
        ax.plot(tn, vn, style, label=trials[i].name)
    ax.set(title="Fig. 3: normalized tangential speed", xlabel="normalized time", ylabel="normalized speed")
    ax.legend(fontsize=8)
    files["fig3_speed_profiles"] = save_figure(fig, out / "fig3_speed_profiles.png")

    n = np.arange(1, len(trials) + 1)
    fig, axes = plt.subplots(
        1, 2 if teaching is not None else 1, figsize=(11 if teaching is not None else 5.5, 4), squeeze=False
    )
    if teaching is not None:
        ax = axes[0][0]
        ax.plot(n, [r.time_aligned_error_mm for r in trials], "C0-o", ms=3, label="time-aligned")
        ax.plot(n, [r.shape_error_mm for r in trials], "C1-s", ms=3, label="shape (nearest point)")
        ax.set(title=f"Fig. 4: position error against {teaching.name}", ylabel="mean error [mm]")
        ax.legend(fontsize=8)
    ax = axes[0][-1]
    ax.plot(n, [r.minima for r in trials], "C0-o", ms=3)
    ax.set(title="Fig. 5: speed minima per trial", ylabel="minima")
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # a count
    for ax in axes[0]:  # the files are the trials, in the order given
        ax.set_xlim(0.5, len(trials) + 0.5)
        if len(trials) <= NAMED_TRIALS:
            ax.set_xticks(n, [f"{i}: {r.name}" for i, r in zip(n, trials)], rotation=20, ha="right", fontsize=7)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("trial (the files in the order given)")
    fig.tight_layout()  # room for the named ticks
    files["fig4_5_error_minima"] = save_figure(fig, out / "fig4_5_error_minima.png")
    return files


def write_extraction_figure(extraction, teaching, out: Path) -> Path:
    """Error against via-point count, and the final executed path with its via-points."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    axes[0].plot(extraction.counts, extraction.mean_error_mm, "C0-o", label="mean")
    axes[0].plot(extraction.counts, extraction.max_error_mm, "C1--s", label="max")
    axes[0].set(
        title="Wada & Kawato extraction", xlabel="interior via-points", ylabel="position error [mm]", yscale="log"
    )
    axes[0].legend(fontsize=8)
    from matplotlib.ticker import MaxNLocator

    axes[0].xaxis.set_major_locator(MaxNLocator(integer=True))  # a count of points
    ax = axes[1]
    idx = extraction.indices
    teach_pen, motion = teaching.pen, extraction.motion
    _pen_down_lines(ax, teach_pen, teaching.pen_down, "--", color="0.6", label="teaching")
    _pen_down_lines(ax, motion.pen, motion.pen_down, "C0-", label="executed")
    ax.plot(teach_pen[idx, 0] * 1e3, teach_pen[idx, 1] * 1e3, "o", mfc="none", color="C3", label="via-points")
    ax.set(
        title=f"{extraction.counts[-1]} interior via-points, {extraction.mean_error_mm[-1]:.2f} mm",
        xlabel="x [mm]",
        ylabel="y [mm]",
    )
    ax.set_aspect("equal")
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="outside lower right", ncols=3)  # off the ink
    return save_figure(fig, Path(out) / "extraction.png")


def write_ink_panels(panels: list[tuple[Trajectory, Motion, str]], out: Path, columns: int = 2) -> Path:
    """Executed ink over its teaching trajectory, one panel per (teaching, motion, title), ``columns`` a row:
    e.g. one text at two via-point counts side by side. Writes and returns ``out`` (a .png path)."""
    plt = pyplot()
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(7.0 * columns, 3.9 * rows), squeeze=False, layout="constrained")
    for ax, (T, motion, title) in zip(axes.flat, panels):
        _ink(ax, T, motion, teaching_lw=3.0, ink_lw=1.2, marker_size=3)
        ax.set(title=title, xlabel="x [mm]", ylabel="y [mm]")
        ax.title.set_fontsize(9)
        ax.set_aspect("equal")
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7, loc="best")
    return save_figure(fig, Path(out))
