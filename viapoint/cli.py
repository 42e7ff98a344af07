"""The ``viapoint`` command."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from viapoint.errors import InvalidInput, ViapointError
from viapoint.physics.planner import CRITERIA

#: The default `check` movement, relative to the writing area's centre [m].
DEFAULT_CHECK_OFFSETS = ((-0.06, -0.02), (-0.02, 0.03), (0.02, -0.01), (0.05, 0.025), (0.07, -0.02))
#: A point argument "x,y": argparse must not read "-0.05,0.4" as an option.
_POINT = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?[0-9.eE+-]+,-?[0-9.eE+-]+$")


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a point is 'x,y' in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"a point must be finite, got {text!r}")
    return x, y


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
    if text == "native":
        return text
    try:
        w, h = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size is WIDTHxHEIGHT in mm (e.g. 130x250) or native, got {text!r}") from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return (w, h)


# -- configuration from the command line ----------------------------------------------
def _run_config(args):
    """The RunConfig of ``learn``'s arguments: preset or file, then --set, then the named flags."""
    from viapoint.experiments.config import RunConfig, load_config, override
    from viapoint.experiments.presets import preset

    config = load_config(args.config) if args.config else preset(args.preset)
    if args.config and args.preset != "default":
        raise InvalidInput("give --config or --preset, not both")
    config = override(config, args.set or [])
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
    if args.model is not None:
        changes["model"] = str(args.model)
    return RunConfig(**{**{f.name: getattr(config, f.name) for f in dataclasses.fields(config)}, **changes})


def _arm(args):
    from viapoint.physics.arm import load_arm

    return load_arm(args.model)


def _teaching(source: str, arm, size=(130.0, 250.0), duration=None):
    from viapoint.data.sources import teaching_trajectory

    size_m = None if size == "native" else (size[0] * 1e-3, size[1] * 1e-3)
    return teaching_trajectory(source, arm, size=size_m, duration=duration)


# -- commands ---------------------------------------------------------------------
def _cmd_check(args) -> int:
    from viapoint.physics.check import compare, write_report
    from viapoint.physics.planner import Planner
    from viapoint.physics.simulate import execute

    arm = _arm(args)
    points = np.array(args.points, dtype=float) if args.points else arm.home_pen + np.array(DEFAULT_CHECK_OFFSETS)
    pl = Planner(arm, args.criterion).plan(points, duration=args.duration, free_times=args.free_times)
    run = execute(arm, pl)
    cmp = compare(pl, run)
    files = write_report(pl, run, cmp, Path(args.out))
    print(f"{len(points)} points, {pl.duration:.3f} s, criterion {pl.criterion}, cost {pl.cost:.4f}, "
          f"solver {pl.solver.status} in {pl.solver.iterations} iterations ({pl.solver.seconds * 1e3:.1f} ms)")
    print(f"{'':28s}{'max':>12s}{'rms':>12s}")
    print(f"{'planned vs applied [N m]':28s}{cmp.tau_applied_max:12.3e}{cmp.tau_applied_rms:12.3e}")
    print(f"{'planned vs inverse [N m]':28s}{cmp.tau_inverse_max:12.3e}{cmp.tau_inverse_rms:12.3e}")
    print(f"{'planned vs executed pen [mm]':28s}{cmp.pen_max_mm:12.3e}{cmp.pen_rms_mm:12.3e}")
    for path in files.values():
        print(f"wrote {path}")
    return 0


def _cmd_learn(args) -> int:
    import logging

    from viapoint.experiments.runs import finish_run, learn

    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    config = _run_config(args)
    name = Path(config.teaching.source).stem if config.teaching.source.endswith((".csv", ".npy")) \
        else config.teaching.source.replace(":", "-")
    out = Path(args.out or f"runs/{name}-seed{config.seed}")
    run = learn(config, out, resume=args.resume, progress=not args.quiet, workers=args.workers)
    summary = finish_run(run, out)
    print(json.dumps(summary["final"]))
    if summary["converged"]:
        print(f"converged: one movement per stroke after {summary['trials']} trials")
    else:
        print(f"NOT converged: stopped {summary['stopped']} after {summary['trials']} trials "
              f"(stage {summary['final']['stage']} of {len(config.stages)}); continue with --resume --trials N")
    print(f"wrote {out}/config.toml, trials.jsonl, summary.json, final.npz and figures fig7-fig12")
    return 0


