"""Benchmarks, measured side by side in one run: medians and ratios.

Usage: python scripts/bench.py [--repeats 15] [--json renders/bench.json] [--seeds 0]

Sections: planning times (jit and not), simulation speed, each criterion
through the same via-points, the learner against Wada & Kawato extraction,
a whole default learn run, rendering frames per second, the peak memory
and time of ``viapoint analyze`` on a generated 1.7 M-row recording, and sweeps
(the speed-up of 2 jobs over 1, Ray's overhead per run against the process pool).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import viapoint
from viapoint.io import atomic_write_text
from viapoint.physics.planner import Planner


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


def bench_criteria(arm, teaching, indices, repeats: int) -> dict:
    """Each criterion through the same via-points: plan time and executed error."""
    from viapoint.physics.planner import CRITERIA

    rows = {}
    for criterion in CRITERIA:
        planner = Planner(arm, criterion)
        pts, times = teaching.pen[indices], teaching.t[indices]
        ms = median_ms(lambda: planner.plan(pts, times=times), repeats)
        run = viapoint.execute(arm, planner.plan(pts, times=times), inverse=False)
        err = np.linalg.norm(run.pen_at(teaching.t) - teaching.pen, axis=1)
        rows[f"{criterion}: plan [ms]"] = ms
        rows[f"{criterion}: mean error [mm]"] = float(err.mean() * 1e3)
    return rows


def bench_learning(arm, teaching, seeds: list[int]) -> tuple[dict, list[int]]:
    """The learner against the extraction baseline on the default letter."""
    import tempfile

    from viapoint.experiments.runs import learn, read_trials
    from viapoint.learning.trial import TrialEnv

    start = time.perf_counter()
    ex = viapoint.extract(TrialEnv(arm, teaching), max_via=12)
    ex_wall = time.perf_counter() - start
    rows = {
        "extraction: interior via-points for 4 mm": ex.via_needed(4.0),
        "extraction: interior via-points for 2 mm": ex.via_needed(2.0),
        "extraction: plans executed": len(ex.counts),
        "extraction: wall [s]": ex_wall,
    }
    walls, trials, via4, via2, final = [], [], [], [], []
    for seed in seeds:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            learn(viapoint.RunConfig(seed=seed), Path(tmp), progress=False)
            walls.append(time.perf_counter() - start)
            records = read_trials(Path(tmp))
        one = [r for r in records if r.n_primitives == 1 and r.reached_end]
        trials.append(len(records))
        final.append(records[-1].n_via - 1)  # the learner chooses the end point too
        for target, out in ((4.0, via4), (2.0, via2)):
            good = [r.n_via - 1 for r in one if r.mean_error_mm <= target]
            out.append(min(good) if good else None)
    rows.update({
        "learner: seeds": len(seeds),
        "learner: final interior via-points (median)": statistics.median(final),
        "learner: fewest interior via-points of a one-movement trial <= 4 mm (median)": _median(via4),
        "learner: fewest interior via-points of a one-movement trial <= 2 mm (median)": _median(via2),
        "learner: trials to one movement (median)": statistics.median(trials),
        "learner: whole default run wall [s] (median)": statistics.median(walls),
        "learner: whole default run wall [s] (max)": max(walls),
    })
    return rows, ex.indices


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


def bench_render(arm, teaching, indices) -> dict:
    """Frames per second at 640x480, offscreen EGL, mp4 encoding included."""
    import tempfile

    from viapoint.media.render import Movement, Writer, write_video

    plan = viapoint.plan(arm, teaching.pen[indices], times=teaching.t[indices])
    run = viapoint.execute(arm, plan, inverse=False)
    movement = Movement(run.t, run.q, run.pen, teaching.pen, teaching.pen[indices], caption="bench")
    writer = Writer(size=(640, 480))
    writer.frame(movement, 0.0)  # the first frame pays for EGL start-up
    start = time.perf_counter()
    frames = writer.frames(movement, fps=30, hold=0.0)
    rendered = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        write_video(frames, Path(tmp) / "bench.mp4", fps=30)
    done = time.perf_counter()
    return {
        "frames": len(frames),
        "render only [frames/s]": len(frames) / (rendered - start),
        "end to end with h264 encoding [frames/s]": len(frames) / (done - start),
    }


#: Rows of the generated recording: 50 MB of CSV, 6800 s at 250 Hz.
ANALYZE_ROWS = 1_700_000


def write_long_recording(path: Path, rows: int = ANALYZE_ROWS, seed: int = 0) -> Path:
    """A t,x,y CSV of ``rows`` samples at 250 Hz: a looping pen path [m] with 0.05 mm of seeded noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(rows) / 250.0
    phase = 2 * np.pi * t / 2.6
    pen = np.c_[0.05 * np.sin(phase) + 0.02 * np.sin(3.1 * phase), 0.4 + 0.06 * np.sin(2 * phase)]
    pen += rng.normal(0.0, 5e-5, pen.shape)
    with open(path, "w") as f:
        f.write("t,x,y\n")
        np.savetxt(f, np.c_[t, pen], fmt="%.6f", delimiter=",")
    return path


def analyze_peak_memory(recording: Path, out: Path) -> dict:
    """Wall time and peak resident memory of ``viapoint analyze RECORDING --teach a`` (figures included),
    run in a child process so that the peak is that command's alone."""
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    cmd = [sys.executable, "-m", "viapoint.cli", "analyze", str(recording), "--teach", "a", "--out", str(out)]
    with open(out.parent / "analyze.stderr", "w+") as err:  # a file: a full pipe would stall the child
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(cmd)} failed: {err.read()[-500:]}")
    return {"rows": sum(1 for _ in open(recording)) - 1, "file [MB]": recording.stat().st_size / 1e6,
            "peak resident memory [MB]": usage.ru_maxrss / 1024, "wall [s]": wall}


