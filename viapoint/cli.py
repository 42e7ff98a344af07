"""The ``viapoint`` command."""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import json
import math
import os
import re
import shlex
import sys
from pathlib import Path

import numpy as np

from viapoint import __version__
from viapoint.errors import InvalidInput, Terminated, ViapointError
from viapoint.physics.planner import CRITERIA

#: The default `check` movement, relative to the writing area's centre [m].
DEFAULT_CHECK_OFFSETS = ((-0.06, -0.02), (-0.02, 0.03), (0.02, -0.01), (0.05, 0.025), (0.07, -0.02))
#: Spacing [s] of the executed path that `extract` writes to its JSON.
EXECUTED_PATH_DT = 0.01
#: A point argument "x,y" or a size "WxH": argparse must not read "-0.05,0.4" or "-5x10" as an option.
_POINT = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?[0-9.eE+-]+[,x]-?[0-9.eE+-]+$")


class _Parser(argparse.ArgumentParser):
    """Usage errors on one line, as every other error of the command line."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a point is 'x,y' in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"a point must be finite, got {text!r}")
    return x, y


def _trial_budget(text: str):
    """``--trials``: a positive integer, or "auto"."""
    if text == "auto":
        return text
    try:
        return _positive(int)(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a positive integer or auto, got {text!r}") from None


def _positive(kind):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"expected a positive finite {kind.__name__}, got {text!r}")
        return value

    return parse


def _size_mm(text: str):
    if text in ("native", "auto"):
        return text
    try:
        w, h = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size is WIDTHxHEIGHT in mm (e.g. 130x250), auto or native, got {text!r}"
        ) from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return (w, h)


# -- configuration from the command line ----------------------------------------------
QUIET_HELP = "no progress bar (none either where stderr is not a terminal)"
#: The configuration field each named flag sets: a ``--set`` of the same field beside it is refused.
FLAG_FIELDS = {
    "letter": "teaching.source",
    "size": "teaching.size_mm",
    "duration": "teaching.duration_s",
    "seed": "seed",
    "trials": "trials",
    "criterion": "criterion",
    "model": "model",
}


def _check_set_beside(args, setters: dict[str, str]) -> None:
    """Refuse a ``--set`` of a field, or of a table that holds it (``--set 'teaching={source="l"}'``), that
    something else given sets too (``setters``: field -> what sets it): neither may win silently."""
    keys = {item.partition("=")[0].strip() for item in getattr(args, "set", None) or [] if "=" in item}
    for field, setter in setters.items():
        for key in keys:
            if field == key or field.startswith(key + "."):
                raise InvalidInput(f"{setter} and --set {key}=... both set {field}: give one of them")


def _base_config(args):
    """The RunConfig of --config or --preset, then --set, then the global --model (for learn, config and suite)."""
    from viapoint.experiments.config import load_config, override
    from viapoint.experiments.presets import preset

    _check_set_beside(
        args, {f: f"--{flag}" for flag, f in FLAG_FIELDS.items() if getattr(args, flag, None) is not None}
    )
    path = getattr(args, "config", None)
    if path and args.preset != "default":
        raise InvalidInput("give --config or --preset, not both")
    config = None
    if not path and args.preset == "default" and getattr(args, "resume", False) and getattr(args, "out", None):
        from viapoint.experiments.runs import CONFIG, run_config

        if os.path.lexists(Path(args.out) / CONFIG):  # a resumed run goes on with its own configuration
            config = override(run_config(Path(args.out)), args.set or [])  # read as the run folder's files are
    if config is None:
        config = override(load_config(path) if path else preset(args.preset), args.set or [])
    if getattr(args, "model", None) is not None:
        config = dataclasses.replace(config, model=str(args.model))
    return config


def _run_config(args):
    """The RunConfig of ``learn``'s arguments: preset or file, then --set, then the named flags."""
    from viapoint.experiments.config import RunConfig

    config = _base_config(args)
    teaching = config.teaching
    if args.letter is not None:
        teaching = dataclasses.replace(teaching, source=args.letter)
    if args.size is not None:
        teaching = dataclasses.replace(teaching, size_mm=args.size)
    if args.duration is not None:
        teaching = dataclasses.replace(teaching, duration_s=args.duration)
    changes = {"teaching": teaching}
    for name in ("seed", "trials", "criterion"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    return RunConfig(**{**{f.name: getattr(config, f.name) for f in dataclasses.fields(config)}, **changes})


def _check_points(points) -> None:
    from viapoint.limits import check_at_most

    if points:
        check_at_most(len(points), "MAX_PLAN_POINTS", "--points: a count of")


def _arm(args):
    from viapoint.physics.arm import load_arm

    return load_arm(args.model)


def _teaching(source: str, arm, size="auto", duration=None):
    from viapoint.data.sources import teaching_trajectory

    size_m = {"native": None, "auto": "auto"}.get(size) if isinstance(size, str) else (size[0] * 1e-3, size[1] * 1e-3)
    return teaching_trajectory(source, arm, size=size_m, duration=duration)


# -- commands ---------------------------------------------------------------------
def _cmd_check(args) -> int:
    from viapoint.physics.check import FOLLOW_MM, compare, departure, write_report
    from viapoint.physics.planner import COST_UNITS, Planner
    from viapoint.physics.simulate import execute

    _check_points(args.points)
    arm = _arm(args)
    points = np.array(args.points, dtype=float) if args.points else arm.home_pen + np.array(DEFAULT_CHECK_OFFSETS)
    pl = Planner(arm, args.criterion).plan(points, duration=args.duration, free_times=args.free_times)
    run = execute(arm, pl)
    cmp = compare(pl, run)
    files = write_report(pl, run, cmp, Path(args.out))
    print(
        f"{len(points)} points, {pl.duration:.3f} s, criterion {pl.criterion}, "
        f"cost {pl.cost:.4f} {COST_UNITS[pl.criterion]}, "
        f"solver {pl.solver.status} in {pl.solver.iterations} iterations ({pl.solver.seconds * 1e3:.1f} ms)"
    )
    print(f"{'':28s}{'max':>12s}{'rms':>12s}")
    print(f"{'planned vs applied [N m]':28s}{cmp.tau_applied_max:12.3e}{cmp.tau_applied_rms:12.3e}")
    print(f"{'planned vs inverse [N m]':28s}{cmp.tau_inverse_max:12.3e}{cmp.tau_inverse_rms:12.3e}")
    print(f"{'planned vs executed pen [mm]':28s}{cmp.pen_max_mm:12.3e}{cmp.pen_rms_mm:12.3e}")
    for path in files.values():
        print(f"wrote {path}")
    why = departure(cmp)
    if why is None:
        print(
            f"the execution follows the plan: pen within {FOLLOW_MM:g} mm, joint torques up to "
            f"{cmp.peak_torque_nm:.3g} N m"
        )
        return 0
    print(f"the execution does NOT follow the plan: {why}; the movement is too fast: give a longer --duration")
    return 1


def _cmd_learn(args) -> int:
    import logging

    from viapoint.data.sources import source_label
    from viapoint.experiments.runs import learn_and_finish
    from viapoint.learning.agent import BASELINE_KINDS

    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    config = _run_config(args)
    preset = "" if args.config or args.preset == "default" else f"-{args.preset}"
    out = Path(args.out or f"runs/{source_label(config.teaching.source)}{preset}-seed{config.seed}")
    _, summary = learn_and_finish(config, out, resume=args.resume, progress=not args.quiet, workers=args.workers)
    print(json.dumps(summary["final"]))
    if summary["converged"]:
        at_budget = summary["trials"] == summary["budget"]
        spent = " (the polish stages are sized to use the trials the budget leaves)" if at_budget else ""
        print(f"converged: one movement per stroke after {summary['trials']} trials{spent}")
    else:
        print(
            f"NOT converged: stopped {summary['stopped']} after {summary['trials']} trials "
            f"(stage {summary['final']['stage']} of {len(config.stages)}); "
            + (
                "a baseline plays its best movement once its search has used its trials: "
                "more trials with --resume replay it, a larger --trials from the start searches longer"
                if config.agent.kind in BASELINE_KINDS
                else f"continue with --out {shlex.quote(str(out))} --resume --trials N (N > {summary['budget']})"
            )
        )
    print(_legibility_line(summary))
    # Figs. 7-12 as written: a run that never left stage 1 has no Fig. 9.
    numbers = sorted(int(m.group(1)) for p in out.glob("fig*.png") if (m := re.match(r"fig(\d+)_", p.name)))
    written = ", ".join(f"fig{n}" for n in numbers)
    print(f"wrote {out}/config.toml, trials.jsonl, summary.json, final.npz, figures {written} and final_ink.png")
    return 0


def _legibility_line(summary: dict) -> str:
    """The last trial's errors against the letter size, and whether they read as the letter."""
    from viapoint.experiments.summary import ended_on_one_movement
    from viapoint.media.figures import errors_of_letter_size, legibility_limits

    final, rule = summary["final"], summary["legibility"]
    one = ended_on_one_movement(summary)
    return (
        f"last trial {final['trial']}{'' if one else ' (not yet one movement per stroke)'}: "
        f"{'legible' if rule['legible'] else 'NOT legible'}, "
        f"{errors_of_letter_size(final['mean_error_mm'], final['max_error_mm'], rule)} "
        f"of the {rule['letter_size_mm']:.0f} mm letter size {legibility_limits(rule)}"
    )


def _cmd_config(args) -> int:
    from viapoint.experiments.config import to_toml

    sys.stdout.write(to_toml(_base_config(args)))
    return 0


def _cmd_sweep(args) -> int:
    import logging

    from viapoint.experiments.sweep import check_backend, load_spec, open_sweep, run_sweep
    from viapoint.io import safe_component
    from viapoint.limits import check_at_most

    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    if args.model is not None:
        raise InvalidInput('a sweep takes its arm model from the spec: model = "PATH" under [base] or as an axis')
    spec = Path(args.spec)
    text, runs = load_spec(spec)
    check_backend(args.backend, args.address)
    default = spec if spec.is_dir() else Path("sweeps") / safe_component(spec.stem, "sweep")
    out = Path(args.out) if args.out else default
    jobs = args.jobs or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    check_at_most(jobs, "MAX_PROCESSES", "--jobs")  # before the sweep folder is written
    open_sweep(out, text, runs)
    where = {
        "local": f"a local process pool of {jobs} workers",
        "ray": f"the Ray cluster at {args.address}" if args.address else f"a local Ray instance of {jobs} CPUs",
    }
    print(f"sweep of {len(runs)} runs into {out} on {where[args.backend]}")
    try:
        table = run_sweep(runs, out, jobs=jobs, progress=not args.quiet, backend=args.backend, address=args.address)
    except (KeyboardInterrupt, Terminated) as exc:
        print(
            f"interrupted: finished runs are kept; rerun `viapoint sweep {out}` to complete the rest", file=sys.stderr
        )
        return _interrupted_status(exc)
    counts = {s: sum(1 for r in table if r["status"] == s) for s in ("finished", "skipped", "failed")}
    converged = sum(1 for r in table if r.get("converged") is True)
    print(
        f"{len(table)} runs: {counts['finished']} ran now, {counts['skipped']} skipped (finished before), "
        f"{counts['failed']} failed; {converged} converged"
    )
    for r in table:
        if r["status"] == "failed":
            print(f"  failed: {r['run']}: {r['error']} (see {out / 'runs' / r['run'] / 'error.txt'})")
    print(f"wrote {out / 'results.csv'}; figures across seeds: viapoint report {out}")
    return 1 if counts["failed"] else 0


def _cmd_report(args) -> int:
    from viapoint.experiments.report import write_report

    files = write_report(Path(args.sweep_dir), Path(args.out) if args.out else None)
    for path in files.values():
        print(f"wrote {path}")
    return 0


def _pick_trial(records: list, which: str):
    """``--trial``: 'first', 'last' or a trial number -> that record; raises InvalidInput."""
    if which == "first":
        return records[0]
    if which == "last":
        return records[-1]
    try:
        n = int(which)
    except ValueError:
        raise InvalidInput(f"--trial must be first, last or a number, got {which!r}") from None
    for r in records:
        if r.trial == n:
            return r
    raise InvalidInput(f"trial {n} is not in this run (trials {records[0].trial}..{records[-1].trial})")


def _cmd_render(args) -> int:
    import time

    from viapoint.media.render import (
        MAX_STRIP_FRAMES,
        Movement,
        Writer,
        check_fps,
        check_frame_count,
        check_video_path,
        check_writable,
        keyframe_strip,
        parse_size,
        write_png,
        write_video,
    )

    size = parse_size(args.size)  # size, fps, strip and video path are checked before any work
    check_fps(args.fps)
    if args.strip_frames > MAX_STRIP_FRAMES:
        raise InvalidInput(f"--strip-frames must be at most {MAX_STRIP_FRAMES}, got {args.strip_frames}")
    if args.out:
        check_video_path(Path(args.out))
    if args.strip:
        check_writable(Path(args.strip))
    start = time.perf_counter()
    if args.plan:
        from viapoint.physics.planner import Planner
        from viapoint.physics.simulate import execute

        _check_points(args.points)
        check_frame_count([args.duration], args.fps, args.speed, 0.5)
        out = check_video_path(Path(args.out) if args.out else Path("runs/plan.mp4"))
        writer = Writer(size=size, camera=args.camera, antialias=args.antialias)
        arm = _arm(args)
        points = np.array(args.points, dtype=float) if args.points else arm.home_pen + np.array(DEFAULT_CHECK_OFFSETS)
        pl = Planner(arm).plan(points, duration=args.duration)
        run = execute(arm, pl, inverse=False)
        movements = [Movement(run.t, run.q, run.pen, via=points, caption=f"planned movement, {len(points)} points")]
    else:
        if args.run_dir is None:
            raise InvalidInput("give a learn run folder, or --plan")
        if args.points:
            raise InvalidInput("--points are the via-points of a --plan movement: give --plan, or leave them out")
        from viapoint.experiments.runs import (
            montage_records,
            read_trials,
            record_duration,
            replay_env,
            run_config,
            trial_movement,
        )

        run_dir = Path(args.run_dir)
        config = run_config(run_dir)
        records = read_trials(run_dir)
        if not records:
            raise InvalidInput(f"{run_dir} holds no trials yet")
        env = replay_env(config)
        for r in records:  # a record must fit this run's trajectory and stages before it is replayed
            try:
                r.check(K=env.K, stages=len(config.stages))
            except InvalidInput as exc:
                raise InvalidInput(f"{run_dir / 'trials.jsonl'} line {r.trial}: {exc}") from None
        picks = montage_records(records, config.stages) if args.montage else [(None, _pick_trial(records, args.trial))]
        check_frame_count(
            [record_duration(env, r) for _, r in picks], args.fps, args.speed, 0.8 if len(picks) > 1 else 0.5
        )
        # Beside the run folder, named after it: runs of different sweeps that share a name do not collide.
        folder = Path(os.path.abspath(run_dir))
        default_out = folder.parent / f"{folder.name}-{'montage' if args.montage else f'trial{picks[0][1].trial}'}.mp4"
        if not run_dir.is_absolute():
            default_out = Path(os.path.relpath(default_out))
        out = check_video_path(Path(args.out) if args.out else default_out)  # before the movements are replayed
        writer = Writer(size=size, camera=args.camera, antialias=args.antialias)
        if args.montage:
            movements = [
                trial_movement(env, r, f"{label}\ntrial {r.trial}: {r.n_via} via-points, {r.mean_error_mm:.2f} mm")
                for label, r in picks
            ]
        else:
            movements = [trial_movement(env, picks[0][1], stages=config.stages)]
    hold = 0.8 if len(movements) > 1 else 0.5
    check_frame_count([m.t[-1] - m.t[0] for m in movements], args.fps, args.speed, hold)
    if args.strip:
        strip_path = write_png(keyframe_strip(writer, movements[-1], count=args.strip_frames), Path(args.strip))
        print(f"wrote {strip_path}")
    count = [0]

    def frames():  # rendered while ffmpeg encodes the previous ones
        for mv in movements:
            for image in writer.iter_frames(mv, fps=args.fps, speed=args.speed, hold=hold):
                count[0] += 1
                yield image

    write_video(frames(), out, fps=args.fps)
    seconds = time.perf_counter() - start
    print(
        f"wrote {out}: {count[0]} frames {size[0]}x{size[1]} at {args.fps} fps "
        f"({count[0] / seconds:.1f} frames/s end to end)"
    )
    return 0


def _cmd_extract(args) -> int:
    from viapoint.io import atomic_write_text
    from viapoint.learning.extract import extract
    from viapoint.learning.stages import Yardstick
    from viapoint.learning.trial import TrialEnv
    from viapoint.limits import check_at_most
    from viapoint.media.figures import write_extraction_figure

    check_at_most(args.max_via, "MAX_EXTRACT_VIA", "--max-via")
    arm = _arm(args)
    teaching = _teaching(args.letter, arm, args.size, args.duration)
    ex = extract(TrialEnv(arm, teaching, args.criterion), max_via=args.max_via, threshold_mm=args.threshold)
    yardstick = Yardstick.of(teaching)
    legible = [yardstick.legible_errors(m, x) for m, x in zip(ex.mean_error_mm, ex.max_error_mm)]
    print(f"{'interior via-points':>19s} {'mean [mm]':>10s} {'max [mm]':>10s}  legible")
    for n, m, x, ok in zip(ex.counts, ex.mean_error_mm, ex.max_error_mm, legible):
        print(f"{n:19d} {m:10.3f} {x:10.3f}  {'yes' if ok else 'no'}")
    first = next((int(n) for n, ok in zip(ex.counts, legible) if ok), None)
    rule = yardstick.rule
    size = f"{yardstick.letter_size_mm:.1f} mm letter size"
    limits = f"mean at most {rule.mean_pct:g}%, max at most {rule.max_pct:g}% of the {size}"
    if first is None:
        print(f"not legible ({limits}) up to {int(ex.counts[-1])} interior via-points")
    else:
        print(f"legible ({limits}) first at {first} interior via-points")
    print(f"primitives: {[list(p) for p in ex.primitives]}")
    out = Path(args.out)
    stride = max(1, round(EXECUTED_PATH_DT / arm.timestep))
    data = {
        "teaching": teaching.name,
        "criterion": args.criterion,
        "via_points": ex.counts.tolist(),
        "mean_error_mm": ex.mean_error_mm.tolist(),
        "max_error_mm": ex.max_error_mm.tolist(),
        "indices": ex.indices,
        "primitives": [list(p) for p in ex.primitives],
        "history": [[list(p) for p in step] for step in ex.history],
        "via_needed": {"4mm": ex.via_needed(4.0), "2mm": ex.via_needed(2.0)},
        "letter_size_mm": yardstick.letter_size_mm,
        "legible": legible,
        "first_legible_via": first,
        "executed_t": ex.motion.t[::stride].tolist(),
        "executed_pen": ex.motion.pen[::stride].tolist(),
    }
    atomic_write_text(out / "extraction.json", json.dumps(data))
    png = write_extraction_figure(ex, teaching, out)
    print(f"wrote {out / 'extraction.json'} and {png}")
    return 0


def _cmd_analyze(args) -> int:
    from viapoint.analysis.movement import MIN_MOVING_SPEED, analyze, check_cutoff
    from viapoint.data.sources import is_lasa, is_recording
    from viapoint.io import atomic_write_text
    from viapoint.media.figures import write_analysis_figures

    check_cutoff(args.cutoff)
    teaching = None
    recorded = args.teach is not None and (is_recording(args.teach) or is_lasa(args.teach))
    if args.size is not None and (args.teach is None or recorded):
        size = args.size if isinstance(args.size, str) else "x".join(f"{v:g}" for v in args.size)
        raise InvalidInput(
            f"--size {size} places a text --teach; "
            + ("give --teach TEXT" if args.teach is None else f"{args.teach!r} is compared in its own coordinates")
        )
    if recorded:
        teaching = _recording(args.teach, args.duration)  # in its own coordinates, as the recordings are
    elif args.teach is not None:
        teaching = _teaching(args.teach, _arm(args), args.size or "auto")
    results, filtered, minima, lines = [], [], [], []
    for path in args.files:  # every file is read and analysed before anything is printed or written
        rec = _recording(path, args.duration)
        result, pen, mins = analyze(rec, teaching, cutoff=args.cutoff)
        results.append(result)
        filtered.append((rec.t, pen))
        minima.append(mins)
        line = f"{result.name}: {result.duration_s:.2f} s, {result.minima} speed minima"
        if result.peak_speed_m_s < MIN_MOVING_SPEED:
            line += f" (the pen rests: peak speed {result.peak_speed_m_s * 1e3:.2f} mm/s)"
        if teaching is not None:
            line += (
                f", error {result.time_aligned_error_mm:.2f} mm time-aligned, "
                f"{result.shape_error_mm:.2f} mm shape against {teaching.name}"
            )
        lines.append(line)
    print("\n".join(lines))
    out = Path(args.out)
    files = write_analysis_figures(results, filtered, minima, teaching, out)
    atomic_write_text(
        out / "analysis.json",
        json.dumps(
            {
                "teaching": teaching.name if teaching is not None else None,
                "cutoff_hz": args.cutoff,
                "trials": [dataclasses.asdict(r) for r in results],
            },
            indent=2,
        ),
    )
    print(f"wrote {out / 'analysis.json'} and {len(files)} figures")
    return 0


def _recording(source: str, duration: float | None = None):
    """A recording file (``duration`` [s]: that of an x,y file), or a LASA demonstration in its own
    coordinates and clock."""
    from viapoint.data import lasa
    from viapoint.data.sources import _lasa_spec, check_source, is_lasa
    from viapoint.data.trajectory import load_recording

    source = check_source(source)
    if is_lasa(source):
        return lasa.demonstration(*_lasa_spec(source))
    return load_recording(source, duration)


def _cmd_compare(args) -> int:
    from viapoint.experiments.compare import CASES, run_comparison, summarize
    from viapoint.experiments.suite import expand_sources

    if args.config or args.preset != "default" or args.set or args.model is not None:
        raise InvalidInput(
            "--agents compares presets as they are, on the packaged arm: give no --config, --preset, --set or --model"
        )
    sources = expand_sources(args.sources or list(CASES))
    out = Path(args.out)
    rows = run_comparison(
        sources, args.seeds, out, args.agents, jobs=args.jobs, budget=args.budget, progress=not args.quiet
    )
    for s in summarize(rows):
        print(
            f"{s['budget']:>5} {s['source']:>14} {s['agent']:>10}: {s['legible']} of {s['runs']} legible, "
            f"median mean error {s['final_mean_error_mm'] or float('nan'):.2f} mm"
        )
    failed = [r for r in rows if r.get("error")]
    for r in failed:
        print(f"  failed: {r['agent']} {r['source']} seed {r['seed']}: {r['error']}")
    print(f"wrote {out / 'compare.md'}, compare.csv and compare_*.png")
    return 1 if failed else 0


def _cmd_suite(args) -> int:
    from viapoint.experiments.suite import expand_sources, run_suite

    if args.agents:
        return _cmd_compare(args)
    if args.budget is not None:
        raise InvalidInput("--budget is for a comparison of agents: give --agents too")

    _check_set_beside(args, {"seed": "--seeds", "teaching.source": "the suite's sources"})
    base = _base_config(args)
    if base.model_path is not None:  # a wrong --model is named before any run starts
        from viapoint.physics.arm import load_arm

        load_arm(base.model_path)
    sources = expand_sources(args.sources or ["letters", "words", "phrases", "lasa"])
    rows = run_suite(sources, args.seeds, Path(args.out), base=base, jobs=args.jobs, progress=not args.quiet)
    done = [r for r in rows if not r.get("error")]
    ratios = [r["ratio_mean"] for r in done if "ratio_mean" in r]
    print(
        f"{sum(bool(r['converged']) for r in done)} of {len(rows)} runs converged; learner / greedy mean error: "
        f"median {np.median(ratios):.2f}, worst {max(ratios):.2f}"
        if ratios
        else "no run finished"
    )
    for r in rows:
        if r.get("error"):
            print(f"  failed: {r['source']} seed {r['seed']}: {r['error']}")
    print(f"wrote {Path(args.out) / 'suite.md'} and suite.csv")
    return 1 if len(done) < len(rows) else 0  # as sweep: any failed run fails the command


def _cmd_cache(args) -> int:
    from viapoint.learning import store
    from viapoint.physics import nlp_cache

    root = store.default_store_dir()
    if args.clear:
        if root is not None and root.is_dir():
            store.check_clearable(root)  # before anything is deleted
        folder, files, freed = nlp_cache.clear()
        print(f"cleared {folder}: removed {files} files, {freed / 2**20:.1f} MiB")
        if root is not None and root.is_dir():
            contexts = store.clear(root)
            print(
                f"cleared {root}: removed {len(contexts)} contexts, {sum(u[2] for u in contexts)} primitives, "
                f"{sum(u[3] for u in contexts) / 2**20:.1f} MiB"
            )
        return 0
    i = nlp_cache.info()
    print(f"folder      {i.folder}")
    print(f"libraries   {i.libraries} ({i.verified} verified, {i.libraries - i.verified} to be compiled again)")
    print(
        f"size        {i.bytes / 2**20:.1f} MiB of a {i.cap_bytes / 2**20:.0f} MiB cap "
        "(least recently used libraries are evicted beyond it)"
    )
    print(f"builds      {i.builds} build folders (in progress, or left by killed compiles)")
    if root is None:
        print("primitives  off (VIAPOINT_PRIMITIVE_CACHE=off)")
    else:
        contexts = store.usage(root) if root.is_dir() else []
        print(
            f"primitives  {root}: {len(contexts)} contexts, {sum(u[2] for u in contexts)} primitives, "
            f"{sum(u[3] for u in contexts) / 2**20:.1f} MiB of a {store.STORE_CAP_BYTES / 2**20:.0f} MiB cap "
            "(least recently used contexts are evicted beyond it)"
        )
    return 0


# -- the parser ---------------------------------------------------------------------
def _subparser(sub, name: str, help_text: str) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help_text, description=help_text)
    p._negative_number_matcher = _POINT  # "-0.05,0.4" is a point, not an option
    return p