def _cmd_config(args) -> int:
    from viapoint.experiments.config import to_toml
    from viapoint.experiments.presets import preset

    sys.stdout.write(to_toml(preset(args.preset)))
    return 0


def _cmd_render(args) -> int:
    import time

    from viapoint.media.render import (Movement, Writer, check_frame_count, check_video_path, keyframe_strip,
                                       montage_records, parse_size, pick_trial, trial_movement, write_png,
                                       write_video)

    size = parse_size(args.size)
    writer = Writer(size=size, camera=args.camera, antialias=args.antialias)  # checks camera and size before any work
    if args.out:
        check_video_path(Path(args.out))
    if args.strip and args.strip_frames < 1:
        raise InvalidInput(f"--strip-frames must be at least 1, got {args.strip_frames}")
    start = time.perf_counter()
    if args.plan:
        from viapoint.physics.planner import Planner
        from viapoint.physics.simulate import execute

        arm = _arm(args)
        points = np.array(args.points, dtype=float) if args.points else arm.home_pen + np.array(DEFAULT_CHECK_OFFSETS)
        pl = Planner(arm).plan(points, duration=args.duration)
        run = execute(arm, pl, inverse=False)
        movements = [Movement(run.t, run.q, run.pen, via=points, caption=f"planned movement, {len(points)} points")]
        name = "plan"
    else:
        if args.run_dir is None:
            raise InvalidInput("give a learn run folder, or --plan")
        from viapoint.experiments.runs import read_trials, replay_env, run_config

        run_dir = Path(args.run_dir)
        config = run_config(run_dir)
        records = read_trials(run_dir)
        if not records:
            raise InvalidInput(f"{run_dir} holds no trials yet")
        env = replay_env(config)
        if args.montage:
            movements = [trial_movement(env, r, f"{label}\ntrial {r.trial}: {r.n_via} via-points, "
                                                 f"{r.mean_error_mm:.2f} mm") for label, r in montage_records(records)]
            name = f"{run_dir.name}-montage"
        else:
            record = pick_trial(records, args.trial)
            movements = [trial_movement(env, record)]
            name = f"{run_dir.name}-trial{record.trial}"
    hold = 0.8 if len(movements) > 1 else 0.5
    check_frame_count([m.t[-1] - m.t[0] for m in movements], args.fps, args.speed, hold)
    out = check_video_path(Path(args.out or f"renders/{name}.mp4"))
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
    print(f"wrote {out}: {count[0]} frames {size[0]}x{size[1]} at {args.fps} fps "
          f"({count[0] / seconds:.1f} frames/s end to end)")
    return 0


def _cmd_extract(args) -> int:
    from viapoint.analysis.extract import extract
    from viapoint.io import atomic_write_text
    from viapoint.learning.trial import TrialEnv
    from viapoint.media.figures import write_extraction_figure

    arm = _arm(args)
    teaching = _teaching(args.letter, arm, args.size, args.duration)
    ex = extract(TrialEnv(arm, teaching, args.criterion), max_via=args.max_via, threshold_mm=args.threshold)
    print(f"{'via-points':>10s} {'mean [mm]':>10s} {'max [mm]':>10s}")
    for n, m, x in zip(ex.counts, ex.mean_error_mm, ex.max_error_mm):
        print(f"{n:10d} {m:10.3f} {x:10.3f}")
    print(f"primitives: {[list(p) for p in ex.primitives]}")
    out = Path(args.out)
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
        "executed_t": ex.motion.t[::10].tolist(),
        "executed_pen": ex.motion.pen[::10].tolist(),
    }
    atomic_write_text(out / "extraction.json", json.dumps(data))
    png = write_extraction_figure(ex, teaching, out)
    print(f"wrote {out / 'extraction.json'} and {png}")
    return 0


