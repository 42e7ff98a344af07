"""The configuration of a learning run: every field in one TOML file.

``RunConfig`` holds the teaching source and its size, the curriculum's
stages, the reward, the agent (Table 1), the planning criterion, the arm
model, the trial budget and the seed. It is read from TOML with the
standard library's ``tomllib``, and ``key.path=value`` overrides change any
field. Unknown keys and wrong types are errors that name the key.

Fields that TOML cannot leave empty use a word: ``duration_s = "auto"``
(follow the path length), ``size_mm = "auto"`` (text at the default 'a''s
letter size, recordings in the 130 x 250 mm box) or ``"native"`` (keep a
recording's own coordinates), ``model = "default"`` (the packaged
``models/arm.xml``).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import types
import typing
from pathlib import Path

import numpy as np

from viapoint.data.letters import check_text
from viapoint.data.sources import check_source, check_timing, is_lasa, is_recording
from viapoint.errors import InvalidInput
from viapoint.learning.agent import BASELINE_KINDS, AgentParams
from viapoint.learning.baselines import BASELINE_STAGES, BaselineParams
from viapoint.learning.search import SearchParams
from viapoint.learning.stages import (
    DEFAULT_STAGES,
    PAPER_STAGES,
    STAGE_SWITCHES,
    WINDOW,
    Legibility,
    Stage,
    check_stages,
)
from viapoint.learning.trial import ALPHA, REWARDS, TAU_REF, WHOLE_MAX_WEIGHT, WHOLE_POINT_POWER, RewardKind
from viapoint.limits import check_at_most
from viapoint.physics.planner import BASELINE, CRITERIA, DEFAULT, PlannerSettings
from viapoint.reader import SyntaxProblem, parse_toml, parse_toml_value, read_text


@dataclasses.dataclass(frozen=True)
class TeachingConfig:
    """Where the teaching trajectory comes from and how it is placed.

    Attributes:
        source: a letter or word, a ``.csv``/``.npy`` recording, or ``lasa:SHAPE[:DEMO]``.
        size_mm: (width, height) of the box it is scaled into [mm]; "auto": text
            at the default 'a''s letter size (smaller only where it would leave
            the workspace), recordings into 130 x 250 mm; "native": a recording's
            own coordinates.
        duration_s: pen-down writing time [s], or "auto" (letters follow their
            path length, recordings keep their clock).
        sample_dt_s: time between teaching samples [s], a whole number of simulation steps (4 ms in the
            packaged model).
    """

    source: str = "a"
    size_mm: tuple[float, float] | str = "auto"
    duration_s: float | typing.Literal["auto"] = "auto"
    sample_dt_s: float = 0.02

    def __post_init__(self):
        if not self.source:
            raise InvalidInput("teaching.source must not be empty")
        try:
            object.__setattr__(self, "source", check_source(self.source))
        except InvalidInput as exc:
            raise InvalidInput(str(exc).replace("teaching source", "teaching.source", 1)) from None
        if not (is_lasa(self.source) or is_recording(self.source)):
            check_text(self.source)  # here, so that a configuration or a sweep spec is refused before any run
        if isinstance(self.size_mm, str):
            if self.size_mm not in ("auto", "native"):
                raise InvalidInput(
                    f'teaching.size_mm must be [width, height], "auto" or "native", got {brief(self.size_mm)}'
                )
        elif len(self.size_mm) != 2 or not all(np.isfinite(v) and v > 0 for v in self.size_mm):
            raise InvalidInput(f"teaching.size_mm must be two positive numbers [mm], got {list(self.size_mm)}")
        else:
            check_at_most(max(self.size_mm), "MAX_SIZE_MM", "teaching.size_mm: a side [mm] of")
        if isinstance(self.duration_s, str):
            if self.duration_s != "auto":
                raise InvalidInput(f'teaching.duration_s must be a number or "auto", got {brief(self.duration_s)}')
        elif not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise InvalidInput(f"teaching.duration_s must be positive, got {self.duration_s!r}")
        if not (np.isfinite(self.sample_dt_s) and self.sample_dt_s > 0):
            raise InvalidInput(f"teaching.sample_dt_s must be positive, got {self.sample_dt_s!r}")
        try:
            check_timing(self.duration, self.sample_dt_s)
        except InvalidInput as exc:
            raise InvalidInput(f"teaching: {exc}") from None

    @property
    def size_m(self) -> tuple[float, float] | str | None:
        """The size as :func:`~viapoint.data.sources.teaching_trajectory` takes it: metres, "auto" or None."""
        if isinstance(self.size_mm, str):
            return None if self.size_mm == "native" else self.size_mm
        return (self.size_mm[0] * 1e-3, self.size_mm[1] * 1e-3)

    @property
    def duration(self) -> float | None:
        return None if isinstance(self.duration_s, str) else float(self.duration_s)


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """The evaluator's constants.

    Attributes:
        alpha: eq. (5)'s alpha [1/(m s)] (Table 1: 800).
        tau_ref_s: reference duration of the duration-normalized reward [s].
        whole_max_weight: weight of the maximum pen-down error beside the mean in the "whole" reward
            [-]: a handwriting movement's maximum is typically 4-8x its mean, so 0.2 gives it about as
            much say as the mean.
        whole_point_power: power mean of the error that the "whole" reward's point rewards take over
            their windows [-]: 8, as "local_l8", so that a window's worst error places the relocations.
    """

    alpha: float = ALPHA
    tau_ref_s: float = TAU_REF
    whole_max_weight: float = WHOLE_MAX_WEIGHT
    whole_point_power: int = WHOLE_POINT_POWER

    def __post_init__(self):
        for name in ("alpha", "tau_ref_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InvalidInput(f"reward.{name} must be positive and finite, got {v!r}")
        if not (np.isfinite(self.whole_max_weight) and 0 <= self.whole_max_weight <= 100):
            raise InvalidInput(f"reward.whole_max_weight must be a number from 0 to 100, got {self.whole_max_weight!r}")
        if isinstance(self.whole_point_power, bool) or not 1 <= self.whole_point_power <= 64:
            raise InvalidInput(
                f"reward.whole_point_power must be an integer from 1 to 64, got {self.whole_point_power!r}"
            )


#: Planner settings by name: the default grid, or the earlier fixed 100-interval grid (which
#: reproduces runs made before the default changed, bit for bit).
PLANNER_SETTINGS = {"default": DEFAULT, "baseline": BASELINE}


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One learning run.

    Attributes:
        seed: seeds every random choice of the run (an integer >= 0).
        trials: the trial budget, or "auto": ``max(budget_min_trials, budget_trials_per_sample * K)`` for a
            teaching trajectory of K samples (1000 for the default 'a', K = 130).
        budget_min_trials: the "auto" budget's least number of trials [trials]: enough for a short letter's
            five stages and their windows.
        budget_trials_per_sample: the "auto" budget's trials per teaching sample [trials per sample]:
            runs converged within about 3 trials per sample, so 6 leaves room.
        criterion: the planning criterion ("ctc", "tc", "hand_jerk", "angle_jerk").
        planner: the planner's grid and solver settings by name, a key of ``PLANNER_SETTINGS``.
        model: the MJCF arm file, or "default".
        window: trials over which a stage's threshold is checked.
        teaching, reward, agent, search, baseline, legibility: see their classes.
        stages: the curriculum, first stage first.
    """

    seed: int = 0
    trials: int | typing.Literal["auto"] = "auto"
    budget_min_trials: int = 1000
    budget_trials_per_sample: int = 6
    criterion: str = "ctc"
    planner: str = "default"
    model: str = "default"
    window: int = WINDOW
    teaching: TeachingConfig = TeachingConfig()
    reward: RewardConfig = RewardConfig()
    agent: AgentParams = AgentParams()
    search: SearchParams = SearchParams()
    baseline: BaselineParams = BaselineParams()
    legibility: Legibility = Legibility()
    stages: tuple[Stage, ...] = DEFAULT_STAGES

    def __post_init__(self):
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidInput(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.trials != "auto" and (
            isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1
        ):
            raise InvalidInput(f'trials must be a positive integer or "auto", got {brief(self.trials)}')
        if self.trials != "auto":
            check_at_most(self.trials, "MAX_TRIALS", "trials: a budget of")
        for name in ("budget_min_trials", "budget_trials_per_sample"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidInput(f"{name} must be a positive integer, got {brief(v)}")
            check_at_most(v, "MAX_TRIALS", f"{name}: a count of")
        if self.criterion not in CRITERIA:
            raise InvalidInput(f"unknown criterion {self.criterion!r}; choose one of {CRITERIA}")
        if self.planner not in PLANNER_SETTINGS:
            raise InvalidInput(f"unknown planner {self.planner!r}; choose one of {sorted(PLANNER_SETTINGS)}")
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise InvalidInput(f"window must be a positive integer, got {self.window!r}")
        check_at_most(self.window, "MAX_TRIALS", "window: a window [trials] of")
        if not self.stages:
            raise InvalidInput("stages must hold at least one stage")
        if self.agent.kind in BASELINE_KINDS and (len(self.stages) != 1 or not self.stages[0].polish):
            got = (
                f"{len(self.stages)} stages"
                if len(self.stages) != 1
                else f"stages.0.polish_trials_per_via = {self.stages[0].polish_trials_per_via}"
            )
            raise InvalidInput(
                f"agent.kind {self.agent.kind!r} is a baseline: it searches one stage with "
                f"polish_trials_per_via > 0 and reward 'whole' (the preset {self.agent.kind!r} has it), got {got}"
            )
        try:
            check_stages(self.stages, searching_first=self.agent.kind in BASELINE_KINDS)
        except InvalidInput as exc:
            raise InvalidInput(
                f"{exc} (agent.kind {self.agent.kind!r} learns a curriculum, as in the presets 'default' and "
                f"'paper'; only a baseline agent.kind, one of {list(BASELINE_KINDS)}, searches from the first)"
            ) from None
        if self.agent.kind == "paper":  # its TD errors pair each primitive with its one reward (eq. 10)
            per_point = [
                i
                for i, st in enumerate(self.stages)
                if not st.polish and st.reward_kind is not RewardKind.PER_PRIMITIVE
            ]
            if per_point:
                i = per_point[0]
                raise InvalidInput(
                    f"agent.kind 'paper' learns from one reward per primitive, but stages.{i}.reward "
                    f"{self.stages[i].reward!r} rewards each via-point; give it 'eq5' or 'duration_normalized', "
                    "or agent.kind 'local_credit', which learns from per-point rewards"
                )
        if self.agent.kind == "cma_count" and self.baseline.points != "auto":
            raise InvalidInput(
                f"agent.kind 'cma_count' searches the count itself: baseline.points must be \"auto\", "
                f"got {self.baseline.points!r} (agent.kind 'cma' takes a count)"
            )
        if self.stages[-1].cap != 1:
            raise InvalidInput(
                f"the last stage must allow exactly one primitive per stroke, got cap {self.stages[-1].cap}"
            )

    def budget(self, samples: int) -> int:
        """The trial budget for a teaching trajectory of ``samples`` samples."""
        if self.trials == "auto":
            return max(self.budget_min_trials, self.budget_trials_per_sample * int(samples))
        return int(self.trials)

    @property
    def planner_settings(self) -> PlannerSettings:
        return PLANNER_SETTINGS[self.planner]

    @property
    def model_path(self) -> Path | None:
        return None if self.model == "default" else Path(self.model)


#: The named configurations of ``--preset`` and ``viapoint config --preset``: name -> (description, configuration).
PRESETS: dict[str, tuple[str, RunConfig]] = {
    "default": (
        "local credit after stage 1, stages scaled to each stroke, a settled and legible final movement",
        RunConfig(),
    ),
    "paper": (
        "the paper's actor-critic (Table 1) on its curriculum 30x1, 4x5, 1x10, unscaled; legibility "
        "reported, not required",
        RunConfig(
            trials=500, agent=AgentParams(kind="paper"), stages=PAPER_STAGES, legibility=Legibility(required=False)
        ),
    ),
}
#: The baselines, each on the one searching stage, with the default budget (a comparison gives each the
#: learner's trial count instead: :mod:`viapoint.experiments.compare`).
PRESETS.update(
    {
        kind: (what, RunConfig(agent=AgentParams(kind=kind), stages=BASELINE_STAGES))
        for kind, what in (
            ("random", "baseline: random via-point sets of a given count, the best kept"),
            ("cma", "baseline: CMA-ES over a given count of via-points (the count given, not found)"),
            ("cma_count", "baseline: CMA-ES restarted at counts grown by half until one is accepted"),
            ("ppo", "baseline: PPO (Stable-Baselines3) with the movement's via-points as one continuous action"),
        )
    }
)


def preset(name: str) -> RunConfig:
    """The configuration of the preset ``name``."""
    if name not in PRESETS:
        raise InvalidInput(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name][1]


# -- dataclass <-> plain data ------------------------------------------------------
def to_data(obj) -> typing.Any:
    """A config dataclass as nested dicts and lists (what TOML and JSON hold)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_data(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_data(v) for v in obj]
    return obj


def from_data(cls, data, where: str = ""):
    """Build dataclass ``cls`` from nested dicts, checking every key and type; errors name the key."""
    if not isinstance(data, dict):
        raise InvalidInput(f"{where or 'the configuration'} must be a table, got {_kind(data)}")
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    names = {f.name for f in fields}
    unknown = sorted(set(data) - names)
    if unknown:
        raise InvalidInput(
            f"unknown configuration key {_join(where, unknown[0])!r}; {where or 'the top level'} takes {sorted(names)}"
        )
    missing = [
        f.name
        for f in fields
        if f.name not in data and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise InvalidInput(
            f"{where or 'the configuration'} lacks the required key"
            f"{'s' if len(missing) > 1 else ''} {', '.join(_join(where, m) for m in missing)}"
        )
    values = {k: _convert(hints[k], v, _join(where, k)) for k, v in data.items()}
    try:
        return cls(**values)
    except InvalidInput as exc:
        # The classes' own checks name the field; prefix the table unless the message already does.
        text = str(exc)
        raise InvalidInput(text if not where or text.startswith(where) else f"{where}: {text}") from None


def _join(where: str, key) -> str:
    return f"{where}.{key}" if where else str(key)


def _kind(v) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a table",
    }.get(type(v), type(v).__name__)


def brief(v) -> str:
    """A value's repr cut to a readable length (a wrong value may be megabytes long)."""
    import reprlib

    r = reprlib.Repr()
    r.maxstring, r.maxother, r.maxlist, r.maxdict, r.maxlevel = 60, 60, 6, 6, 3
    return r.repr(v)


def _describe(tp) -> str:
    """A type as a reader says it: "a list of 2 numbers", "a string"."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return f"a list of {len(args)} {_describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
    if dataclasses.is_dataclass(tp):
        return "a table"
    if origin is typing.Literal:
        return " or ".join(f'"{a}"' for a in args)
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(tp, str(tp))


def _same_kind(tp, v) -> bool:
    origin = typing.get_origin(tp)
    return (origin is tuple and isinstance(v, (list, tuple))) or (dataclasses.is_dataclass(tp) and isinstance(v, dict))


def _convert(tp, v, key: str):
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in args:
            try:
                return _convert(option, v, key)
            except InvalidInput as exc:
                errors.append((option, exc))
        for option, error in errors:
            if _same_kind(option, v):  # a list for a tuple option: its own error says which entry is wrong
                raise error
        raise InvalidInput(f"{key} must be {' or '.join(_describe(o) for o in args)}, got {_kind(v)} {brief(v)}")
    if dataclasses.is_dataclass(tp):
        return from_data(tp, v, key)
    if origin is typing.Literal:  # one of a few words, as "auto"
        if isinstance(v, str) and v in args:
            return v
        raise InvalidInput(f"{key} must be {_describe(tp)}, got {_kind(v)} {brief(v)}")
    if origin is tuple:
        if not isinstance(v, (list, tuple)):
            raise InvalidInput(f"{key} must be a list, got {_kind(v)} {brief(v)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], x, f"{key}.{i}") for i, x in enumerate(v))
        if len(v) != len(args):
            raise InvalidInput(f"{key} must hold {len(args)} values, got {len(v)}")
        return tuple(_convert(a, x, f"{key}.{i}") for i, (a, x) in enumerate(zip(args, v)))
    if tp is bool:
        if not isinstance(v, bool):
            raise InvalidInput(f"{key} must be true or false, got {_kind(v)} {brief(v)}")
        return v
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise InvalidInput(f"{key} must be an integer, got {_kind(v)} {brief(v)}")
        return v
    if tp is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InvalidInput(f"{key} must be a number, got {_kind(v)} {brief(v)}")
        return float(v)
    if tp is str:
        if not isinstance(v, str):
            raise InvalidInput(f"{key} must be a string, got {_kind(v)} {brief(v)}")
        check_at_most(len(v), "MAX_STRING_CHARS", f"{key}: a string of length")
        return v
    raise TypeError(f"unsupported configuration type {tp!r} at {key}")


# -- TOML ------------------------------------------------------------------------
def to_toml(config: RunConfig) -> str:
    import tomli_w

    return tomli_w.dumps(to_data(config))


def from_toml(text: str, where: str | None = None) -> RunConfig:
    """A RunConfig from TOML text; ``where`` (a file's name) begins any refusal of its keys or values."""
    data = parse_toml(text, where or "configuration")
    try:
        return from_data(RunConfig, data)
    except InvalidInput as exc:
        if not where:
            raise
        raise InvalidInput(f"{where}: {exc}") from None


def load_config(path: str | Path) -> RunConfig:
    """Read a run configuration from a TOML file; missing keys take their defaults."""
    return from_toml(read_text(path, "configuration file", "MAX_CONFIG_BYTES"), str(path))


def override(config: RunConfig, assignments: list[str]) -> RunConfig:
    """``config`` with ``key.path=value`` assignments applied; values are TOML (strings may be bare).

    ``stages.2.threshold_pct=4`` indexes the stage list; ``teaching.source=b``.
    """
    values = {}
    for text in assignments:
        if "=" not in text:
            raise InvalidInput(f"an override is key=value, got {text!r}")
        key, raw = (s.strip() for s in text.split("=", 1))
        try:
            values[key] = parse_toml_value(raw, f"the value of --set {key[:80]}")
        except SyntaxProblem:
            values[key] = raw  # a bare word is a string
    return assign(config, values)


def assign(config: RunConfig, values: dict) -> RunConfig:
    """``config`` with fields set by key path (``{"agent.gamma": 0.3, "stages.0.cap": 20}``), then checked."""
    data = to_data(config)
    for key, value in values.items():
        if not isinstance(key, str) or not key:
            raise InvalidInput(f"a configuration key is a dotted name, got {key!r}")
        node, parts = data, key.split(".")
        for i, part in enumerate(parts[:-1]):
            node = _step(node, part, ".".join(parts[: i + 1]))
        last = parts[-1]
        if isinstance(node, list):
            node[_index(node, last, key)] = value
        elif isinstance(node, dict) and last in node:
            node[last] = value
        else:
            _unknown(node, key)
    return from_data(RunConfig, data)


def keys(config: RunConfig) -> list[str]:
    """Every settable leaf key of a configuration, dotted (``stages.0.cap``, ``teaching.size_mm``)."""
    out: list[str] = []

    def walk(node, key):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, _join(key, k))
        elif isinstance(node, list) and node and isinstance(node[0], dict):
            for i, v in enumerate(node):
                walk(v, _join(key, i))
        else:
            out.append(key)

    walk(to_data(config), "")
    return out


def _unknown(node, key: str):
    parent = key.rsplit(".", 1)[0] if "." in key else ""
    takes = (
        f"; {parent or 'the top level'} takes {sorted(node)}"
        if isinstance(node, dict)
        else f"; {parent} is a single value"
    )
    raise InvalidInput(f"unknown configuration key {key!r}{takes}")


def _step(node, part: str, key: str):
    if isinstance(node, list):
        return node[_index(node, part, key)]
    if isinstance(node, dict) and part in node:
        return node[part]
    _unknown(node, key)


def _index(node: list, part: str, key: str) -> int:
    try:
        i = int(part)
    except ValueError:
        raise InvalidInput(f"{key}: a list is indexed by a number, got {part!r}") from None
    if not 0 <= i < len(node):
        raise InvalidInput(f"{key}: index {i} is out of range (the list has {len(node)} entries)")
    return i


def differences(a: RunConfig | dict, b: RunConfig | dict, skip: tuple[str, ...] = ()) -> list[str]:
    """Lines ``key: a -> b`` naming every field where two configurations (or their :func:`to_data`) differ."""
    out: list[str] = []

    def walk(x, y, key):
        if key in skip:
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y)):
                walk(x.get(k), y.get(k), _join(key, k))
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, _join(key, i))
        elif x != y:
            out.append(f"{key}: {x!r} -> {y!r}")

    walk(to_data(a), to_data(b), "")
    return out


