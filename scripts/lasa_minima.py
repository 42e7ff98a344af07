"""The paper's section-2 analysis on people's handwriting: speed minima of LASA demonstrations beside the learner.

Usage: python scripts/lasa_minima.py [--shape Sshape] [--run runs/lasa-Sshape-seed0] [--out renders/lasa]

Each of the shape's 7 demonstrations (drawn on a tablet by people) is
filtered and its tangential-speed minima counted, as ``viapoint analyze``
does. Beside them: the learner's first and last trials on the same shape
(placed and scaled like a letter), from a learn run folder, which is run
with the default configuration first if it does not exist. Writes
``lasa_minima.png`` (speed profiles and minima counts) and ``lasa_minima.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from viapoint.analysis.movement import analyze, normalized_profile, tangential_speed
from viapoint.data import lasa
from viapoint.experiments.config import RunConfig, TeachingConfig
from viapoint.experiments.runs import CHECKPOINT, learn_and_finish, read_trials, replay_env, run_config
from viapoint.io import atomic_write_text, pyplot, save_figure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shape", default="Sshape", help="LASA shape (default Sshape)")
    parser.add_argument("--run", default=None, help="learn run folder (default runs/lasa-SHAPE-seed0)")
    parser.add_argument(
        "--out", default="renders/lasa", help="folder (default renders/lasa, the tracked one: rewritten)"
    )
    args = parser.parse_args()
    run_dir = Path(args.run or f"runs/lasa-{args.shape}-seed0")
    source = f"lasa:{args.shape}"
    if not (run_dir / CHECKPOINT).is_file():
        learn_and_finish(RunConfig(teaching=dataclasses.replace(TeachingConfig(), source=source)), run_dir)
    config = run_config(run_dir)
    if config.teaching.source != source:
        parser.error(
            f"--run {run_dir} learned {config.teaching.source!r}, not {source!r}: give the run of --shape {args.shape}"
        )
    records = read_trials(run_dir)
    env = replay_env(config)

    people = []
    for demo in range(lasa.DEMOS):
        rec = lasa.demonstration(args.shape, demo)
        result, pen, minima = analyze(rec)
        people.append((result, rec.t, pen, minima))
    learner = []
    for label, record in (("learner, first trial", records[0]), (f"learner, trial {records[-1].trial}", records[-1])):
        motion = env.replay(record)
        learner.append((label, record, motion))

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for _result, t, pen, _minima in people:
        tn, vn = normalized_profile(t, pen)
        axes[0].plot(tn, vn, color="0.6", lw=1)
    for (label, record, motion), style in zip(learner, ("C1-", "C0-")):
        v = tangential_speed(motion.t, motion.pen)
        axes[0].plot(
            motion.t / motion.t[-1], v / v.max(), style, lw=1.5, label=f"{label}: {record.speed_minima} minima"
        )
    axes[0].plot([], [], color="0.6", label=f"people ({len(people)} demonstrations)")
    axes[0].set(
        title=f"LASA {args.shape}: normalized tangential speed", xlabel="normalized time", ylabel="normalized speed"
    )
    axes[0].legend(fontsize=8)
    names = [f"demo {i}" for i in range(len(people))] + ["learner\nfirst", "learner\nlast"]
    counts = [r.minima for r, *_ in people] + [rec.speed_minima for _, rec, _ in learner]
    axes[1].bar(range(len(counts)), counts, color=["0.6"] * len(people) + ["C1", "C0"])
    axes[1].set_xticks(range(len(counts)), names, fontsize=8)
    axes[1].set(title="speed minima (via-points, in the paper's reading)", ylabel="minima")
    out = Path(args.out)
    png = save_figure(fig, out / "lasa_minima.png")
    data = {
        "shape": args.shape,
        "run": str(run_dir),
        "people": [dataclasses.asdict(r) for r, *_ in people],
        "learner": [
            {
                "trial": rec.trial,
                "speed_minima": rec.speed_minima,
                "mean_error_mm": rec.mean_error_mm,
                "n_via": rec.n_via,
            }
            for _, rec, _ in learner
        ],
        "people_minima_median": float(np.median([r.minima for r, *_ in people])),
    }
    atomic_write_text(out / "lasa_minima.json", json.dumps(data, indent=2))
    print(
        f"people: {[r.minima for r, *_ in people]} speed minima; learner: {counts[-2]} (first trial) -> "
        f"{counts[-1]} (trial {records[-1].trial})"
    )
    print(f"wrote {png} and {out / 'lasa_minima.json'}")


if __name__ == "__main__":
    main()
