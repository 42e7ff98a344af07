"""The trial loop: curriculum, caching, run files and resume.

How the later stages keep a learning signal and why fewer via-points win
(the paper is silent on both; see README "Learning mechanism"):

* Stage 1 follows the paper literally: chained point-to-point primitives,
  reward eq. (5) with alpha = 800 per metre second, at most S = 30 primitives.
* Structure supplies the pressure toward fewer via-points: stage s allows at
  most ``caps[s]`` primitives of ``slots[s]`` via-points each (default 30x1,
  4x5, 1x10, so at most 30, 20, then 10 via-points), and the last primitive a
  stage allows ends at the letter's end (``force_end``). Every trial covers
  the whole letter; one that spent its budget on short steps pays with a
  long, inaccurate last stretch. (With ``force_end=False`` the unreached rest
  of the letter is scored as error on the last primitive instead; with
  gamma = 0.2 that charge hardly reaches earlier primitives and seed 0
  stalled in the 5-via-point stage.)
* Eq. (5) vanishes for long primitives (2.6 s at 4 mm gives 3e-4). In stages
  with several via-points per primitive the error integral is normalized by
  the primitive's duration over a reference duration ``tau_ref`` (0.1 s, a
  stage-1 stroke): r = exp(-alpha * tau_ref / T_i * integral). Its form is
  eq. (5)'s, and for a stage-1 stroke of 0.1 s it is eq. (5) exactly; it
  removes eq. (5)'s bias toward short primitives, which the
  via-point budget would otherwise fight.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import pickle
from pathlib import Path

import numpy as np

from viapoint.agent import Agent, AgentParams
from viapoint.arm import Arm
from viapoint.errors import InvalidInput, PlanningError, SimulationError
from viapoint.evaluate import (ALPHA, error_integral, path_errors, reward, speed_minima_count, stitched_path,
                               teaching_at)
from viapoint.io import atomic_write_bytes
from viapoint.letters import Teaching
from viapoint.planner import planner_for
from viapoint.simulate import execute

log = logging.getLogger("viapoint.learn")
CHECKPOINT = "checkpoint.pkl"
TRIALS = "trials.jsonl"


@dataclasses.dataclass(frozen=True)
class LearnConfig:
    """One learning run. Thresholds in mm, durations in s."""

    letter: str = "a"
    seed: int = 0
    trials: int = 500
    slots: tuple[int, ...] = (1, 5, 10)  # via-points per primitive, per stage
    caps: tuple[int, ...] = (30, 4, 1)  # primitives per trial (the paper's S), per stage
    thresholds_mm: tuple[float, ...] = (3.5, 4.0, 4.0)  # mean error of the last `window_trials` to move on
    window_trials: int = 5
    alpha: float = ALPHA
    tau_ref: float = 0.1
    criterion: str = "ctc"
    eq12_later: bool = True  # apply eq. (12) in stages with several via-points per primitive
    force_end: bool = True  # the last primitive a stage allows ends at the letter's end
    agent: AgentParams = dataclasses.field(default_factory=AgentParams)

    def __post_init__(self):
        if not (len(self.slots) == len(self.caps) == len(self.thresholds_mm)) or not self.slots:
            raise InvalidInput(
                f"slots {self.slots}, caps {self.caps} and thresholds_mm {self.thresholds_mm} need one entry per stage"
            )
        if any(s < 1 for s in self.slots) or any(c < 1 for c in self.caps):
            raise InvalidInput(f"slots {self.slots} and caps {self.caps} must be >= 1")
        if self.caps[-1] != 1:
            raise InvalidInput(f"the last stage must allow exactly one primitive, got caps {self.caps}")
        if not (isinstance(self.trials, int) and self.trials >= 1):
            raise InvalidInput(f"trials must be a positive integer, got {self.trials!r}")
        if any(not t > 0 for t in self.thresholds_mm) or not self.tau_ref > 0 or not self.alpha > 0:
            raise InvalidInput("thresholds_mm, tau_ref and alpha must be positive")


@dataclasses.dataclass
class Primitive:
    """A cached primitive through teaching samples ``indices``."""

    t: np.ndarray  # (n,) s from the primitive's start
    q: np.ndarray  # (n, 2) executed joint angles [rad]
    pen: np.ndarray  # (n, 2) executed pen [m]
    integral: float  # error integral over the primitive [m s]
    cost: float
    failed: str | None = None


class Learner:
    """Runs trials of the curriculum on one teaching trajectory.

    The primitive cache (keyed by sample indices) is owned by the learner;
    planning and simulation are deterministic, so a cached result equals a
    recomputed one bit for bit.
    """

    def __init__(self, arm: Arm, teaching: Teaching, config: LearnConfig):
        self.arm, self.teaching, self.config = arm, teaching, config
        self.planner = planner_for(arm, config.criterion)
        self.cache: dict[tuple[int, ...], Primitive] = {}
        self.rng = np.random.default_rng(config.seed)
        self.trial = 0
        self.stage = 0
        self.stage_errors: list[float] = []
        self.finished = False  # one primitive reproduced the letter under the final threshold
        self.agent = self._new_agent()

    def _new_agent(self) -> Agent:
        c = self.config
        return Agent(c.agent, c.slots[self.stage], c.caps[self.stage], self.teaching.K)

    # -- primitives -------------------------------------------------------
    def primitive(self, indices: tuple[int, ...]) -> Primitive:
        hit = self.cache.get(indices)
        if hit is not None:
            return hit
        T, idx = self.teaching, list(indices)
        try:
            plan = self.planner.plan(T.pen[idx], times=T.t[idx] - T.t[idx[0]])
            run = execute(self.arm, plan, inverse=False)
            prim = Primitive(run.t, run.q, run.pen, error_integral(T, idx[0], run), plan.cost)
        except (PlanningError, SimulationError) as exc:
            # One bad primitive must not end a long run: log it, score the pen as resting.
            log.warning("primitive %s failed: %s", indices, exc)
            t = np.arange(0.0, T.t[idx[-1]] - T.t[idx[0]] + 1e-12, self.arm.timestep)
            pen = np.repeat(T.pen[idx[:1]], len(t), axis=0)
            err = np.linalg.norm(pen - teaching_at(T, T.t[idx[0]] + t), axis=1)
            q = np.repeat(self.arm.inverse_kinematics(T.pen[idx[:1]]), len(t), axis=0)
            prim = Primitive(t, q, pen, float(np.trapezoid(err, t)), float("nan"), failed=str(exc))
        self.cache[indices] = prim
        return prim

    # -- one trial --------------------------------------------------------
    def choose_trial(self) -> list[tuple[int, ...]]:
        K, slots, cap = self.teaching.K, self.config.slots[self.stage], self.config.caps[self.stage]
        k, prims = 0, []
        while k < K - 1 and len(prims) < cap:
            pts = [k]
            last = len(prims) == cap - 1
            for slot in range(slots):
                if last and slot == slots - 1 and self.config.force_end:
                    pts.append(K - 1)
                    break
                pts.append(self.agent.choose(slot, len(prims), pts[-1], self.rng))
                if pts[-1] == K - 1:
                    break
            prims.append(tuple(pts))
            k = pts[-1]
        return prims

    def run_trial(self) -> dict:
        c, T = self.config, self.teaching
        prims = self.choose_trial()
        results = [self.primitive(p) for p in prims]
        t, pen = stitched_path(T, [p[0] for p in prims], results)
        t_all, err = path_errors(T, t, pen)
        reached = prims[-1][-1] == T.K - 1
        rest_integral = rest_duration = 0.0
        if not reached:  # the unreached rest of the letter is error too
            rest = t_all > t[-1]
            rest_integral = float(np.trapezoid(np.r_[err[~rest][-1], err[rest]], np.r_[t[-1], t_all[rest]]))
            rest_duration = T.duration - t[-1]
        rewards = []
        for i, (p, res) in enumerate(zip(prims, results)):
            integral, duration = res.integral, T.t[p[-1]] - T.t[p[0]]
            if rest_duration and i == len(prims) - 1:
                integral, duration = integral + rest_integral, duration + rest_duration
            scale = 1.0 if c.slots[self.stage] == 1 else c.tau_ref / duration
            rewards.append(reward(scale * integral, c.alpha))
        td = []
        for i, (p, r) in enumerate(zip(prims, rewards)):
            v_next = self.agent.value(i + 1) if i + 1 < len(prims) else 0.0
            suppress = c.slots[self.stage] == 1 or c.eq12_later
            td.append(self.agent.update(i, list(p[1:]), r, v_next, suppress=suppress))
        self.trial += 1
        record = {
            "trial": self.trial,
            "stage": self.stage + 1,
            "slots": c.slots[self.stage],
            "primitives": [list(map(int, p)) for p in prims],
            "n_primitives": len(prims),
            "n_via": int(sum(len(p) - 1 for p in prims)),
            "reached_end": bool(reached),
            "rewards": rewards,
            "td_errors": td,
            "mean_error_mm": float(np.mean(err) * 1e3),
            "max_error_mm": float(np.max(err) * 1e3),
            "speed_minima": speed_minima_count(t, pen),
            "cost": float(sum(r.cost for r in results)),
            "failed": [list(p) for p, r in zip(prims, results) if r.failed],
        }
        self._advance(record)
        return record

    def _advance(self, record: dict) -> None:
        c = self.config
        self.stage_errors.append(record["mean_error_mm"])
        recent = self.stage_errors[-c.window_trials :]
        if len(recent) == c.window_trials and np.mean(recent) < c.thresholds_mm[self.stage]:
            if self.stage == len(c.slots) - 1:
                self.finished = (
                    record["n_primitives"] == 1
                    and record["reached_end"]
                    and record["mean_error_mm"] < c.thresholds_mm[self.stage]
                )
            else:
                self.stage += 1
                self.stage_errors = []
                self.agent = self._new_agent()

    @property
    def done(self) -> bool:
        return self.finished or self.trial >= self.config.trials

    # -- persistence ------------------------------------------------------
    def state(self) -> dict:
        return {
            "config": self.config,
            "trial": self.trial,
            "stage": self.stage,
            "stage_errors": list(self.stage_errors),
            "finished": self.finished,
            "agent": self.agent.state(),
            "rng": self.rng.bit_generator.state,
        }

    def load_state(self, state: dict) -> None:
        self.trial, self.stage = state["trial"], state["stage"]
        self.stage_errors, self.finished = list(state["stage_errors"]), state["finished"]
        self.agent = self._new_agent()
        self.agent.load_state(state["agent"])
        self.rng.bit_generator.state = state["rng"]


def learn(
    arm: Arm,
    teaching: Teaching,
    config: LearnConfig,
    out: Path,
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
) -> Learner:
    """Run (or resume) a learning run into ``out``: trials.jsonl and a checkpoint.

    ``stop_after`` ends the call after that many trials in this call, leaving a
    resumable run (for tests and for splitting a long run).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    learner = Learner(arm, teaching, config)
    trials_path, ckpt = out / TRIALS, out / CHECKPOINT
    if resume:
        if not ckpt.is_file():
            raise InvalidInput(f"--resume: no checkpoint in {out}")
        state = pickle.loads(ckpt.read_bytes())
        # A larger (or smaller) trial budget may continue a run; anything else is another experiment.
        if dataclasses.replace(state["config"], trials=config.trials) != config:
            raise InvalidInput(f"--resume: {out} was started with another configuration: {state['config']}")
        learner.load_state(state)
        lines = trials_path.read_text().splitlines()[: learner.trial] if trials_path.is_file() else []
        if len(lines) != learner.trial:
            raise InvalidInput(f"--resume: {trials_path} holds {len(lines)} trials, the checkpoint {learner.trial}")
        atomic_write_bytes(trials_path, "".join(line + "\n" for line in lines).encode())
    elif trials_path.exists() or ckpt.exists():
        raise InvalidInput(f"{out} already holds a run; pass --resume to continue it or choose another --out")
    else:
        trials_path.write_text("")

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.trials, initial=learner.trial, unit="trial", dynamic_ncols=True)
    count = 0
    try:
        with trials_path.open("a") as f:
            while not learner.done and (stop_after is None or count < stop_after):
                record = learner.run_trial()
                f.write(json.dumps(record) + "\n")
                f.flush()
                atomic_write_bytes(ckpt, pickle.dumps(learner.state()))
                count += 1
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(
                        stage=record["stage"], err=f"{record['mean_error_mm']:.2f}mm", via=record["n_via"],
                        prims=record["n_primitives"],
                    )
    finally:
        if bar is not None:
            bar.close()
    return learner


