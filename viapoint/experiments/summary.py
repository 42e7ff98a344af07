"""The numbers a person asks of a finished run, and the paper's findings checked against them."""

from __future__ import annotations

import numpy as np

from viapoint.data.trajectory import Trajectory
from viapoint.experiments.config import RunConfig
from viapoint.learning.stages import Yardstick, converged, one_movement
from viapoint.learning.trial import TrialRecord

#: The paper reaches the one-movement letter in about 300 trials (Fig. 10); (b) allows up to this many.
PAPER_TRIALS_BOUND = 500
#: (c)'s error bound as a fraction of the letter height: 4 mm on the default 'a' (its 76 mm).
C_ERROR_FRACTION = 4.0 / 76.0


def _by_stage(records: list[TrialRecord]) -> dict[int, list[TrialRecord]]:
    out: dict[int, list[TrialRecord]] = {}
    for r in records:
        out.setdefault(r.stage, []).append(r)
    return out


def run_summary(records: list[TrialRecord], config: RunConfig, teaching: Trajectory) -> dict:
    """Outcome of a run on ``teaching``: converged or stopped at its budget, the final movement and its
    legibility, the stage ends."""
    last, w = records[-1], config.window
    strokes, samples = len(teaching.strokes), teaching.K
    yardstick = Yardstick.of(teaching, config.legibility)
    stages = _by_stage(records)
    done = converged(records, config.stages, yardstick, w, strokes)
    stage1 = stages.get(1, [last])[-1]
    return {
        "source": config.teaching.source,
        "seed": config.seed,
        "trials": len(records),
        "budget": config.budget(samples),
        "strokes": strokes,
        "converged": done,
        "stopped": "converged"
        if done
        else ("at its trial budget" if len(records) >= config.budget(samples) else "interrupted"),
        "final": {
            k: getattr(last, k)
            for k in (
                "trial",
                "stage",
                "n_primitives",
                "n_via",
                "mean_error_mm",
                "max_error_mm",
                "speed_minima",
                "reached_end",
            )
        },
        "legibility": {
            "letter_size_mm": yardstick.letter_size_mm,
            "letter_height_mm": yardstick.letter_height_mm,
            "mean_error_pct": yardstick.percent(last.mean_error_mm),
            "max_error_pct": yardstick.percent(last.max_error_mm),
            "mean_limit_pct": config.legibility.mean_pct,
            "max_limit_pct": config.legibility.max_pct,
            "legible": yardstick.legible(last),
            "first_legible_trial": next((r.trial for r in records if yardstick.legible(r)), None),
        },
        "stage_thresholds_mm": [yardstick.threshold_mm(s) for s in config.stages],
        "stage_first_trial": {str(s): rs[0].trial for s, rs in stages.items()},
        "stage_mean_via": {str(s): float(np.mean([r.n_via for r in rs])) for s, rs in stages.items()},
        "stage_end_via": {str(s): float(np.mean([r.n_via for r in rs][-w:])) for s, rs in stages.items()},
        "stage1_last": {
            "trial": stage1.trial,
            "n_primitives": stage1.n_primitives,
            "mean_error_mm": stage1.mean_error_mm,
        },
        "first_minima": records[0].speed_minima,
        "last_minima": last.speed_minima,
        "criteria": paper_criteria(records, config, yardstick, strokes),
    }


def first_one_movement(records: list[TrialRecord], config: RunConfig, strokes: int = 1) -> int:
    """The trial at which the run first wrote the letter as one settled movement per stroke: the first
    ``window`` trials of a settling stage that chose the same one-movement primitives (a stage that grows
    its via-points for legibility settles again later; the paper has no such growth), else the last trial
    before a polish stage (the paper's stages do not settle)."""
    w = config.window
    for i in range(w - 1, len(records)):
        recent = records[i - w + 1 : i + 1]
        stage = config.stages[recent[-1].stage - 1]
        if (
            stage.settle
            and not stage.polish
            and all(r.stage == recent[-1].stage for r in recent)
            and all(r.primitives == recent[-1].primitives for r in recent)
            and one_movement(recent[-1], strokes)
        ):
            return int(recent[-1].trial)
    unpolished = [r for r in records if not config.stages[r.stage - 1].polish]
    return int((unpolished or records)[-1].trial)


