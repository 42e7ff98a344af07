"""Benchmarks, measured side by side in one run: medians and ratios against a named baseline.

Usage: python scripts/bench.py [--repeats 15] [--seeds 0] [--json renders/bench.json]
                               [--fresh] [--hit-rate] [--tasks 12]

"baseline" is the configuration before the speed work, kept by name: the
planner's ``BASELINE`` settings (100 intervals per movement, piecewise-
constant torque rate, IPOPT at tolerance 1e-10 with MUMPS scaling), MuJoCo
at 1 ms with its constraint stage on, ``mj_inverse`` in a Python loop, one
process, no primitive store, multisampled frames encoded after rendering. "default" is today's
configuration (Newton's method on fixed-time plans); "IPOPT" is the default
grid solved by IPOPT, as before Newton's method. Candidates are timed
alternately in one process (the machine is shared), and each lever is
printed with the package's decision (kept: in the code; dropped: left out)
and this run's number; where a lever was decided on its speed and this
run measured the other way, its line says so.

Sections: planning, grid accuracy on random tasks, planner levers on a learn
run's primitives, execution, whole learn runs, each criterion through the
same via-points, the learner against Wada & Kawato extraction, rendering,
the peak memory and time of ``viapoint analyze`` on a generated 1 M-row
recording, and sweeps (the speed-up of 2 jobs over 1, Ray's overhead per run
against the process pool); ``--fresh`` adds a first run on an empty NLP
cache (compilation included), ``--hit-rate`` the primitive store's hit rate
over seeds 0-4, ``--only analyze|planning|sweeps|render|simulation|text-length|second-pruning|cma-workers``
runs one section (also: the text-length table against letters, the second pruning's cost, CMA-ES's
workers).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's viapoint, whatever is installed
import viapoint  # noqa: E402
from viapoint.experiments.runs import build, learn_in_memory  # noqa: E402
from viapoint.experiments.sweep import interior_via  # noqa: E402
from viapoint.io import atomic_write_text  # noqa: E402
from viapoint.limits import MAX_RECORDING_ROWS  # noqa: E402
from viapoint.physics.arm import with_timestep  # noqa: E402
from viapoint.physics.planner import BASELINE, DEFAULT, Planner, finish_compiling  # noqa: E402
from viapoint.physics.tasks import random_task  # noqa: E402

LEVERS: list[tuple[str, str, str]] = []  # (lever, kept or dropped, measured number)
IPOPT = dataclasses.replace(DEFAULT, solver="ipopt")  # the default grid on IPOPT, as before Newton's method
FIRST_TIMESTEP = 0.001  # [s] the first version's MuJoCo step
REFERENCE_TIMESTEP = 0.000125  # [s] a step fine enough to count as exact (RK4 error falls as dt^2)
PLAN_CALL_TARGET = 1.5  # a loop of viapoint.plan may take at most this many times a held planner's time
LEVER_NOISE = 0.05  # a lever's measured gain this close to 1 is this shared machine's noise, not a verdict


def first_version_arm():
    """The packaged arm as the first version simulated it: 1 ms steps, the constraint stage on."""
    import mujoco

    return with_timestep(viapoint.load_arm(), FIRST_TIMESTEP, enable=mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)


def lever(name: str, kept: bool, number: str, speedup: float | None = None) -> None:
    """Record a lever: ``kept`` is the package's decision, ``speedup`` (> 1: faster with the lever) this run's
    measured gain where the decision rests on speed."""
    verdict = "kept" if kept else "dropped"
    if speedup is not None and kept and speedup < 1 - LEVER_NOISE:
        verdict = "kept, but slower in this run"
    elif speedup is not None and not kept and speedup > 1 + LEVER_NOISE:
        verdict = "dropped, but faster in this run"
    LEVERS.append((name, verdict, number))


def rotations(names: list[str], rounds: int):
    """The order of each round: every candidate goes first equally often (the first pays for cold caches)."""
    for r in range(rounds):
        k = r % len(names)
        yield names[k:] + names[:k]


def race(fns: dict, repeats: int) -> dict[str, float]:
    """Median seconds of each callable, called alternately ``repeats`` times after one warm-up call each."""
    for fn in fns.values():
        fn()
    times = {name: [] for name in fns}
    for order in rotations(list(fns), repeats):
        for name in order:
            start = time.perf_counter()
            fns[name]()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(v) for name, v in times.items()}


def letter_points(arm):
    th = np.linspace(0, 2 * np.pi, 11)
    return arm.home_pen + np.c_[0.06 * np.cos(th) + np.linspace(-0.05, 0.05, 11), 0.035 * np.sin(2 * th)]


# -- planning ---------------------------------------------------------------------------
def bench_planning(arm, repeats: int) -> dict:
    pts = letter_points(arm)
    stroke = arm.home_pen + np.array([[-0.02, 0.0], [0.02, 0.01]])
    cases = {
        "point-to-point 0.3 s": (stroke, 0.3, False),
        "point-to-point 0.5 s": (pts[[0, 5]], 0.5, False),
        "5 via-points, fixed times": (pts[:7], 1.5, False),
        "10 via-points, fixed times": (pts, 2.6, False),
        "10 via-points, free times (fixed-time start, then IPOPT)": (pts, 2.6, True),
    }
    planners = {
        "baseline": Planner(arm, settings=BASELINE),
        "default": Planner(arm),
        "default, no jit": Planner(arm, jit=False),
        "default on IPOPT": Planner(arm, settings=IPOPT),
    }
    for p, T, free in cases.values():
        for pl in planners.values():
            pl.plan(p, duration=T, free_times=free)
    finish_compiling()  # time compiled NLPs, as a warm cache has them
    rows = {}
    for case, (p, T, free) in cases.items():
        fns = {
            name: (lambda pl=pl, p=p, T=T, free=free: pl.plan(p, duration=T, free_times=free))
            for name, pl in planners.items()
        }
        ms = race(fns, repeats if not free else max(3, repeats // 3))
        for name in planners:
            rows[f"{case}: {name} [ms]"] = 1e3 * ms[name]
        rows[f"{case}: baseline / default"] = ms["baseline"] / ms["default"]
        rows[f"{case}: no jit / jit"] = ms["default, no jit"] / ms["default"]
        rows[f"{case}: IPOPT / Newton"] = ms["default on IPOPT"] / ms["default"]
        rows[f"{case}: default intervals"] = len(planners["default"].plan(p, duration=T, free_times=free).t) - 1
    rows.update(bench_plan_calls(arm, repeats))
    lever(
        "jit (compiled NLP, -O1)",
        True,
        f"{rows['10 via-points, fixed times: no jit / jit']:.1f}x on 10 via-points, "
        f"{rows['point-to-point 0.3 s: no jit / jit']:.1f}x on a 0.3 s stroke",
        rows["10 via-points, fixed times: no jit / jit"],
    )
    lever(
        "Newton's method on the KKT equations instead of IPOPT (fixed times)",
        True,
        f"IPOPT takes {rows['point-to-point 0.3 s: IPOPT / Newton']:.2f}x the plan time on a 0.3 s stroke, "
        f"{rows['10 via-points, fixed times: IPOPT / Newton']:.2f}x on 10 via-points",
        rows["10 via-points, fixed times: IPOPT / Newton"],
    )
    return rows


def bench_plan_calls(arm, repeats: int, tasks: int = 20) -> dict:
    """A loop of ``viapoint.plan`` calls (its held planners) against a held :class:`Planner`, on random
    point-to-point tasks; the target is at most 1.5x."""
    rng = np.random.default_rng(0)
    moves = [random_task(arm, rng, via=(0, 0), duration=(0.3, 1.0)) for _ in range(tasks)]
    held = Planner(arm)
    fns = {
        "viapoint.plan": lambda: [viapoint.plan(arm, p, times=t) for p, t in moves],
        "held Planner": lambda: [held.plan(p, times=t) for p, t in moves],
        "a new Planner per call": lambda: [Planner(arm).plan(p, times=t) for p, t in moves],
    }
    ms = race(fns, repeats)
    rows = {f"random point-to-point tasks: {name} [ms]": 1e3 * v / tasks for name, v in ms.items()}
    cached, fresh = ms["viapoint.plan"] / ms["held Planner"], ms["a new Planner per call"] / ms["held Planner"]
    rows[f"random point-to-point tasks: viapoint.plan / held Planner (target <= {PLAN_CALL_TARGET:g})"] = cached
    rows["random point-to-point tasks: a new Planner per call / held Planner"] = fresh
    over = f", over its {PLAN_CALL_TARGET:g}x target" if cached > PLAN_CALL_TARGET else ""
    lever(
        "viapoint.plan reuses a planner per (arm, criterion, settings)",
        True,
        f"{cached:.2f}x a held planner's time{over}; a new planner per call {fresh:.1f}x",
        fresh / cached,
    )
    return rows


def bench_accuracy(arm, tasks: int) -> dict:
    """Worst cost difference to a 4x finer grid and worst execution deviation on random tasks."""
    rows = {}
    for name, settings, sim_arm in (("baseline", BASELINE, first_version_arm()), ("default", DEFAULT, arm)):
        coarse, fine = Planner(arm, settings=settings, jit=False), Planner(arm, settings=settings.finer(4), jit=False)
        rng = np.random.default_rng(2024)
        cost, dev, sizes = [], [], []
        for _ in range(tasks):
            points, times = random_task(arm, rng)
            plan, ref = coarse.plan(points, times=times), fine.plan(points, times=times)
            cost.append(abs(plan.cost - ref.cost) / ref.cost)
            dev.append(viapoint.compare(plan, viapoint.execute(sim_arm, plan, inverse=False)).pen_max_mm)
            sizes.append(len(plan.t) - 1)
        rows[f"{name}: worst cost difference to a 4x finer grid [%]"] = 100 * max(cost)
        rows[f"{name}: worst execution deviation from the plan [mm]"] = max(dev)
        rows[f"{name}: median intervals"] = statistics.median(sizes)
    ok = (
        rows["default: worst cost difference to a 4x finer grid [%]"] < 1
        and rows["default: worst execution deviation from the plan [mm]"] < 0.05
    )
    lever(
        "grid of <= 50 ms intervals, >= 8 per segment, piecewise-linear torque rate",
        ok,
        f"cost within {rows['default: worst cost difference to a 4x finer grid [%]']:.3f}% of 4x finer "
        f"(baseline {rows['baseline: worst cost difference to a 4x finer grid [%]']:.2f}%), execution within "
        f"{rows['default: worst execution deviation from the plan [mm]']:.4f} mm "
        f"(baseline {rows['baseline: worst execution deviation from the plan [mm]']:.4f} mm) on {tasks} random tasks",
    )
    return rows


def bench_planner_levers(
    arm, teaching, primitives: list[tuple[int, ...]], repeats: int, every: list[tuple[int, ...]] | None = None
) -> dict:
    """Planner options against the default, on primitives a learn run planned (4 passes, alternating).

    Solver seconds are summed (plan() wall time adds the same Python work to
    every variant); "default, again" is the default a second time, so its
    ratio shows the noise of the measurement.
    """
    variants = {
        "default": DEFAULT,
        "default, again": DEFAULT,
        "Newton tol 1e-12": dataclasses.replace(DEFAULT, newton_tol=1e-12),
        "IPOPT": IPOPT,
        "IPOPT tol 1e-10": dataclasses.replace(IPOPT, tol=1e-10),
        "IPOPT, MUMPS scaling on": dataclasses.replace(IPOPT, mumps_scaling=True),
        "IPOPT, least-squares multipliers": dataclasses.replace(IPOPT, multiplier_estimate=True),
        "2 RK4 substeps": dataclasses.replace(DEFAULT, substeps=2),
        "baseline": BASELINE,
    }
    planners = {name: Planner(arm, settings=s) for name, s in variants.items()}
    tasks = [(teaching.pen[list(k)], teaching.t[list(k)] - teaching.t[k[0]]) for k in primitives]
    for pl in planners.values():
        for p, t in tasks:
            pl.plan(p, times=t)
    finish_compiling()  # compiles outside the timing
    wall = {n: [] for n in planners}
    iters = {n: [] for n in planners}
    plans = {n: [] for n in planners}
    passes = 4
    orders = rotations(list(planners), passes * len(tasks))
    for _ in range(passes):
        for p, t in tasks:
            for name in next(orders):
                plan = planners[name].plan(p, times=t)
                wall[name].append(plan.solver.seconds)
                iters[name].append(plan.solver.iterations)
                plans[name].append(plan)
    rows = {"primitives": len(tasks)}
    for name in planners:
        rows[f"{name}: median solve [ms]"] = 1e3 * statistics.median(wall[name])
        rows[f"{name}: solver total per pass [s]"] = sum(wall[name]) / passes
        rows[f"{name}: mean iterations"] = float(np.mean(iters[name]))
        rows[f"{name}: total / default"] = sum(wall[name]) / sum(wall["default"])
        rows[f"{name}: total / IPOPT"] = sum(wall[name]) / sum(wall["IPOPT"])

    def largest_differences(a: str, b: str) -> tuple[float, float]:
        """Largest relative cost difference and pen difference [m] between two variants' plans."""
        return (
            max(abs(x.cost - y.cost) / y.cost for x, y in zip(plans[a], plans[b])),
            max(float(np.abs(x.pen - y.pen).max()) for x, y in zip(plans[a], plans[b])),
        )

    tight = "IPOPT tol 1e-10"
    (
        rows["IPOPT tol 1e-6 vs 1e-10: largest relative cost difference"],
        rows["IPOPT tol 1e-6 vs 1e-10: largest pen difference [m]"],
    ) = largest_differences("IPOPT", tight)
    (
        rows["Newton vs IPOPT tol 1e-10: largest relative cost difference"],
        rows["Newton vs IPOPT tol 1e-10: largest pen difference [m]"],
    ) = largest_differences("default", tight)
    (
        rows["Newton tol 1e-8 vs 1e-12: largest relative cost difference"],
        rows["Newton tol 1e-8 vs 1e-12: largest pen difference [m]"],
    ) = largest_differences("default", "Newton tol 1e-12")
    noise = abs(rows["default, again: total / default"] - 1)

    def verdict(name: str, against: str = "default") -> tuple[bool, str]:
        """Kept unless the option is clearly slower; a ratio inside the self-comparison's spread is marked."""
        r = rows[f"{name}: total / {against}"]
        note = f" (inside this run's noise of {noise:.0%})" if abs(r - 1) <= noise else ""
        return r >= 1 - noise, f"without it {r:.2f}x the solver time{note}"

    kept, text = verdict("IPOPT")
    lever(
        "Newton's method on the KKT equations instead of IPOPT, on a learn run's primitives",
        kept,
        f"IPOPT takes {rows['IPOPT: total / default']:.2f}x the solver time; {rows['IPOPT: mean iterations']:.2f} "
        f"against {rows['default: mean iterations']:.2f} iterations; against IPOPT at tol 1e-10 the cost "
        f"differs by at most {rows['Newton vs IPOPT tol 1e-10: largest relative cost difference']:.1e}, the pen "
        f"by {rows['Newton vs IPOPT tol 1e-10: largest pen difference [m]']:.1e} m",
    )
    kept, text = verdict("Newton tol 1e-12")
    lever(
        "Newton's tolerance 1e-8 instead of 1e-12",
        kept,
        f"{text}; {rows['Newton tol 1e-12: mean iterations']:.2f} -> {rows['default: mean iterations']:.2f} "
        f"iterations; cost moves by at most "
        f"{rows['Newton tol 1e-8 vs 1e-12: largest relative cost difference']:.1e}, "
        f"pen by {rows['Newton tol 1e-8 vs 1e-12: largest pen difference [m]']:.1e} m",
    )
    kept, text = verdict(tight, "IPOPT")
    lever(
        "IPOPT (on fixed-time primitives; it now solves free times): tolerance 1e-6 instead of 1e-10",
        kept,
        f"{text}; {rows[tight + ': mean iterations']:.2f} -> {rows['IPOPT: mean iterations']:.2f} iterations; "
        f"cost moves by at most {rows['IPOPT tol 1e-6 vs 1e-10: largest relative cost difference']:.1e}, pen by "
        f"{rows['IPOPT tol 1e-6 vs 1e-10: largest pen difference [m]']:.1e} m",
    )
    lever("IPOPT: MUMPS scaling off", *verdict("IPOPT, MUMPS scaling on", "IPOPT"))
    kept, text = verdict("IPOPT, least-squares multipliers", "IPOPT")
    lever(
        "IPOPT: zero initial multipliers instead of its least-squares estimate (one linear solve less)",
        kept,
        f"{text}; {rows['IPOPT, least-squares multipliers: mean iterations']:.2f} vs "
        f"{rows['IPOPT: mean iterations']:.2f} iterations",
    )
    r = rows["2 RK4 substeps: total / default"]
    lever("2 RK4 substeps per interval", False, f"{r:.2f}x the solver time; not needed at 50 ms intervals", 1 / r)
    lever(
        "planner settings together (on a learn run's primitives)",
        True,
        f"baseline takes {rows['baseline: total / default']:.2f}x the solver time "
        f"(noise: the default against itself {rows['default, again: total / default']:.3f}x)",
    )
    rows.update(bench_warm_start(planners["default"], teaching, every or primitives))
    return rows