# -- the configuration reference (docs/configuration.md) ---------------------------
#: The command that writes ``docs/configuration.md``, named in its header.
REFERENCE_COMMAND = "python scripts/write_config_docs.py"
#: Units of the fields whose docstring gives none in brackets, or one shared with other fields that does not
#: fit this one; "-" for names, switches and plain numbers.
UNITS: dict[tuple[type, str], str] = {
    (RunConfig, "seed"): "-",
    (RunConfig, "trials"): "trials",
    (RunConfig, "criterion"): "-",
    (RunConfig, "planner"): "-",
    (RunConfig, "model"): "-",
    (RunConfig, "window"): "trials",
    (TeachingConfig, "source"): "-",
    (AgentParams, "M_actor_l"): "1/primitive^2",
    (AgentParams, "M_actor_k"): "1/sample^2",
    (AgentParams, "M_critic"): "1/primitive^2",
    (AgentParams, "G"): "-",
    **{
        (AgentParams, name): "-"
        for name in (
            "gamma",
            "eta_actor",
            "eta_critic",
            "initial_weight",
            "prob_floor",
            "eta_preference",
            "baseline_rate",
            "explore_fraction",
            "kind",
        )
    },
    (Legibility, "mean_pct"): "% of letter size",
    (Legibility, "max_pct"): "% of letter size",
    (Legibility, "required"): "-",
    (Stage, "slots"): "via-points",
    (Stage, "cap"): "primitives",
    (Stage, "threshold_pct"): "% of letter height",
    (Stage, "per_samples"): "samples",
    (Stage, "max_trials"): "trials",
    (Stage, "grow"): "fraction",
    (Stage, "polish_trials_per_via"): "trials per via-point",
    **{(Stage, name): "-" for name in ("reward", *STAGE_SWITCHES)},
}
#: One-line meanings of the fields whose docstring entry is too long for a table row, or names no choices.
MEANINGS: dict[tuple[type, str], str] = {
    (Stage, "polish_trials_per_via"): "0: the agent learns as usual; N > 0: the stage polishes the previous "
    "stage's final "
    "movement by a deterministic search (prune, relocate, then sweeps; see "
    "[learning.md](learning.md)), at most N trials per via-point",
    (Stage, "per_samples"): "0: `slots` and `cap` are as given; N > 0: they are per N samples of a stroke and "
    "scale with its length (more primitives, or in a one-movement stage more via-points)",
    (Stage, "reward"): "the reward shaping: "
    + ", ".join(f"`{name}`" for name in REWARDS)
    + " (see [learning.md](learning.md))",
}
#: Longest meaning taken whole from a docstring; a longer one ends at its last clause that fits.
MEANING_CHARS = 260


