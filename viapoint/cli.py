"""The ``viapoint`` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from viapoint.errors import InvalidInput, ViapointError
from viapoint.planner import CRITERIA

#: The default `check` movement, relative to the writing area's centre [m].
DEFAULT_CHECK_OFFSETS = ((-0.06, -0.02), (-0.02, 0.03), (0.02, -0.01), (0.05, 0.025), (0.07, -0.02))


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a point is 'x,y' in metres, got {text!r}") from None
    return x, y


def _cmd_check(args) -> int:
    from viapoint.arm import load_arm
    from viapoint.check import compare, write_report
    from viapoint.planner import plan
    from viapoint.simulate import execute

    arm = load_arm(args.model)
    if args.points:
        points = np.array(args.points, dtype=float)
    else:
        points = arm.home_pen + np.array(DEFAULT_CHECK_OFFSETS)
    pl = plan(arm, points, duration=args.duration, free_times=args.free_times, criterion=args.criterion)
    run = execute(arm, pl)
    cmp = compare(pl, run)
    files = write_report(pl, run, cmp, Path(args.out))
    print(f"{len(points)} points, {pl.duration:.3f} s, criterion {pl.criterion}, cost {pl.cost:.4f}, "
          f"solver {pl.solver.status} in {pl.solver.iterations} iterations ({pl.solver.seconds * 1e3:.1f} ms)")
    print(f"{'':28s}{'max':>12s}{'rms':>12s}")
    print(f"{'planned vs applied [N m]':28s}{cmp.tau_applied_max:12.3e}{cmp.tau_applied_rms:12.3e}")
    print(f"{'planned vs inverse [N m]':28s}{cmp.tau_inverse_max:12.3e}{cmp.tau_inverse_rms:12.3e}")
    print(f"{'planned vs executed pen [mm]':28s}{cmp.pen_max_mm:12.3e}{cmp.pen_rms_mm:12.3e}")
    for kind, path in files.items():
        print(f"wrote {path}")
    return 0


def _cmd_learn(args) -> int:
    import json
    import logging

    from viapoint.arm import load_arm
    from viapoint.learn import LearnConfig, finish_run, learn

    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    arm = load_arm(args.model)
    teaching = _teaching(args.letter, arm)
    config = LearnConfig(letter=args.letter, seed=args.seed, trials=args.trials, criterion=args.criterion)
    out = Path(args.out or f"runs/{args.letter}-seed{args.seed}")
    learner = learn(arm, teaching, config, out, resume=args.resume, progress=not args.quiet)
    summary = finish_run(learner, out)
    print(json.dumps(summary["final"]))
    print(f"wrote {out}/trials.jsonl, summary.json, final.npz and figures fig7-fig12")
    return 0


def _cmd_render(args) -> int:
    import time

    from viapoint.arm import load_arm
    from viapoint.render import (Movement, Writer, check_video_path, keyframe_strip, montage_records, parse_size,
                                 pick_trial, trial_movement, write_png, write_video)

    size = parse_size(args.size)
    writer = Writer(size=size, camera=args.camera)  # checks camera and size before any work
    if args.out:
        check_video_path(Path(args.out))
    start = time.perf_counter()
    if args.plan:
        from viapoint.planner import plan
        from viapoint.simulate import execute

        arm = load_arm(args.model)
        points = np.array(args.points, dtype=float) if args.points else arm.home_pen + np.array(DEFAULT_CHECK_OFFSETS)
        pl = plan(arm, points, duration=args.duration)
        run = execute(arm, pl, inverse=False)
        movements = [Movement(run.t, run.q, run.pen, via=points, caption=f"planned movement, {len(points)} points")]
        name = "plan"
    else:
        if args.run_dir is None:
            raise InvalidInput("give a learn run folder, or --plan")
        from viapoint.learn import Learner, read_trials, run_config

        run_dir = Path(args.run_dir)
        records = read_trials(run_dir)
        config = run_config(run_dir)
        arm = load_arm(args.model)
        learner = Learner(arm, _teaching(config.letter, arm), config)
        if args.montage:
            movements = [trial_movement(learner, r, f"{label}\ntrial {r['trial']}: {r['n_via']} via-points, "
                                        f"{r['mean_error_mm']:.2f} mm") for label, r in montage_records(records)]
            name = f"{run_dir.name}-montage"
        else:
            record = pick_trial(records, args.trial)
            movements = [trial_movement(learner, record)]
            name = f"{run_dir.name}-trial{record['trial']}"
    out = check_video_path(Path(args.out or f"renders/{name}.mp4"))
    if args.strip:
        strip_path = write_png(keyframe_strip(writer, movements[-1], count=args.strip_frames), Path(args.strip))
        print(f"wrote {strip_path}")
    frames = []
    for mv in movements:
        frames += writer.frames(mv, fps=args.fps, speed=args.speed, hold=0.8 if len(movements) > 1 else 0.5)
    write_video(frames, out, fps=args.fps)
    seconds = time.perf_counter() - start
    print(f"wrote {out}: {len(frames)} frames {size[0]}x{size[1]} at {args.fps} fps "
          f"({len(frames) / seconds:.1f} frames/s end to end)")
    return 0


def _teaching(arg: str, arm):
    from viapoint.letters import letter, load_trajectory

    return load_trajectory(arg, arm) if Path(arg).suffix in (".csv", ".npy") else letter(arg, arm)


def _cmd_extract(args) -> int:
    import json

    from viapoint.arm import load_arm
    from viapoint.extract import extract
    from viapoint.figures import write_extraction_figure
    from viapoint.io import atomic_write_text

    arm = load_arm(args.model)
    teaching = _teaching(args.letter, arm)
    ex = extract(arm, teaching, max_via=args.max_via, threshold_mm=args.threshold, criterion=args.criterion)
    print(f"{'via-points':>10s} {'mean [mm]':>10s} {'max [mm]':>10s}")
    for n, m, x in zip(ex.counts, ex.mean_error_mm, ex.max_error_mm):
        print(f"{n:10d} {m:10.3f} {x:10.3f}")
    print(f"indices: {ex.indices}")
    out = Path(args.out)
    data = {
        "teaching": teaching.name,
        "criterion": args.criterion,
        "via_points": ex.counts.tolist(),
        "mean_error_mm": ex.mean_error_mm.tolist(),
        "max_error_mm": ex.max_error_mm.tolist(),
        "indices": ex.indices,
        "history": ex.history,
        "via_needed": {"4mm": ex.via_needed(4.0), "2mm": ex.via_needed(2.0)},
        "executed_t": ex.run.t[::10].tolist(),
        "executed_pen": ex.run.pen[::10].tolist(),
    }
    atomic_write_text(out / "extraction.json", json.dumps(data))
    png = write_extraction_figure(ex, teaching.pen, out)
    print(f"wrote {out / 'extraction.json'} and {png}")
    return 0


def _cmd_analyze(args) -> int:
    import dataclasses
    import json

    from viapoint.analysis import analyze, load_recording
    from viapoint.arm import load_arm
    from viapoint.figures import write_analysis_figures
    from viapoint.io import atomic_write_text

    teaching = _teaching(args.teach, load_arm(args.model))
    results, filtered, minima = [], [], []
    for path in args.files:
        rec = load_recording(path)
        result, pen, mins = analyze(rec, teaching.t, teaching.pen, cutoff=args.cutoff)
        results.append(result)
        filtered.append((rec.t, pen))
        minima.append(mins)
        print(f"{result.name}: {result.duration_s:.2f} s, {result.minima} speed minima, error "
              f"{result.time_aligned_error_mm:.2f} mm time-aligned, {result.shape_error_mm:.2f} mm shape")
    out = Path(args.out)
    files = write_analysis_figures(results, filtered, minima, teaching.pen, out)
    atomic_write_text(out / "analysis.json", json.dumps({"teaching": teaching.name, "cutoff_hz": args.cutoff,
                                                         "trials": [dataclasses.asdict(r) for r in results]}, indent=2))
    print(f"wrote {out / 'analysis.json'} and {len(files)} figures")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="viapoint", description="Learn a handwritten letter through via-points on a simulated arm."
    )
    parser.add_argument("--model", default=None, help="MJCF arm file (default models/arm.xml)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    check = sub.add_parser("check", help="plan a movement, execute it in MuJoCo, compare torques and paths")
    check.add_argument("--points", type=_point, nargs="+", metavar="X,Y",
                       help="pen positions in metres, start first and end last (default: 5 points around the writing centre)")
    check.add_argument("--duration", type=float, default=1.6, help="movement time [s] (default 1.6)")
    check.add_argument("--free-times", action="store_true", help="optimize the pass times")
    check.add_argument("--criterion", choices=CRITERIA, default="ctc", help="planning criterion")
    check.add_argument("--out", default="renders/check", help="output folder (default renders/check)")
    check.set_defaults(func=_cmd_check)

    learn = sub.add_parser("learn", help="learn a letter through via-points (the paper's experiment)")
    learn.add_argument("--letter", default="a",
                       help="Hershey 'scripts' letter or joined word, or a t,x,y CSV/NPY teaching trajectory (default a)")
    learn.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    learn.add_argument("--trials", type=int, default=500, help="trial budget (default 500)")
    learn.add_argument("--criterion", choices=CRITERIA, default="ctc", help="planning criterion")
    learn.add_argument("--out", default=None, help="run folder (default runs/LETTER-seedSEED)")
    learn.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    learn.add_argument("--quiet", action="store_true", help="no progress bar")
    learn.set_defaults(func=_cmd_learn)

    extract = sub.add_parser("extract", help="Wada & Kawato greedy via-point extraction (the baseline)")
    extract.add_argument("--letter", default="a", help="letter, or a CSV/NPY teaching trajectory (default a)")
    extract.add_argument("--max-via", type=int, default=12, help="via-point budget (default 12)")
    extract.add_argument("--threshold", type=float, default=0.0, help="stop at this mean error [mm] (default 0)")
    extract.add_argument("--criterion", choices=CRITERIA, default="ctc", help="planning criterion")
    extract.add_argument("--out", default="renders/extract", help="output folder (default renders/extract)")
    extract.set_defaults(func=_cmd_extract)

    analyze = sub.add_parser("analyze", help="speed minima and errors of recorded pen data (Figs. 2-5)")
    analyze.add_argument("files", nargs="+", help="CSV files of t,x,y in seconds and metres, one per trial")
    analyze.add_argument("--teach", default="a", help="teaching letter or CSV/NPY trajectory (default a)")
    analyze.add_argument("--cutoff", type=float, default=10.0, help="low-pass cut-off [Hz] (default 10)")
    analyze.add_argument("--out", default="renders/analysis", help="output folder (default renders/analysis)")
    analyze.set_defaults(func=_cmd_analyze)

    render = sub.add_parser("render", help="headless video of a learn run's trial, a montage, or a planned movement")
    render.add_argument("run_dir", nargs="?", default=None, help="a learn run folder (runs/NAME)")
    render.add_argument("--trial", default="last", help="first, last or a trial number (default last)")
    render.add_argument("--montage", action="store_true", help="first trial, stage ends and final movement in one video")
    render.add_argument("--camera", default="top", help="top or oblique (default top)")
    render.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (default 640x480, at most 1280x720)")
    render.add_argument("--fps", type=float, default=30.0, help="video frames per second (default 30)")
    render.add_argument("--speed", type=float, default=1.0, help="simulated seconds per video second (default 1)")
    render.add_argument("--out", default=None, help="video path, .mp4 (h264) or .gif (default renders/NAME.mp4)")
    render.add_argument("--strip", default=None, metavar="PNG", help="also write a keyframe strip of the last movement")
    render.add_argument("--strip-frames", type=int, default=6, help="keyframes in the strip (default 6)")
    render.add_argument("--plan", action="store_true", help="render a planned movement instead of a run")
    render.add_argument("--points", type=_point, nargs="+", metavar="X,Y", help="with --plan: pen positions [m]")
    render.add_argument("--duration", type=float, default=1.6, help="with --plan: movement time [s]")
    render.set_defaults(func=_cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except ViapointError as exc:
        print(f"viapoint {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"viapoint {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