def bench_warm_start(planner, teaching, primitives) -> dict:
    """Iterations saved by starting a point-to-point stroke from its neighbour's solution (same grid)."""
    T = teaching
    pairs = []
    known = set(primitives)
    for k in primitives:
        if len(k) == 2 and (k[0], k[1] - 1) in known and k[1] - 1 > k[0]:
            pairs.append(((k[0], k[1] - 1), k))
    cold_it, warm_it, cold_s, warm_s, diff = [], [], [], [], []
    for near, k in pairs[:80]:
        pts, times = T.pen[list(k)], T.t[list(k)] - T.t[k[0]]
        seg = np.diff(times)
        n = planner.segment_intervals(seg, False)
        near_seg = np.diff(T.t[list(near)])
        if planner.segment_intervals(near_seg, False) != n:
            continue
        _, w = planner.plan_fixed(T.pen[list(near)], T.t[list(near)] - T.t[near[0]])
        cold, _ = planner.plan_fixed(pts, times)
        warm, _ = planner.plan_fixed(pts, times, warm=w)
        cold_it.append(cold.solver.iterations)
        warm_it.append(warm.solver.iterations)
        cold_s.append(cold.solver.seconds)
        warm_s.append(warm.solver.seconds)
        diff.append(abs(cold.cost - warm.cost) / cold.cost)
    if not cold_it:
        return {}
    rows = {
        "warm start: strokes": len(cold_it),
        "warm start: cold mean iterations": float(np.mean(cold_it)),
        "warm start: warm mean iterations": float(np.mean(warm_it)),
        "warm start: cold median solve [ms]": 1e3 * statistics.median(cold_s),
        "warm start: warm median solve [ms]": 1e3 * statistics.median(warm_s),
        "warm start: largest relative cost difference": max(diff),
    }
    lever(
        "warm start from the neighbouring stroke's solution",
        False,
        f"{rows['warm start: cold mean iterations']:.2f} -> {rows['warm start: warm mean iterations']:.2f} "
        f"iterations, {rows['warm start: cold median solve [ms]']:.2f} -> "
        f"{rows['warm start: warm median solve [ms]']:.2f} ms; results would depend on what was cached first, "
        "so cached would no longer equal recomputed bit for bit",
    )
    return rows