def _first_paragraph(cls) -> str:
    return " ".join(inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0].split())


def _attributes(cls) -> dict[str, str]:
    """The ``Attributes:`` entries of a dataclass docstring, ``name: text`` (``a, b: text`` names several)."""
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    if "Attributes:" not in lines:
        return {}
    out: dict[str, list[str]] = {}
    indent, current = None, None
    for line in lines[lines.index("Attributes:") + 1 :]:
        if not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        indent = depth if indent is None else indent
        if depth < indent:
            break
        entry = re.match(r"([\w, ]+):\s*(.*)", line.strip()) if depth == indent else None
        if entry:
            current = [entry.group(2)]
            out.update({name.strip(): current for name in entry.group(1).split(",")})
        elif current is not None:
            current.append(line.strip())
    return {name: " ".join(text) for name, text in out.items()}


def _markdown(text: str) -> str:
    """Docstring markup as Markdown: ``code`` and :role:`~a.b.name` become `code` and `name`."""
    text = re.sub(r":\w+:`~?([\w.]+)`", lambda m: f"`{m.group(1).rsplit('.', 1)[-1]}`", text)
    return text.replace("``", "`").replace("|", "\\|")


def _clause_cut(text: str, limit: int) -> str:
    """``text`` if it fits ``limit`` characters, else up to its last '. ' or '; ' (outside parentheses) that does."""
    if len(text) <= limit:
        return text
    depth, cut = 0, None
    for i, ch in enumerate(text[:limit]):
        depth += (ch == "(") - (ch == ")")
        if depth == 0 and ch in ".;" and text[i + 1 : i + 2] == " ":
            cut = i
    return text[:cut] if cut else text