def run_config(out: Path) -> LearnConfig:
    """The configuration a learn run in ``out`` was started with; raises if it has no checkpoint."""
    ckpt = Path(out) / CHECKPOINT
    if not ckpt.is_file():
        raise InvalidInput(f"{out} holds no {CHECKPOINT}: not a complete learn run")
    return pickle.loads(ckpt.read_bytes())["config"]


def read_trials(out: Path) -> list[dict]:
    """The records of ``out/trials.jsonl``; raises if the run has none."""
    path = Path(out) / TRIALS
    if not path.is_file():
        raise InvalidInput(f"{out} holds no {TRIALS}: not a learn run directory")
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    if not records:
        raise InvalidInput(f"{path} holds no trials")
    return records


def run_summary(records: list[dict], config: LearnConfig) -> dict:
    """The numbers a person asks of a run: its final movement and stage switches."""
    last = records[-1]
    return {
        "letter": config.letter,
        "seed": config.seed,
        "trials": len(records),
        "finished": bool(last["stage"] == len(config.slots) and last["n_primitives"] == 1 and last["reached_end"]),
        "final": {k: last[k] for k in ("trial", "stage", "n_primitives", "n_via", "mean_error_mm", "max_error_mm",
                                        "speed_minima", "reached_end")},
        "stage_first_trial": {str(s): next(r["trial"] for r in records if r["stage"] == s)
                              for s in sorted({r["stage"] for r in records})},
        "stage_mean_via": {str(s): float(np.mean([r["n_via"] for r in records if r["stage"] == s]))
                           for s in sorted({r["stage"] for r in records})},
        "stage_end_via": {str(s): float(np.mean([r["n_via"] for r in records if r["stage"] == s][-5:]))
                          for s in sorted({r["stage"] for r in records})},
        "stage1_last": {k: next(r for r in reversed(records) if r["stage"] == 1)[k]
                        for k in ("trial", "n_primitives", "mean_error_mm")},
        "first_minima": records[0]["speed_minima"],
        "last_minima": last["speed_minima"],
    }