# -- execution ---------------------------------------------------------------------------
def bench_simulation(arm, repeats: int) -> dict:
    import mujoco

    from viapoint.physics.simulate import mj_inverse_dynamics

    plan = viapoint.plan(arm, letter_points(arm), duration=2.6)
    sim = viapoint.Simulator(arm)
    first = first_version_arm()
    first_sim = viapoint.Simulator(first)
    quiet = viapoint.load_arm(arm.path)
    quiet.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    quiet_sim = viapoint.Simulator(quiet)

    def baseline():
        run = first_sim.execute(plan, inverse=False)
        mj_inverse_dynamics(first, run.q, run.qd)

    batch = [plan] * 8
    s = race(
        {
            "baseline (1 ms, mj_inverse loop)": baseline,
            "1 ms, vectorized inverse": lambda: first_sim.execute(plan),
            "vectorized inverse": lambda: sim.execute(plan),
            "no inverse": lambda: sim.execute(plan, inverse=False),
            "no inverse, sensors disabled": lambda: quiet_sim.execute(plan, inverse=False),
            "8 movements, 1 thread": lambda: sim.execute_many(batch, threads=1),
            "8 movements, 2 threads": lambda: sim.execute_many(batch, threads=2),
        },
        repeats,
    )
    rows = {}
    for name, sec in s.items():
        per = sec / 8 if name.startswith("8 movements") else sec
        rows[f"{name}: per 2.6 s movement [ms]"] = 1e3 * per
        rows[f"{name}: simulated s per wall s"] = 2.6 / per
    samples = np.arange(0.0, 2.6 + 1e-9, 0.02)
    reference = viapoint.execute(with_timestep(arm, REFERENCE_TIMESTEP), plan)
    gap = {
        name: 1e6 * np.abs(viapoint.execute(a, plan).pen_at(samples) - reference.pen_at(samples)).max()
        for name, a in (("1 ms", first), ("default", arm))
    }
    rows[f"1 ms: pen against a {REFERENCE_TIMESTEP * 1e3:g} ms step [um]"] = gap["1 ms"]
    rows[f"default: pen against a {REFERENCE_TIMESTEP * 1e3:g} ms step [um]"] = gap["default"]
    lever(
        "inverse dynamics vectorized (numpy) instead of a Python loop of mj_inverse",
        True,
        f"{rows['baseline (1 ms, mj_inverse loop): simulated s per wall s']:.0f}x -> "
        f"{rows['1 ms, vectorized inverse: simulated s per wall s']:.0f}x real time with the check",
        rows["1 ms, vectorized inverse: simulated s per wall s"]
        / rows["baseline (1 ms, mj_inverse loop): simulated s per wall s"],
    )
    lever(
        f"MuJoCo step {arm.timestep * 1e3:g} ms instead of 1 ms, constraint stage off",
        True,
        f"{rows['1 ms, vectorized inverse: simulated s per wall s']:.0f}x -> "
        f"{rows['vectorized inverse: simulated s per wall s']:.0f}x real time with the check; the pen at the "
        f"20 ms samples {gap['default']:.2f} um from a {REFERENCE_TIMESTEP * 1e3:g} ms step "
        f"(1 ms: {gap['1 ms']:.2f} um)",
        rows["vectorized inverse: simulated s per wall s"] / rows["1 ms, vectorized inverse: simulated s per wall s"],
    )
    lever(
        "sensors disabled",
        False,
        f"{rows['no inverse: per 2.6 s movement [ms]']:.2f} -> "
        f"{rows['no inverse, sensors disabled: per 2.6 s movement [ms]']:.2f} ms (the applied-torque check reads them)",
    )
    lever(
        "parallel rollouts, one MjData per thread (Simulator.execute_many)",
        True,
        f"{rows['8 movements, 1 thread: simulated s per wall s']:.0f}x -> "
        f"{rows['8 movements, 2 threads: simulated s per wall s']:.0f}x real time with the check",
        rows["8 movements, 2 threads: simulated s per wall s"] / rows["8 movements, 1 thread: simulated s per wall s"],
    )
    return rows