def _teaching_options(p: argparse.ArgumentParser, default_letter: str | None) -> None:
    p.add_argument(
        "--letter",
        default=default_letter,
        help="Hershey 'scripts' letters or word, a t,x,y CSV/NPY file, or lasa:SHAPE[:DEMO]"
        + (f" (default {default_letter})" if default_letter else " (default from the configuration: a)"),
    )
    p.add_argument(
        "--size",
        type=_size_mm,
        default=None if default_letter is None else "auto",
        metavar="WxH",
        help="box the trajectory is scaled into, in mm; auto (default): text at the "
        "default 'a''s letter size, smaller only where it would leave the "
        "workspace, recordings into 130x250; native: a recording's own coordinates",
    )
    p.add_argument(
        "--duration",
        type=_positive(float),
        default=None,
        help="pen-down writing time [s] (default: follows the path length, or the recording's clock)",
    )


def _add_sweep_commands(sub) -> None:
    from viapoint.experiments.sweep import BACKENDS

    sweep = _subparser(sub, "sweep", "run a sweep spec (base configuration x axes) on all cores or on Ray")
    sweep.add_argument("spec", help="sweep spec TOML ([base], [axes] or [[runs]]), or a sweep folder to resume")
    sweep.add_argument("--out", default=None, help="sweep folder (default sweeps/SPEC_NAME)")
    sweep.add_argument(
        "--jobs",
        type=_positive(int),
        default=None,
        help="local: worker processes; ray without --address: CPUs of the local instance (default all cores)",
    )
    sweep.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local process pool, or ray (pip install 'viapoint[ray]'; default local)",
    )
    sweep.add_argument(
        "--address",
        default=None,
        help="with --backend ray: the cluster, e.g. HEAD_IP:6379 (default: a local Ray instance)",
    )
    sweep.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    sweep.set_defaults(func=_cmd_sweep)

    report = _subparser(sub, "report", "figures and tables across the seeds of a sweep, beside the paper's numbers")
    report.add_argument("sweep_dir", help="a sweep folder (written by viapoint sweep)")
    report.add_argument("--out", default=None, help="output folder (default the sweep folder)")
    report.set_defaults(func=_cmd_report)


