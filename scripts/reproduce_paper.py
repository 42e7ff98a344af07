"""Run the default experiment over several seeds and compare with the paper.

Usage: python scripts/reproduce_paper.py [--seeds 0 1 2 3 4] [--out runs/paper]

Writes per-seed run folders (trials.jsonl, figures, final.npz) and
summary.json plus summary.md beside the paper's numbers.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import dataclasses

from viapoint.experiments.presets import preset
from viapoint.experiments.runs import finish_run, learn
from viapoint.io import atomic_write_text

PAPER = {"stage-1 primitives (Fig. 8, trial 87)": 22, "via-points in one movement (Fig. 9)": 10, "trials in all (Fig. 10)": 300}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--trials", type=int, default=500)
    parser.add_argument("--out", default="runs/paper")
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args()
    rows = []
    for seed in args.seeds:
        out = Path(args.out) / f"seed{seed}"
        start = time.perf_counter()
        config = dataclasses.replace(preset("paper"), seed=seed, trials=args.trials)
        run = learn(config, out, resume=args.resume)
        summary = finish_run(run, out)
        summary["wall_s"] = time.perf_counter() - start
        rows.append(summary)
    atomic_write_text(Path(args.out) / "summary.json", json.dumps({"paper": PAPER, "runs": rows}, indent=2))
    lines = [
        "| seed | converged | trials | stage-1 end: trial, primitives, error [mm] | final via-points | final error [mm] | "
        "speed minima first -> last | wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        s1, f = r["stage1_last"], r["final"]
        lines.append(
            f"| {r['seed']} | {r['converged']} | {r['trials']} | {s1['trial']}, {s1['n_primitives']}, "
            f"{s1['mean_error_mm']:.2f} | {f['n_via']} | {f['mean_error_mm']:.2f} | "
            f"{r['first_minima']} -> {r['last_minima']} | {r['wall_s']:.0f} |"
        )
    lines.append(f"| paper | yes | about {PAPER['trials in all (Fig. 10)']} | 87, 22, small | 10 | - | many -> few | - |")
    atomic_write_text(Path(args.out) / "summary.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