# -- whole runs -----------------------------------------------------------------------------
def _in_process_run(seed: int, settings, workers: int, store, first_model: bool = False):
    """The default learn run's trials without its files: (wall s, records, env).

    ``first_model`` simulates at the first version's 1 ms step."""
    start = time.perf_counter()
    run = build(
        viapoint.RunConfig(seed=seed),
        workers,
        store=store,
        settings=settings,
        arm=first_version_arm() if first_model else None,
    )
    records = learn_in_memory(run)
    return time.perf_counter() - start, records, run.env


def bench_runs(seeds: list[int]) -> tuple[dict, list[tuple[int, ...]], list]:
    from viapoint.experiments.runs import learn, read_trials

    rows = {}
    primitives, all_records = [], []
    workers = max(2, min(8, os.cpu_count() or 1))  # the candidate: one worker process per core
    for seed in seeds:  # warm the NLP cache: every structure these runs need is compiled first
        for settings in (BASELINE, DEFAULT, IPOPT):
            _in_process_run(seed, settings, 1, None)
        for settings in (BASELINE, DEFAULT):  # the 1 ms runs take other paths, perhaps other structures
            _in_process_run(seed, settings, 1, None, first_model=True)
    finish_compiling()
    for seed in seeds:
        with tempfile.TemporaryDirectory() as tmp:
            store = Path(tmp) / "store"
            wall_b, rec_b, _ = _in_process_run(seed, BASELINE, 1, None, first_model=True)
            wall_m, rec_m, _ = _in_process_run(seed, DEFAULT, 1, None, first_model=True)
            wall_1, rec_1, env = _in_process_run(seed, DEFAULT, 1, None)
            wall_i, rec_i, _ = _in_process_run(seed, IPOPT, 1, None)
            wall_w, rec_w, _ = _in_process_run(seed, DEFAULT, workers, None)
            wall_f, rec_f, _ = _in_process_run(seed, DEFAULT, workers, store)  # fills the store
            wall_s, rec_s, _ = _in_process_run(seed, DEFAULT, workers, store)  # every primitive from the store
            assert (
                [r.to_json() for r in rec_1]
                == [r.to_json() for r in rec_w]
                == [r.to_json() for r in rec_f]
                == [r.to_json() for r in rec_s]
            )
            start = time.perf_counter()
            learn(viapoint.RunConfig(seed=seed), Path(tmp) / "run", progress=False, store=None)
            wall_learn = time.perf_counter() - start
            start = time.perf_counter()
            learn(viapoint.RunConfig(seed=seed), Path(tmp) / "warm", progress=False, store=store)
            wall_warm = time.perf_counter() - start
            trials = [(Path(tmp) / name / "trials.jsonl").read_bytes() for name in ("run", "warm")]
            assert trials[0] == trials[1]
            all_records.append(read_trials(Path(tmp) / "run"))
        primitives = primitives or list(env.cache)
        rows[f"seed {seed}: baseline trials / final error [mm]"] = f"{len(rec_b)} / {rec_b[-1].mean_error_mm:.4f}"
        rows[f"seed {seed}: default trials / final error [mm]"] = f"{len(rec_1)} / {rec_1[-1].mean_error_mm:.4f}"
        rows[f"seed {seed}: primitives planned"] = len(env.cache)
        rows[f"seed {seed}: plans Newton's method left to IPOPT"] = env.planner.newton_fallbacks
        rows[f"seed {seed}: default at 1 ms trials / final error [mm]"] = (
            f"{len(rec_m)} / {rec_m[-1].mean_error_mm:.4f}"
        )
        rows[f"seed {seed}: baseline, 1 process [s]"] = wall_b
        rows[f"seed {seed}: default at 1 ms, 1 process [s]"] = wall_m
        rows[f"seed {seed}: default, 1 process [s]"] = wall_1
        rows[f"seed {seed}: 1 ms / {env.arm.timestep * 1e3:g} ms step (1 process)"] = wall_m / wall_1
        rows[f"seed {seed}: default, {workers} workers [s]"] = wall_w
        rows[f"seed {seed}: default, {workers} workers, filling an empty primitive store [s]"] = wall_f
        rows[f"seed {seed}: default, {workers} workers, warm primitive store [s]"] = wall_s
        rows[f"seed {seed}: `learn` (files, checkpoints), warm NLP cache [s]"] = wall_learn
        rows[f"seed {seed}: `learn`, warm NLP cache and primitive store [s]"] = wall_warm
        rows[f"seed {seed}: baseline / default (1 process)"] = wall_b / wall_1
        rows[f"seed {seed}: default on IPOPT, 1 process [s]"] = wall_i
        rows[f"seed {seed}: IPOPT / Newton (1 process)"] = wall_i / wall_1
        rows[f"seed {seed}: IPOPT and Newton choose the same trials"] = [r.primitives for r in rec_i] == [
            r.primitives for r in rec_1
        ]
        rows[f"seed {seed}: 1 process / {workers} workers"] = wall_1 / wall_w
    s0 = seeds[0]
    gain = rows[f"seed {s0}: 1 process / {workers} workers"]
    lever(
        f"planning the primitives of a trial on {workers} worker processes by default (`learn --workers` stays)",
        gain > 1.05,
        f"{gain:.2f}x on a whole run (bit-identical trials)",
        gain,
    )
    lever(
        "primitive store on disk",
        True,
        f"a rerun of seed {s0} takes "
        f"{rows[f'seed {s0}: default, {workers} workers, warm primitive store [s]']:.2f} s "
        f"instead of {rows[f'seed {s0}: default, {workers} workers [s]']:.2f} s; filling it costs the first run "
        f"{rows[f'seed {s0}: default, {workers} workers, filling an empty primitive store [s]']:.2f} s",
    )
    return rows, primitives, all_records


