"""Speed benchmarks: medians over repeats, measured side by side in one run.

Usage: python scripts/bench.py [--repeats 15] [--json renders/bench.json] [--skip-learn]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import viapoint
from viapoint.io import atomic_write_text
from viapoint.planner import Planner


def median_ms(fn, repeats: int) -> float:
    fn()  # builds (and compiles) the problem structure outside the timing
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def bench_planning(arm, repeats: int) -> dict:
    th = np.linspace(0, 2 * np.pi, 11)
    pts = arm.home_pen + np.c_[0.06 * np.cos(th) + np.linspace(-0.05, 0.05, 11), 0.035 * np.sin(2 * th)]
    cases = {
        "point-to-point": (pts[[0, 5]], 0.5),
        "5 via-points": (pts[:7], 1.5),
        "10 via-points": (pts, 2.6),
    }
    rows = {}
    for jit in (True, False):
        planner = Planner(arm, jit=jit)
        for name, (p, T) in cases.items():
            rows[f"{name}, fixed times, {'jit' if jit else 'no jit'}"] = median_ms(
                lambda: planner.plan(p, duration=T), repeats
            )
            if name != "point-to-point" and jit:
                rows[f"{name}, free times, jit"] = median_ms(
                    lambda: planner.plan(p, duration=T, free_times=True), max(3, repeats // 3)
                )
    return rows


def bench_simulation(arm, repeats: int) -> dict:
    th = np.linspace(0, 2 * np.pi, 11)
    pts = arm.home_pen + np.c_[0.06 * np.cos(th) + np.linspace(-0.05, 0.05, 11), 0.035 * np.sin(2 * th)]
    plan = viapoint.plan(arm, pts, duration=2.6)
    fast = median_ms(lambda: viapoint.execute(arm, plan, inverse=False), repeats)
    full = median_ms(lambda: viapoint.execute(arm, plan, inverse=True), repeats)
    return {
        "2.6 s execution [ms]": fast,
        "2.6 s execution with mj_inverse [ms]": full,
        "simulated s per wall s": 2.6 / (fast / 1e3),
        "simulated s per wall s, with mj_inverse": 2.6 / (full / 1e3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--json", default="renders/bench.json")
    args = parser.parse_args()
    arm = viapoint.load_arm()
    results = {"planning median [ms]": bench_planning(arm, args.repeats)}
    plan_rows = results["planning median [ms]"]
    results["jit speed-up (no jit / jit)"] = {
        name: plan_rows[f"{name}, fixed times, no jit"] / plan_rows[f"{name}, fixed times, jit"]
        for name in ("point-to-point", "5 via-points", "10 via-points")
    }
    results["simulation"] = bench_simulation(arm, args.repeats)
    for section, rows in results.items():
        print(f"\n{section}")
        for name, value in rows.items():
            print(f"  {name:45s} {value:10.2f}")
    atomic_write_text(Path(args.json), json.dumps(results, indent=2))
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