def _cmd_analyze(args) -> int:
    from viapoint.analysis.movement import analyze
    from viapoint.data.sources import is_recording
    from viapoint.data.trajectory import load_recording
    from viapoint.io import atomic_write_text
    from viapoint.media.figures import write_analysis_figures

    teaching = None
    if args.teach is not None:
        if is_recording(args.teach):
            teaching = load_recording(args.teach)
        else:
            teaching = _teaching(args.teach, _arm(args), args.size)
    results, filtered, minima = [], [], []
    for path in args.files:
        rec = _recording(path)
        result, pen, mins = analyze(rec, teaching, cutoff=args.cutoff)
        results.append(result)
        filtered.append((rec.t, pen))
        minima.append(mins)
        line = f"{result.name}: {result.duration_s:.2f} s, {result.minima} speed minima"
        if teaching is not None:
            line += (f", error {result.time_aligned_error_mm:.2f} mm time-aligned, "
                     f"{result.shape_error_mm:.2f} mm shape against {teaching.name}")
        print(line)
    out = Path(args.out)
    files = write_analysis_figures(results, filtered, minima, teaching, out)
    atomic_write_text(out / "analysis.json", json.dumps({
        "teaching": teaching.name if teaching is not None else None, "cutoff_hz": args.cutoff,
        "trials": [dataclasses.asdict(r) for r in results]}, indent=2))
    print(f"wrote {out / 'analysis.json'} and {len(files)} figures")
    return 0


def _recording(source: str):
    """A recording file, or a LASA demonstration in its own coordinates and clock."""
    from viapoint.data import lasa
    from viapoint.data.sources import _lasa_spec
    from viapoint.data.trajectory import load_recording

    if source.startswith("lasa:"):
        return lasa.demonstration(*_lasa_spec(source))
    return load_recording(source)


# -- the parser ---------------------------------------------------------------------
def _subparser(sub, name: str, help_text: str) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help_text, description=help_text)
    p._negative_number_matcher = _POINT  # "-0.05,0.4" is a point, not an option
    return p


def _teaching_options(p: argparse.ArgumentParser, default_letter: str | None) -> None:
    p.add_argument("--letter", default=default_letter,
                   help="Hershey 'scripts' letters or word, a t,x,y CSV/NPY file, or lasa:SHAPE[:DEMO]"
                        + (f" (default {default_letter})" if default_letter else " (default from the configuration: a)"))
    p.add_argument("--size", type=_size_mm, default=None if default_letter is None else (130.0, 250.0),
                   metavar="WxH", help="box the trajectory is scaled into, in mm, or native (default 130x250)")
    p.add_argument("--duration", type=_positive(float), default=None,
                   help="pen-down writing time [s] (default: follows the path length, or the recording's clock)")