def paper_criteria(records: list[TrialRecord], config: RunConfig, yardstick: Yardstick, strokes: int = 1) -> dict:
    """The paper's findings (a)-(e), checked on a run, with their numbers.

    (a) the stage-1 error, averaged over ``window`` trials, falls at least 2x
        within 100 trials, and stage 1 is left with its threshold met;
    (b) the run converges, and first writes the letter as one settled movement within
        ``PAPER_TRIALS_BOUND`` trials (:func:`first_one_movement`; growing the via-points for
        legibility and the polish come after it and are this package's, not the paper's);
    (c) its final movement uses at most 12 via-points at most 4 mm mean error (the paper's numbers
        for its 'a', per stroke and scaled to the letter height);
    (d) the via-points needed at the end of each stage fall from stage to stage (a polish
        stage moves points without changing their count, so it is left out);
    (e) the last trials have fewer speed minima than the first.
    """
    w = config.window
    stage = np.array([r.stage for r in records])
    err = np.array([r.mean_error_mm for r in records])
    s1 = err[stage == 1][:100]
    rolling = np.convolve(s1, np.ones(w) / w, mode="valid") if len(s1) >= w else np.array([np.mean(s1)])
    # Stage 1 is left because its threshold was met, not because its trial limit ran out.
    s1_all = err[stage == 1]
    left_stage1 = bool(
        (stage > 1).any() and len(s1_all) >= w and s1_all[-w:].mean() < yardstick.threshold_mm(config.stages[0])
    )
    last = records[-1]
    end_via = [
        float(np.mean([r.n_via for r in rs][-w:]))
        for s, rs in sorted(_by_stage(records).items())
        if not config.stages[s - 1].polish
    ]
    first_minima = float(np.mean([r.speed_minima for r in records[:w]]))
    last_minima = float(np.mean([r.speed_minima for r in records[-w:]]))
    done = converged(records, config.stages, yardstick, w, strokes)
    one_movement_trial = first_one_movement(records, config, strokes)
    return {
        "a_stage1_error_fall": float(rolling[0] / rolling.min()),
        "a_holds": bool(rolling[0] / rolling.min() >= 2.0 and left_stage1),
        "b_trials_to_one_movement": one_movement_trial if done else None,
        "b_holds": bool(done and one_movement_trial <= PAPER_TRIALS_BOUND),
        "c_final_via": int(last.n_via),
        "c_final_error_mm": float(last.mean_error_mm),
        "c_holds": bool(
            done and last.n_via <= 12 * strokes and last.mean_error_mm <= C_ERROR_FRACTION * yardstick.letter_height_mm
        ),
        "d_stage_end_via": end_via,
        "d_holds": bool(
            len(end_via) == sum(not s.polish for s in config.stages)
            and all(b < a for a, b in zip(end_via, end_via[1:]))
        ),
        "e_minima_first_last": [first_minima, last_minima],
        "e_holds": bool(last_minima < first_minima),
    }


def ended_on_one_movement(summary: dict) -> bool:
    """The run's last trial wrote one primitive per pen-down stroke and reached the letter's end
    (:func:`~viapoint.learning.stages.one_movement`, from ``summary.json``), converged or not."""
    final = summary["final"]
    return final["n_primitives"] == summary["strokes"] and bool(final["reached_end"])


# -- reading a summary back -----------------------------------------------------------------
_NUMBER = (int, float)
_COUNT = int
#: The fields of summary.json that tables and reports read, with their types (a tuple: any of them).
SUMMARY_FIELDS = {
    "converged": bool,
    "trials": _COUNT,
    "strokes": _COUNT,
    "final": {
        "n_via": _COUNT,
        "n_primitives": _COUNT,
        "mean_error_mm": _NUMBER,
        "max_error_mm": _NUMBER,
        "reached_end": bool,
    },
    "criteria": {"b_trials_to_one_movement": (int, type(None)), **{f"{k}_holds": bool for k in "abcde"}},
    "stage_first_trial": dict,
    "stage_end_via": dict,
    "stage1_last": {"n_primitives": _COUNT},
    "first_minima": _COUNT,
    "last_minima": _COUNT,
    "legibility": {"mean_error_pct": _NUMBER, "max_error_pct": _NUMBER, "legible": bool},
    "stage_thresholds_mm": list,
}


def check_summary(data, where: str) -> dict:
    """``data`` if it holds every field of :data:`SUMMARY_FIELDS` with its type; raises InvalidInput naming
    ``where`` and the first missing or wrong field."""
    from viapoint.errors import InvalidInput

    def walk(node, spec, key):
        if isinstance(spec, dict):
            if not isinstance(node, dict):
                raise InvalidInput(f"{where} is damaged: {key or 'the file'} must be an object")
            for name, sub in spec.items():
                if name not in node:
                    raise InvalidInput(f"{where} is damaged: it lacks the field {f'{key}.{name}' if key else name}")
                walk(node[name], sub, f"{key}.{name}" if key else name)
        elif not isinstance(node, spec) or (isinstance(node, bool) and spec is not bool):
            raise InvalidInput(f"{where} is damaged: the field {key} has the wrong type")

    walk(data, SUMMARY_FIELDS, "")
    for name in ("wall_s", "cpu_s"):  # written by a sweep only
        if data.get(name) is not None and (isinstance(data[name], bool) or not isinstance(data[name], _NUMBER)):
            raise InvalidInput(f"{where} is damaged: the field {name} has the wrong type")
    for name in ("stage_first_trial", "stage_end_via"):  # per stage, keyed by its number
        for k, v in data[name].items():
            if not k.isdigit() or isinstance(v, bool) or not isinstance(v, _NUMBER if name == "stage_end_via" else int):
                raise InvalidInput(f"{where} is damaged: the field {name}.{k[:20]} is not a stage's number")
    if not data["stage_thresholds_mm"] or any(
        isinstance(v, bool) or not isinstance(v, _NUMBER) for v in data["stage_thresholds_mm"]
    ):
        raise InvalidInput(f"{where} is damaged: the field stage_thresholds_mm must list a number per stage")
    missing = sorted(set(data["stage_first_trial"]) - set(data["stage_end_via"]))
    if missing:
        raise InvalidInput(f"{where} is damaged: it lacks the field stage_end_via.{missing[0]}")
    return data


def read_summary(path) -> dict:
    """The checked summary.json at ``path`` (see :func:`check_summary`)."""
    from viapoint.reader import read_json

    return check_summary(read_json(path, "summary", follow_links=False), str(path))