def bench_fresh() -> dict:
    """The first default run on a machine: an empty NLP cache, compilation included (a subprocess)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            **os.environ,
            "VIAPOINT_CACHE": str(Path(tmp) / "cache"),
            "VIAPOINT_PRIMITIVE_CACHE": "off",
            "PYTHONPATH": str(Path(__file__).resolve().parents[1]),
        }
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "viapoint.cli", "learn", "--out", str(Path(tmp) / "run"), "--quiet"],
            env=env,
            check=True,
            capture_output=True,
        )
        wall = time.perf_counter() - start
        libraries = len(list((Path(tmp) / "cache" / "jit").glob("nlp_*.so")))
    return {"first default run, empty NLP cache [s]": wall, "NLP structures compiled": libraries}


def bench_hit_rate(seeds=(0, 1, 2, 3, 4)) -> dict:
    """Hits of the primitive store over consecutive default runs of seeds 0-4, starting empty."""
    from viapoint.learning.store import StoreStats

    rows, total = {}, StoreStats()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            wall, records, env = _in_process_run(seed, DEFAULT, 1, Path(tmp))
            st = env.store.stats
            total = StoreStats(total.hits + st.hits, total.misses + st.misses, total.damaged + st.damaged)
            rows[f"seed {seed}: hits / lookups"] = f"{st.hits} / {st.lookups} ({st.hit_rate:.1%})"
            rows[f"seed {seed}: trials / final error [mm] / wall [s]"] = (
                f"{len(records)} / {records[-1].mean_error_mm:.4f} / {wall:.1f}"
            )
    rows["seeds 0-4: hit rate"] = total.hit_rate
    return rows


# -- criteria, learner against extraction -----------------------------------------------------
def bench_criteria(arm, teaching, indices, repeats: int) -> dict:
    """Each criterion through the same via-points: plan time and executed error."""
    from viapoint.physics.planner import CRITERIA

    rows = {}
    for criterion in CRITERIA:
        planner = Planner(arm, criterion)
        pts, times = teaching.pen[indices], teaching.t[indices]
        planner.plan(pts, times=times)
        finish_compiling()

        def once(planner=planner, pts=pts, times=times):
            return planner.plan(pts, times=times)

        ms = 1e3 * race({"plan": once}, repeats)["plan"]
        run = viapoint.execute(arm, planner.plan(pts, times=times), inverse=False)
        err = np.linalg.norm(run.pen_at(teaching.t) - teaching.pen, axis=1)
        rows[f"{criterion}: plan [ms]"] = ms
        rows[f"{criterion}: mean error [mm]"] = float(err.mean() * 1e3)
    return rows


def bench_learning(arm, teaching, records_per_seed) -> tuple[dict, list[int]]:
    """The learner (the whole runs above) against the extraction baseline on the default letter."""
    from viapoint.learning.trial import TrialEnv

    start = time.perf_counter()
    ex = viapoint.extract(TrialEnv(arm, teaching), max_via=12)
    rows = {
        "extraction: interior via-points for 4 mm": ex.via_needed(4.0),
        "extraction: interior via-points for 2 mm": ex.via_needed(2.0),
        "extraction: plans executed": len(ex.counts),
        "extraction: wall [s]": time.perf_counter() - start,
    }
    from viapoint.experiments.summary import paper_criteria
    from viapoint.learning.stages import Yardstick, one_movement

    trials, settled, via4, via2, final = [], [], [], [], []
    for records in records_per_seed:
        one = [r for r in records if one_movement(r, len(teaching.strokes))]
        trials.append(len(records))
        criteria = paper_criteria(records, viapoint.RunConfig(), Yardstick.of(teaching))
        settled.append(criteria["b_trials_to_one_movement"])
        final.append(records[-1].interior_via)  # n_via counts the end point too
        for target, out in ((4.0, via4), (2.0, via2)):
            good = [r.interior_via for r in one if r.mean_error_mm <= target]
            out.append(min(good) if good else None)
    rows.update(
        {
            "learner: seeds": len(records_per_seed),
            "learner: final interior via-points (median)": statistics.median(final),
            "learner: fewest interior via-points of a one-movement trial <= 4 mm (median)": _median(via4),
            "learner: fewest interior via-points of a one-movement trial <= 2 mm (median)": _median(via2),
            "learner: trials to the settled one movement, before the polish (median)": _median(settled),
            "learner: trials in all (median)": statistics.median(trials),
        }
    )
    return rows, ex.indices


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


# -- rendering ----------------------------------------------------------------------------------
def bench_render(arm, teaching, indices) -> dict:
    """Frames per second at 640x480, offscreen EGL, h264 encoding included."""
    from viapoint.media.render import Movement, Writer, write_video

    plan = viapoint.plan(arm, teaching.pen[indices], times=teaching.t[indices])
    run = viapoint.execute(arm, plan, inverse=False)
    movement = Movement(run.t, run.q, run.pen, teaching.pen, teaching.pen[indices], caption="bench")
    writers = {True: Writer(size=(640, 480), antialias=True), False: Writer(size=(640, 480))}
    for w in writers.values():
        w.frame(movement, 0.0)  # the first frame pays for EGL start-up
    frames = len(writers[False].frames(movement, fps=30, hold=0.0))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mp4"
        s = race(
            {
                "baseline (multisampled, render then encode)": lambda: write_video(
                    writers[True].frames(movement, fps=30, hold=0.0), path, fps=30, preset="medium"
                ),
                "multisampled, encoded while rendering": lambda: write_video(
                    writers[True].iter_frames(movement, fps=30, hold=0.0), path, fps=30
                ),
                "no multisampling, render then encode": lambda: write_video(
                    writers[False].frames(movement, fps=30, hold=0.0), path, fps=30
                ),
                "default (no multisampling, encoded while rendering)": lambda: write_video(
                    writers[False].iter_frames(movement, fps=30, hold=0.0), path, fps=30
                ),
                "the same with x264's default preset (medium)": lambda: write_video(
                    writers[False].iter_frames(movement, fps=30, hold=0.0), path, fps=30, preset="medium"
                ),
                "default, render only": lambda: writers[False].frames(movement, fps=30, hold=0.0),
            },
            3,
        )
    rows = {"frames": frames}
    rows.update({f"{name} [frames/s]": frames / sec for name, sec in s.items()})
    fps = {name: frames / sec for name, sec in s.items()}
    # Kept whatever this run's medians of 3 say: the frames are never all held in memory.
    lever(
        "video encoded while rendering (no frame list held in memory)",
        True,
        f"{fps['no multisampling, render then encode']:.1f} -> "
        f"{fps['default (no multisampling, encoded while rendering)']:.1f} frames/s end to end",
    )
    medium = fps["the same with x264's default preset (medium)"]
    lever(
        "x264 preset veryfast instead of ffmpeg's medium",
        True,
        f"{medium:.1f} -> {fps['default (no multisampling, encoded while rendering)']:.1f} frames/s end to end",
        fps["default (no multisampling, encoded while rendering)"] / medium,
    )
    lever(
        "no multisampling (--antialias brings it back)",
        True,
        f"{fps['multisampled, encoded while rendering']:.1f} -> "
        f"{fps['default (no multisampling, encoded while rendering)']:.1f} frames/s end to end",
        fps["default (no multisampling, encoded while rendering)"] / fps["multisampled, encoded while rendering"],
    )
    return rows


#: Rows of the generated recording: the most a recording may have (MAX_RECORDING_ROWS), 30 MB of CSV,
#: 4000 s at 250 Hz.
ANALYZE_ROWS = MAX_RECORDING_ROWS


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
    return {
        "rows": sum(1 for _ in open(recording)) - 1,
        "file [MB]": recording.stat().st_size / 1e6,
        "peak resident memory [MB]": usage.ru_maxrss / 1024,
        "wall [s]": wall,
    }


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


@contextlib.contextmanager
def _primitive_store(value: str):
    """``VIAPOINT_PRIMITIVE_CACHE`` set to ``value`` (a folder, or "off") for the block, for this process and
    the processes it starts: a sweep's workers read it (``learn`` and ``build`` take ``store=`` instead)."""
    saved = os.environ.get("VIAPOINT_PRIMITIVE_CACHE")
    os.environ["VIAPOINT_PRIMITIVE_CACHE"] = value
    try:
        yield
    finally:
        if saved is None:
            del os.environ["VIAPOINT_PRIMITIVE_CACHE"]
        else:
            os.environ["VIAPOINT_PRIMITIVE_CACHE"] = saved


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
    # Every run computes its primitives: a store filled by the first sweep would make the second one free.
    with tempfile.TemporaryDirectory() as tmp, _primitive_store("off"):
        one, one_runs, one_cores = _sweep_wall(runs, Path(tmp) / "jobs1", 1)
        two, two_runs, two_cores = _sweep_wall(runs, Path(tmp) / "jobs2", 2)
        rows.update(
            {
                "1 job: sweep wall [s]": one,
                "2 jobs: sweep wall [s]": two,
                "speed-up, 2 jobs over 1 (target >= 1.7 on 2 cores)": one / two,
                "1 job: run wall [s] (median)": statistics.median(one_runs),
                "2 jobs: run wall [s] (median)": statistics.median(two_runs),
                "1 job: cores used (the runs' CPU s per sweep wall s)": one_cores,
                "2 jobs: cores used (the runs' CPU s per sweep wall s)": two_cores,
            }
        )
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
        rows.update(
            {
                "ray (2 CPUs): sweep wall [s], start-up excluded": on_ray,
                "ray: run wall [s] (median)": statistics.median(ray_runs),
                "ray: cores used (the runs' CPU s per sweep wall s)": ray_cores,
                "ray over the 2-job pool: sweep wall ratio": on_ray / two,
                "ray overhead per run against the 2-job pool [s]": (on_ray - two) / len(runs),
            }
        )
    return rows