def build_parser() -> argparse.ArgumentParser:
    from viapoint.experiments.presets import PRESETS

    parser = argparse.ArgumentParser(
        prog="viapoint", description="Learn a handwritten letter through via-points on a simulated arm."
    )
    parser.add_argument("--model", default=None, help="MJCF arm file (default models/arm.xml)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    check = _subparser(sub, "check", "plan a movement, execute it in MuJoCo, compare torques and paths")
    check.add_argument("--points", type=_point, nargs="+", metavar="X,Y",
                       help="pen positions in metres, start first and end last (default: 5 points around the writing centre)")
    check.add_argument("--duration", type=_positive(float), default=1.6, help="movement time [s] (default 1.6)")
    check.add_argument("--free-times", action="store_true", help="optimize the pass times")
    check.add_argument("--criterion", choices=CRITERIA, default="ctc", help="planning criterion")
    check.add_argument("--out", default="renders/check", help="output folder (default renders/check)")
    check.set_defaults(func=_cmd_check)

    learn = _subparser(sub, "learn", "learn a letter through via-points (the paper's experiment)")
    learn.add_argument("--config", default=None, help="TOML run configuration (see `viapoint config`)")
    learn.add_argument("--preset", choices=sorted(PRESETS), default="default",
                       help="a named configuration: " + "; ".join(f"{k}: {v[0]}" for k, v in sorted(PRESETS.items())))
    learn.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a configuration field, e.g. --set agent.gamma=0.3 --set stages.2.threshold_mm=3")
    _teaching_options(learn, None)
    learn.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    learn.add_argument("--trials", type=int, default=None, help="trial budget (default 500)")
    learn.add_argument("--criterion", choices=CRITERIA, default=None, help="planning criterion (default ctc)")
    learn.add_argument("--out", default=None, help="run folder (default runs/SOURCE-seedSEED)")
    learn.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    learn.add_argument("--quiet", action="store_true", help="no progress bar")
    learn.add_argument("--workers", type=_positive(int), default=None,
                       help="processes planning each trial's new primitives (default: one per core; "
                            "results do not depend on it)")
    learn.set_defaults(func=_cmd_learn)

    config = _subparser(sub, "config", "print a full run configuration as TOML (the defaults, or a preset)")
    config.add_argument("--preset", choices=sorted(PRESETS), default="default", help="which configuration")
    config.set_defaults(func=_cmd_config)

    extract = _subparser(sub, "extract", "Wada & Kawato greedy via-point extraction (the baseline)")
    _teaching_options(extract, "a")
    extract.add_argument("--max-via", type=int, default=12, help="via-point budget (default 12)")
    extract.add_argument("--threshold", type=float, default=0.0, help="stop at this mean error [mm] (default 0)")
    extract.add_argument("--criterion", choices=CRITERIA, default="ctc", help="planning criterion")
    extract.add_argument("--out", default="renders/extract", help="output folder (default renders/extract)")
    extract.set_defaults(func=_cmd_extract)

    analyze = _subparser(sub, "analyze", "speed minima (and errors against a teaching trajectory) of pen recordings")
    analyze.add_argument("files", nargs="+", help="CSV/NPY files of t,x,y in seconds and metres, or lasa:SHAPE:DEMO")
    analyze.add_argument("--teach", default=None,
                         help="compare with this letter, CSV/NPY trajectory or lasa:SHAPE:DEMO (default: no comparison)")
    analyze.add_argument("--size", type=_size_mm, default=(130.0, 250.0), metavar="WxH",
                         help="with a letter for --teach: its box in mm (default 130x250)")
    analyze.add_argument("--cutoff", type=_positive(float), default=10.0, help="low-pass cut-off [Hz] (default 10)")
    analyze.add_argument("--out", default="renders/analysis", help="output folder (default renders/analysis)")
    analyze.set_defaults(func=_cmd_analyze)

    render = _subparser(sub, "render", "headless video of a learn run's trial, a montage, or a planned movement")
    render.add_argument("run_dir", nargs="?", default=None, help="a learn run folder (runs/NAME)")
    render.add_argument("--trial", default="last", help="first, last or a trial number (default last)")
    render.add_argument("--montage", action="store_true", help="first trial, stage ends and final movement in one video")
    render.add_argument("--camera", default="top", help="top or oblique (default top)")
    render.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (default 640x480, at most 1280x720)")
    render.add_argument("--fps", type=_positive(float), default=30.0, help="video frames per second (default 30)")
    render.add_argument("--speed", type=_positive(float), default=1.0,
                        help="simulated seconds per video second (default 1)")
    render.add_argument("--out", default=None, help="video path, .mp4 (h264) or .gif (default renders/NAME.mp4)")
    render.add_argument("--antialias", action="store_true",
                        help="multisampled frames: smoother lines, about 1.6x slower")
    render.add_argument("--strip", default=None, metavar="PNG", help="also write a keyframe strip of the last movement")
    render.add_argument("--strip-frames", type=int, default=6, help="keyframes in the strip (default 6)")
    render.add_argument("--plan", action="store_true", help="render a planned movement instead of a run")
    render.add_argument("--points", type=_point, nargs="+", metavar="X,Y", help="with --plan: pen positions [m]")
    render.add_argument("--duration", type=_positive(float), default=1.6, help="with --plan: movement time [s]")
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
    except (ViapointError, OSError) as exc:
        print(f"viapoint {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