def _unit_and_meaning(cls, name: str) -> tuple[str, str]:
    """A field's unit (its docstring's first ``[unit]``, or :data:`UNITS`) and its one-line meaning."""
    text = _attributes(cls).get(name, "")
    found = re.search(r"\s\[([^\]]+)\]", text)
    unit = UNITS.get((cls, name)) or (found.group(1) if found else "-")
    meaning = MEANINGS.get((cls, name)) or _clause_cut(re.sub(r"\s\[[^\]]+\]", "", text).rstrip("."), MEANING_CHARS)
    return unit, _markdown(meaning)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def value_at(config: RunConfig | dict, key: str, missing=None):
    """The value of a dotted ``key`` in ``config`` (or its :func:`to_data`), as its TOML holds it
    (``stages.2.threshold_pct``); ``missing`` where it holds no such key (a stage past its last, say)."""
    node = to_data(config) if isinstance(config, RunConfig) else config
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return missing
    return node


def _leaf(config: RunConfig, key: str):
    """(the dataclass that owns ``key``'s field, the field's name, its value), or None where ``config`` lacks it."""
    node, parts = config, key.split(".")
    for part in parts[:-1]:
        if isinstance(node, tuple):
            if int(part) >= len(node):
                return None
            node = node[int(part)]
        else:
            node = getattr(node, part)
    return type(node), parts[-1], getattr(node, parts[-1])