#: The text-length section: (letters, text); the 3-word phrase last. Each is learned from scratch on its seeds.
TEXT_LENGTHS = ((1, "a"), (3, "mix"), (5, "hello"), (7, "minimum"), (11, "handwriting"), (13, "quick brown fox"))


def rk4_step_us(repeats: int = 7, steps: int = 2000) -> float:
    """The machine's speed in the unit a run spends most of its time in: one MuJoCo RK4 step of the
    packaged arm [us], the median of ``repeats`` rollouts of ``steps`` steps on this thread."""
    import mujoco
    from mujoco import rollout

    arm = viapoint.load_arm()
    data = mujoco.MjData(arm.model)
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.empty(mujoco.mj_stateSize(arm.model, kind))
    mujoco.mj_getState(arm.model, data, start, kind)
    control = np.zeros((1, steps, arm.model.nu))
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        rollout.rollout(arm.model, data, start[None], control)
        times.append(time.perf_counter() - begin)
    return 1e6 * statistics.median(times) / steps


def bench_text_length(seeds=(0, 1, 2), jobs: int = 2, out: Path = Path("renders")) -> dict:
    """Trials, CPU time (one core) and via-points of whole learn runs against the text's length, with the store
    off so that every primitive is computed; the slope of log CPU time against log letters, fitted over the
    words. The machine's speed (:func:`rk4_step_us`) is measured before and after the runs, because the time
    targets are for this machine and its speed varies from day to day. Writes ``text_length.md`` and
    ``text_length.csv`` and the figure ``figures/text_length.png``."""
    import tempfile

    from viapoint.experiments.suite import suite_runs
    from viapoint.experiments.sweep import run_sweep, write_results
    from viapoint.media.sweep_figures import write_length_figure

    runs = suite_runs([text for _, text in TEXT_LENGTHS], seeds, viapoint.RunConfig())
    step_before = rk4_step_us()
    with tempfile.TemporaryDirectory() as tmp, _primitive_store("off"):
        table = run_sweep(runs, Path(tmp), jobs=jobs, progress=False)
    step_after = rk4_step_us()
    letters = dict((text, n) for n, text in TEXT_LENGTHS)
    rows = [
        {
            "text": r.varied["teaching.source"],
            "letters": letters[r.varied["teaching.source"]],
            "seed": r.config.seed,
            **{
                k: row.get(k)
                for k in (
                    "converged",
                    "legible",
                    "trials",
                    "final_via",
                    "final_primitives",
                    "final_mean_error_pct",
                    "final_max_error_pct",
                    "cpu_s",
                    "wall_s",
                    "error",
                )
            },
        }
        for r, row in zip(runs, table)
    ]
    for row in rows:  # as the suite tables count them: each primitive's end is not a via-point of its own
        row["interior_via"] = None if row.get("error") else interior_via(row)
    write_results(rows, out / "text_length.csv")
    lines = [
        "| text | letters | seed | converged | legible | trials | interior via-points | mean / max [% of letter size] "
        "| CPU [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['text']} | {r['letters']} | {r['seed']} | {r['converged']} | {r['legible']} | {r['trials']} "
        f"| {r['interior_via']} | {r['final_mean_error_pct']:.2f} / {r['final_max_error_pct']:.1f} "
        f"| {r['cpu_s']:.1f} |"
        for r in rows
        if not r.get("error")
    ]
    words = [r for r in rows if " " not in r["text"] and not r.get("error")]
    fit = {
        name: float(np.polyfit(np.log([r["letters"] for r in words]), np.log([float(r[key]) for r in words]), 1)[0])
        for name, key in (("CPU time", "cpu_s"), ("trials", "trials"), ("interior via-points", "interior_via"))
    }
    lines.append("")
    lines += [f"slope of log {name} against log letters (words): {v:.2f}" for name, v in fit.items()]
    lines.append(
        f"machine: one RK4 step of the arm took {step_before:.1f} us before the runs and {step_after:.1f} us after"
    )
    atomic_write_text(out / "text_length.md", "\n".join(lines) + "\n")
    write_length_figure(rows, out / "figures" / "text_length.png")
    medians = {}
    for n, text in TEXT_LENGTHS:
        done = [r for r in rows if r["text"] == text and not r.get("error")]
        medians.update(_run_medians(f"{text!r} ({n} letters)", done))
    return {
        **medians,
        **{f"slope: log {k} / log letters": v for k, v in fit.items()},
        "runs converged and legible": sum(bool(r["converged"]) and bool(r["legible"]) for r in rows),
        "runs": len(rows),
        "RK4 step of the arm before / after the runs [us]": f"{step_before:.1f} / {step_after:.1f}",
    }