def bench_analyze(rows: int = ANALYZE_ROWS) -> dict:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        recording = write_long_recording(Path(tmp) / "long.csv", rows)
        return analyze_peak_memory(recording, Path(tmp) / "out")


def _busy(n: int) -> float:
    start = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - start


def _cores_available(n: int = 20_000_000) -> float:
    """How many of two cores two processes get: the same busy loop in two processes against one alone."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=2) as pool:
        alone = pool.submit(_busy, n).result()
        both = [f.result() for f in [pool.submit(_busy, n) for _ in range(2)]]
    return 2 * alone / max(both)


def _sweep_wall(runs, out: Path, jobs: int, backend: str = "local") -> tuple[float, list[float], float]:
    """Wall time of one sweep, each run's own wall time inside it [s], and the cores it used (CPU s per wall s)."""
    from viapoint.experiments.sweep import run_sweep

    start = time.perf_counter()
    table = run_sweep(runs, out, jobs=jobs, progress=False, backend=backend)
    wall = time.perf_counter() - start
    failed = [r["error"] for r in table if r.get("error")]
    if failed:
        raise RuntimeError(f"bench sweep run failed: {failed[0]}")
    return wall, [float(r["wall_s"]) for r in table], sum(float(r["cpu_s"]) for r in table) / wall


def bench_sweeps(trials: int = 50, letters=("a", "c", "o", "l"), seeds=(0, 1)) -> dict:
    """A sweep of 8 runs on 1 and 2 local jobs (the speed-up), and on a local 2-CPU Ray instance (its overhead).

    50 trials a run keep the pool's start-up (one import of the learner, about 2 s) small beside the
    runs, as in a real sweep; the sweep walls include it.
    """
    import tempfile

    from viapoint.experiments.sweep import parse_spec

    spec = f'[base]\ntrials = {trials}\n[axes]\n"teaching.source" = {json.dumps(list(letters))}\nseed = {list(seeds)}\n'
    runs = parse_spec(spec, "bench sweep")
    # Other load on the machine caps the speed-up; this says by how much.
    rows = {"runs": len(runs), "trials per run": trials, "cores available to 2 processes (of 2)": _cores_available()}
    with tempfile.TemporaryDirectory() as tmp:
        one, one_runs, one_cores = _sweep_wall(runs, Path(tmp) / "jobs1", 1)
        two, two_runs, two_cores = _sweep_wall(runs, Path(tmp) / "jobs2", 2)
        rows.update({
            "1 job: sweep wall [s]": one,
            "2 jobs: sweep wall [s]": two,
            "speed-up, 2 jobs over 1 (target >= 1.7 on 2 cores)": one / two,
            "1 job: run wall [s] (median)": statistics.median(one_runs),
            "2 jobs: run wall [s] (median)": statistics.median(two_runs),
            "1 job: cores used (the runs' CPU s per sweep wall s)": one_cores,
            "2 jobs: cores used (the runs' CPU s per sweep wall s)": two_cores,
        })
        try:
            import ray
        except ImportError:
            return rows  # without the ray extra there is no Ray section
        start = time.perf_counter()
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="WARNING")
        rows["ray: start-up of a local instance [s]"] = time.perf_counter() - start
        try:
            on_ray, ray_runs, ray_cores = _sweep_wall(runs, Path(tmp) / "ray", 2, backend="ray")
        finally:
            ray.shutdown()
        rows.update({
            "ray (2 CPUs): sweep wall [s], start-up excluded": on_ray,
            "ray: run wall [s] (median)": statistics.median(ray_runs),
            "ray: cores used (the runs' CPU s per sweep wall s)": ray_cores,
            "ray over the 2-job pool: sweep wall ratio": on_ray / two,
            "ray overhead per run against the 2-job pool [s]": (on_ray - two) / len(runs),
        })
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--json", default="renders/bench.json")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds of whole learn runs (default 0)")
    parser.add_argument("--only", choices=["analyze", "sweeps"], default=None,
                        help="run one section only (printed, no JSON)")
    args = parser.parse_args()
    if args.only == "analyze":
        _print({"analyze, 1.7 M-row recording": bench_analyze()})
        return
    if args.only == "sweeps":
        _print({"sweeps: 8 runs, 1 and 2 jobs, process pool and Ray": bench_sweeps()})
        return
    arm = viapoint.load_arm()
    teaching = viapoint.letter("a", arm)
    results = {"planning median [ms]": bench_planning(arm, args.repeats)}
    plan_rows = results["planning median [ms]"]
    results["jit speed-up (no jit / jit)"] = {
        name: plan_rows[f"{name}, fixed times, no jit"] / plan_rows[f"{name}, fixed times, jit"]
        for name in ("point-to-point", "5 via-points", "10 via-points")
    }
    results["simulation"] = bench_simulation(arm, args.repeats)
    results["learner against extraction"], indices = bench_learning(arm, teaching, args.seeds)
    results["criteria through the extraction's 12 via-points"] = bench_criteria(arm, teaching, indices, args.repeats)
    results["rendering 640x480"] = bench_render(arm, teaching, indices)
    results["analyze, 1.7 M-row recording"] = bench_analyze()
    results["sweeps: 8 runs, 1 and 2 jobs, process pool and Ray"] = bench_sweeps()
    _print(results)
    atomic_write_text(Path(args.json), json.dumps(results, indent=2))
    print(f"\nwrote {args.json}")


def _print(results: dict) -> None:
    for section, rows in results.items():
        print(f"\n{section}")
        for name, value in rows.items():
            print(f"  {name:72s} {value:10.2f}")


if __name__ == "__main__":
    main()