def build_parser() -> argparse.ArgumentParser:
    from viapoint.experiments.presets import PRESETS

    parser = _Parser(prog="viapoint", description="Learn a handwritten letter through via-points on a simulated arm.")
    parser.add_argument(
        "--model",
        default=None,
        help="MJCF arm file (default models/arm.xml); not for sweep, whose spec names its model, or suite --agents",
    )
    parser.add_argument("--version", action="version", version=f"viapoint {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    check = _subparser(sub, "check", "plan a movement, execute it in MuJoCo, compare torques and paths")
    check.add_argument(
        "--points",
        type=_point,
        nargs="+",
        metavar="X,Y",
        help="pen positions in metres, start first and end last (default: 5 points around the writing centre)",
    )
    check.add_argument("--duration", type=_positive(float), default=1.6, help="movement time [s] (default 1.6)")
    check.add_argument("--free-times", action="store_true", help="optimize the pass times")
    check.add_argument("--criterion", choices=CRITERIA, default="ctc", help="planning criterion (default ctc)")
    check.add_argument("--out", default="runs/check", help="output folder (default runs/check)")
    check.set_defaults(func=_cmd_check)

    learn = _subparser(sub, "learn", "learn a letter through via-points (the paper's experiment)")
    learn.add_argument("--config", default=None, help="TOML run configuration (see `viapoint config`)")
    learn.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="default",
        help="a named configuration: " + "; ".join(f"{k}: {v[0]}" for k, v in sorted(PRESETS.items())),
    )
    learn.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a configuration field, e.g. --set agent.gamma=0.3 --set stages.2.threshold_pct=4",
    )
    _teaching_options(learn, None)
    learn.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    learn.add_argument(
        "--trials",
        type=_trial_budget,
        default=None,
        help="trial budget, a number or auto (default auto: max(1000, 6 x teaching samples)); the polish "
        "stage is sized to use the trials its stages before it leave",
    )
    learn.add_argument("--criterion", choices=CRITERIA, default=None, help="planning criterion (default ctc)")
    learn.add_argument(
        "--out",
        default=None,
        help="run folder (default runs/SOURCE-seedSEED; runs/SOURCE-PRESET-seedSEED with --preset)",
    )
    learn.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    learn.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    learn.add_argument(
        "--workers",
        type=_positive(int),
        default=None,
        help="processes planning each trial's new primitives (default 1, this process: "
        "primitives take milliseconds, less than a round trip to a worker; results do not "
        "depend on it)",
    )
    learn.set_defaults(func=_cmd_learn)

    config = _subparser(sub, "config", "print a full run configuration as TOML (the defaults, or a preset)")
    config.add_argument(
        "--preset", choices=sorted(PRESETS), default="default", help="which configuration (default default)"
    )
    config.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a configuration field")
    config.set_defaults(func=_cmd_config)

    extract = _subparser(sub, "extract", "Wada & Kawato greedy via-point extraction (the baseline)")
    _teaching_options(extract, "a")
    extract.add_argument(
        "--max-via",
        type=int,
        default=12,
        help="most interior via-points, between the movement's ends (default 12; learn's counts add the end)",
    )
    extract.add_argument("--threshold", type=float, default=0.0, help="stop at this mean error [mm] (default 0)")
    extract.add_argument("--criterion", choices=CRITERIA, default="ctc", help="planning criterion (default ctc)")
    extract.add_argument("--out", default="runs/extract", help="output folder (default runs/extract)")
    extract.set_defaults(func=_cmd_extract)

    analyze = _subparser(sub, "analyze", "speed minima (and errors against a teaching trajectory) of pen recordings")
    analyze.add_argument("files", nargs="+", help="CSV/NPY files of t,x,y in seconds and metres, or lasa:SHAPE:DEMO")
    analyze.add_argument(
        "--teach",
        default=None,
        help="compare with this letter, CSV/NPY trajectory or lasa:SHAPE:DEMO (default: no comparison)",
    )
    analyze.add_argument(
        "--size",
        type=_size_mm,
        default=None,
        metavar="WxH",
        help="with a text --teach: its box in mm, or auto (default, as for learn); "
        "recordings and LASA demonstrations keep their own coordinates",
    )
    analyze.add_argument("--cutoff", type=_positive(float), default=10.0, help="low-pass cut-off [Hz] (default 10)")
    analyze.add_argument(
        "--duration",
        type=_positive(float),
        default=None,
        help="duration [s] of x,y recordings, which have no time column (taken as evenly sampled); "
        "t,x,y recordings keep their own clock",
    )
    analyze.add_argument("--out", default="runs/analysis", help="output folder (default runs/analysis)")
    analyze.set_defaults(func=_cmd_analyze)

    render = _subparser(sub, "render", "headless video of a learn run's trial, a montage, or a planned movement")
    render.add_argument("run_dir", nargs="?", default=None, help="a learn run folder (runs/NAME)")
    render.add_argument("--trial", default="last", help="first, last or a trial number (default last)")
    render.add_argument(
        "--montage", action="store_true", help="first trial, stage ends and final movement in one video"
    )
    render.add_argument(
        "--camera", default="top", help="top, oblique, or paper: straight down, framing the writing (default top)"
    )
    render.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (default 640x480, at most 1280x720)")
    render.add_argument("--fps", type=_positive(float), default=30.0, help="video frames per second (default 30)")
    render.add_argument(
        "--speed", type=_positive(float), default=1.0, help="simulated seconds per video second (default 1)"
    )
    render.add_argument(
        "--out",
        default=None,
        help="video path, .mp4 (h264) or .gif (default: beside the run folder RUN, RUN-trialN.mp4 or "
        "RUN-montage.mp4; runs/plan.mp4 for --plan)",
    )
    render.add_argument(
        "--antialias", action="store_true", help="multisampled frames: smoother lines, about 1.6x slower"
    )
    render.add_argument("--strip", default=None, metavar="PNG", help="also write a keyframe strip of the last movement")
    render.add_argument("--strip-frames", type=_positive(int), default=6, help="keyframes in the strip (default 6)")
    render.add_argument("--plan", action="store_true", help="render a planned movement instead of a run")
    render.add_argument(
        "--points",
        type=_point,
        nargs="+",
        metavar="X,Y",
        help="with --plan: pen positions [m] (default the five points of check)",
    )
    render.add_argument("--duration", type=_positive(float), default=1.6, help="with --plan: movement time [s]")
    render.set_defaults(func=_cmd_render)

    suite = _subparser(sub, "suite", "learn letters, words and LASA shapes over seeds, each beside greedy extraction")
    suite.add_argument(
        "sources",
        nargs="*",
        help="teaching sources, or the groups letters, words, phrases, lasa (six shapes) and lasa:all "
        "(default: letters words phrases lasa)",
    )
    suite.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (default 0 1 2)")
    suite.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel runs (default all cores)")
    suite.add_argument("--config", default=None, help="base TOML run configuration")
    suite.add_argument(
        "--preset", choices=sorted(PRESETS), default="default", help="base configuration (default default)"
    )
    suite.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a base configuration field")
    suite.add_argument("--out", default="runs/suite", help="suite folder (default runs/suite)")
    suite.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    suite.add_argument(
        "--agents",
        nargs="+",
        metavar="PRESET",
        help="compare agents (presets, e.g. default paper random cma cma_count ppo) at the default learner's "
        "trial count on each case and seed, instead of the learner beside greedy extraction (default sources: "
        "'a', five letters, three words, three LASA shapes)",
    )
    suite.add_argument(
        "--budget", type=_positive(int), default=None, help="with --agents: also run every agent at this many trials"
    )
    suite.set_defaults(func=_cmd_suite)

    cache = _subparser(
        sub, "cache", "report on (--info) or empty (--clear) the caches of compiled NLPs and of executed primitives"
    )
    what = cache.add_mutually_exclusive_group(required=True)
    what.add_argument("--info", action="store_true", help="folders, libraries, primitives, sizes and caps")
    what.add_argument("--clear", action="store_true", help="delete every compiled library and stored primitive")
    cache.set_defaults(func=_cmd_cache)
    _add_sweep_commands(sub)
    return parser