def bench_cma_workers(repeats: int = 3, trials: int = 200) -> dict:
    """Wall time of a CMA-ES run on 'a' (9 points, seed 0) whose generations are computed on 1 and on 2
    worker processes (the candidates of a generation are independent), alternately; the trials must be
    the same bit for bit."""
    import dataclasses

    from viapoint.experiments.config import preset
    from viapoint.experiments.runs import build, learn_in_memory

    config = dataclasses.replace(preset("cma"), trials=trials)
    config = dataclasses.replace(config, baseline=dataclasses.replace(config.baseline, points=9))
    trials_of: dict[int, list[str]] = {}

    def run(workers: int):
        records = learn_in_memory(build(config, workers=workers, store=None))
        trials_of[workers] = [r.to_json() for r in records]

    wall = race({"1 worker": lambda: run(1), "2 workers": lambda: run(2)}, repeats)
    return {
        "median wall [s], 1 worker": round(wall["1 worker"], 2),
        "median wall [s], 2 workers": round(wall["2 workers"], 2),
        "ratio 2 workers / 1": round(wall["2 workers"] / wall["1 worker"], 3),
        "trials identical": trials_of[1] == trials_of[2],
        "cores available": round(_cores_available(), 2),
    }


def bench_second_pruning(seeds=(0, 1, 2), text: str = "hello", jobs: int = 2) -> dict:
    """CPU time (one core, store off) of whole runs of ``text`` with the default curriculum and with it
    cut before its second pruning, the two of each seed run at once so that they share the machine."""
    from viapoint.experiments.sweep import SweepRun, run_name, run_sweep

    default = viapoint.RunConfig()
    curricula = {"all stages": default.stages, "without the second pruning": default.stages[:-1]}
    runs = []
    for seed in seeds:
        for label, stages in curricula.items():
            varied = {"seed": seed, "stages": len(stages)}
            config = dataclasses.replace(
                default, seed=seed, stages=stages, teaching=dataclasses.replace(default.teaching, source=text)
            )
            runs.append((label, SweepRun(run_name(varied), varied, config)))
    with tempfile.TemporaryDirectory() as tmp, _primitive_store("off"):
        table = run_sweep([r for _, r in runs], Path(tmp), jobs=jobs, progress=False)
    rows: dict[str, list] = {label: [] for label in curricula}
    for (label, _), row in zip(runs, table):
        rows[label].append(row)
    out = {}
    for label, done in rows.items():
        out.update(_run_medians(f"{text!r}, {label}", done))
    with_it, without = (_median([r["cpu_s"] for r in rows[label]]) for label in curricula)
    out["CPU ratio, all stages / without the second pruning"] = with_it / without
    return out