def reference_markdown() -> str:
    """The configuration reference as Markdown, what ``docs/configuration.md`` holds: every settable key
    (:func:`keys`) with its default, the ``paper`` preset's value, its unit and its meaning, taken from the
    dataclass docstrings' ``Attributes:`` (and :data:`UNITS`, :data:`MEANINGS` where they fall short)."""
    default, paper = RunConfig(), preset("paper")
    stage_fields = dataclasses.fields(Stage)
    required = [f.name for f in stage_fields if f.default is dataclasses.MISSING]
    optional = [f for f in stage_fields if f.default is not dataclasses.MISSING]
    lines = [
        "# Configuration reference",
        "",
        f"<!-- Generated from the configuration classes by `{REFERENCE_COMMAND}`; tests/test_docs.py "
        "checks that it is current. Do not edit by hand. -->",
        "",
        "Every key of a run configuration, dotted as `--set KEY=VALUE`, sweep axes and `viapoint config` "
        "name it. A TOML file read by `--config` may leave out any key, which then takes its default "
        "(a `[[stages]]` array is the exception: see [stages](#stages)). "
        '"default" is the preset `default` (what `viapoint learn` runs), "paper" the preset `paper` '
        f"({PRESETS['paper'][0]}).",
        "",
    ]
    blocks: dict[str, list[str]] = {}
    for key in keys(default):
        parts = key.split(".")
        blocks.setdefault(
            ".".join(parts[:2]) if parts[0] == "stages" else parts[0] if len(parts) > 1 else "", []
        ).append(key)
    for head, block in blocks.items():
        owner = _leaf(default, block[0])[0]
        if head.startswith("stages."):
            n = int(head.split(".")[1])
            if n == 0:
                lines += [
                    "## stages",
                    "",
                    f"{_first_paragraph(owner)} The default curriculum has "
                    f"{len(default.stages)} stages, the preset `paper` {len(paper.stages)}.",
                    "",
                    "A `[[stages]]` array in a file replaces the whole curriculum: each of its tables needs "
                    f"{', '.join(f'`{f}`' for f in required)}, and a key it leaves out takes the value of a "
                    f"bare `Stage` ({', '.join(f'`{f.name} = {_toml_value(f.default)}`' for f in optional)}), "
                    "not the default curriculum's. `--set stages.N.KEY=VALUE` changes one key of a stage.",
                    "",
                ]
            lines += [f"### {head}: stage {n + 1}", ""]
        else:
            lines += [f"## {head or 'top level'}", "", _first_paragraph(owner), ""]
        lines += ["| key | default | paper | unit | meaning |", "|---|---|---|---|---|"]
        for key in block:
            cls, name, value = _leaf(default, key)
            theirs = _leaf(paper, key)
            unit, meaning = _unit_and_meaning(cls, name)
            lines.append(
                f"| `{key}` | `{_toml_value(value)}` | "
                f"{'-' if theirs is None else '`' + _toml_value(theirs[2]) + '`'} | {unit} | {meaning} |"
            )
        lines.append("")
    return "\n".join(lines)