def _refuse_unknown(parser: argparse.ArgumentParser, command: str | None, extra: list[str]) -> None:
    """Exit with a usage error naming the unknown arguments, the nearest option of ``command`` and its help."""
    commands = next((a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction)), {})
    target = commands.get(command, parser) if command else parser
    known = {o for p in {parser, target} for action in p._actions for o in action.option_strings}
    options = sorted(o for o in known if o.startswith("--"))
    typed = [e.split("=")[0] for e in extra if e.startswith("-") and e.split("=")[0] not in known]
    near = [m for e in typed for m in difflib.get_close_matches("--" + e.lstrip("-"), options, n=1)]
    own = {o for action in target._actions for o in action.option_strings}
    near = [m if m in own else f"{m} (before the command)" for m in dict.fromkeys(near)]
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    target.error(f"unrecognized arguments: {' '.join(extra)}{hint}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        _refuse_unknown(parser, args.command, extra)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except (ViapointError, OSError) as exc:
        print(f"viapoint {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Terminated) as exc:
        print(
            f"viapoint {args.command}: interrupted; finished runs are kept and the same command resumes the rest",
            file=sys.stderr,
        )
        return _interrupted_status(exc)


def _interrupted_status(exc: BaseException) -> int:
    """The shell's exit status of a process ended by the signal behind ``exc``: 128 + its number."""
    return exc.code if isinstance(exc, Terminated) and isinstance(exc.code, int) else 130


if __name__ == "__main__":
    sys.exit(main())