def _run_medians(name: str, done: list[dict]) -> dict:
    """Median CPU time, trials and interior via-points of finished runs' result rows."""
    return {
        f"{name}: CPU s, median of {len(done)} seeds": _median([r["cpu_s"] for r in done]),
        f"{name}: trials, median": _median([r["trials"] for r in done]),
        f"{name}: interior via-points, median": _median([interior_via(r) for r in done]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=15, help="timings per candidate (default 15)")
    parser.add_argument(
        "--json",
        default="renders/bench.json",
        help="results file (default renders/bench.json, the tracked one: rewritten)",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds of whole learn runs (default 0)")
    parser.add_argument(
        "--only",
        choices=[
            "analyze",
            "planning",
            "sweeps",
            "render",
            "simulation",
            "text-length",
            "second-pruning",
            "cma-workers",
        ],
        default=None,
        help="run one section only (printed, no JSON)",
    )
    parser.add_argument("--tasks", type=int, default=12, help="random tasks of the accuracy check (default 12)")
    parser.add_argument("--fresh", action="store_true", help="also time a first run on an empty NLP cache")
    parser.add_argument("--hit-rate", action="store_true", help="also measure the store's hit rate over seeds 0-4")
    args = parser.parse_args()
    if args.only == "analyze":
        _print({"analyze, 1 M-row recording (the limit)": bench_analyze()})
        return
    if args.only == "planning":
        _print({"planning median": bench_planning(viapoint.load_arm(), args.repeats)})
        return
    if args.only == "text-length":
        _print({"text length: whole runs, store off": bench_text_length(tuple(args.seeds))})
        return
    if args.only == "second-pruning":
        _print({"the second pruning's cost on whole runs, side by side": bench_second_pruning(tuple(args.seeds))})
        return
    if args.only == "cma-workers":
        _print({"CMA-ES generations on 1 and 2 workers, 200 trials of 'a'": bench_cma_workers()})
        return
    if args.only == "sweeps":
        _print({"sweeps: 8 runs, 1 and 2 jobs, process pool and Ray": bench_sweeps()})
        return
    if args.only == "simulation":
        _print({"simulation": bench_simulation(viapoint.load_arm(), args.repeats)})
        for name, verdict, number in LEVERS:
            print(f"  [{verdict:7s}] {name}: {number}")
        return
    if args.only == "render":  # through 12 evenly spaced samples of 'a' instead of the extraction's
        arm = viapoint.load_arm()
        teaching = viapoint.letter("a", arm)
        _print({"rendering 640x480": bench_render(arm, teaching, np.linspace(0, len(teaching.t) - 1, 12).astype(int))})
        for name, verdict, number in LEVERS:
            print(f"  [{verdict:7s}] {name}: {number}")
        return
    arm = viapoint.load_arm()
    teaching = viapoint.letter("a", arm)
    results = {"planning median": bench_planning(arm, args.repeats)}
    results["grid accuracy on random tasks"] = bench_accuracy(arm, args.tasks)
    results["simulation"] = bench_simulation(arm, args.repeats)
    results["whole default learn runs"], primitives, records = bench_runs(args.seeds)
    rng = np.random.default_rng(0)
    sample = [primitives[i] for i in sorted(rng.choice(len(primitives), min(150, len(primitives)), replace=False))]
    results["planner levers on a learn run's primitives"] = bench_planner_levers(
        arm, teaching, sample, args.repeats, primitives
    )
    if args.fresh:
        results["first run on a fresh machine"] = bench_fresh()
    if args.hit_rate:
        results["primitive store over seeds 0-4"] = bench_hit_rate()
    results["learner against extraction"], indices = bench_learning(arm, teaching, records)
    results["criteria through the extraction's 12 via-points"] = bench_criteria(arm, teaching, indices, args.repeats)
    results["rendering 640x480"] = bench_render(arm, teaching, indices)
    results["analyze, 1 M-row recording (the limit)"] = bench_analyze()
    results["sweeps: 8 runs, 1 and 2 jobs, process pool and Ray"] = bench_sweeps()
    results["CMA-ES generations on 1 and 2 workers, 200 trials of 'a'"] = bench_cma_workers()
    _print(results)
    print("\nlevers")
    for name, verdict, number in LEVERS:
        print(f"  [{verdict:7s}] {name}: {number}")
    results["levers"] = [{"lever": n, "verdict": v, "measured": m} for n, v, m in LEVERS]
    # Levers measured once during development and not rerun here are described in the docs.
    results["levers_not_rerun"] = "docs/performance.md#development-measurements-not-rerun-by-the-bench"
    atomic_write_text(Path(args.json), json.dumps(results, indent=2))
    print(f"\nwrote {args.json}")


def _print(results: dict) -> None:
    for section, rows in results.items():
        print(f"\n{section}")
        for name, value in rows.items():
            shown = f"{value:10.3f}" if isinstance(value, float) else f"{value!s:>10}"
            print(f"  {name:80s} {shown}")


if __name__ == "__main__":
    main()