def finish_run(learner: "Learner", out: Path) -> dict:
    """Write figures, final.npz and summary.json of a run in ``out``; return the summary."""
    from viapoint.figures import write_figures, write_final
    from viapoint.io import atomic_write_text

    records = read_trials(out)
    write_figures(learner, records, out)
    write_final(learner, records[-1], out)
    summary = run_summary(records, learner.config)
    summary["criteria"] = paper_criteria(records, learner.config)
    atomic_write_text(Path(out) / "summary.json", json.dumps(summary, indent=2))
    return summary


def paper_criteria(records: list[dict], config: LearnConfig) -> dict:
    """Issue 3's checks (a)-(e) of a run against the paper's findings, with their numbers."""
    stage = np.array([r["stage"] for r in records])
    err = np.array([r["mean_error_mm"] for r in records])
    s1 = err[stage == 1][:100]
    rolling = np.convolve(s1, np.ones(5) / 5, mode="valid") if len(s1) >= 5 else np.array([np.mean(s1)])
    left_stage1 = bool((stage > 1).any())
    last = records[-1]
    end_via = [float(np.mean([r["n_via"] for r in records if r["stage"] == s][-5:])) for s in sorted(set(stage))]
    first_minima = float(np.mean([r["speed_minima"] for r in records[:5]]))
    last_minima = float(np.mean([r["speed_minima"] for r in records[-5:]]))
    finished = last["stage"] == len(config.slots) and last["n_primitives"] == 1 and last["reached_end"]
    return {
        "a_stage1_error_fall": float(rolling[0] / rolling.min()),
        "a_holds": bool(rolling[0] / rolling.min() >= 2.0 and left_stage1),
        "b_trials_to_one_movement": int(last["trial"]) if finished else None,
        "b_holds": bool(finished and last["trial"] <= 500),
        "c_final_via": int(last["n_via"]),
        "c_final_error_mm": float(last["mean_error_mm"]),
        "c_holds": bool(finished and last["n_via"] <= 12 and last["mean_error_mm"] <= 4.0),
        "d_stage_end_via": end_via,
        "d_holds": bool(len(end_via) == len(config.slots) and all(b < a for a, b in zip(end_via, end_via[1:]))),
        "e_minima_first_last": [first_minima, last_minima],
        "e_holds": bool(last_minima < first_minima),
    }
