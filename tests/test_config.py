"""The run configuration: every field reachable from TOML and --set, errors that name the key."""

import dataclasses
import typing

import pytest
import tomli_w

from viapoint.cli import build_parser, main
from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, from_toml, keys, load_config, override, to_data, to_toml
from viapoint.experiments.presets import PRESETS
from viapoint.learning.stages import DEFAULT_STAGES, Stage
from viapoint.physics.arm import DEFAULT_MODEL

#: Valid values of each string field; the first that differs from the current one is taken.
OTHER_STRINGS = {
    "criterion": ("tc",),
    "planner": ("baseline", "default"),
    "model": (str(DEFAULT_MODEL),),
    "source": ("b",),
    "kind": ("paper",),
    "reward": ("local", "local_rms", "local_l8"),
}


def _other(obj, name: str):
    """A valid value of field ``name`` of ``obj`` that differs from the current one."""
    value = getattr(obj, name)
    if dataclasses.is_dataclass(value):
        return _changed(value)
    if name == "size_mm":
        return (100.0, 200.0)
    if name == "duration_s":
        return 2.5
    if name in ("trials", "points"):
        return 7 if value == "auto" else "auto"
    if name in ("steps", "close_steps"):
        return (3, 1)
    if name == "stretch_divisors":
        return (4, 8)
    if name == "popsize":  # 1 is refused: CMA-ES needs two candidates to rank
        return 12
    if name == "grow":  # growing needs settle, which flips too
        return 0.5 if value == 0 else 0.0
    if name == "stages":
        return tuple(_changed(s, last=(i == len(value) - 1), first=(i == 0)) for i, s in enumerate(value))
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 0.75
    return next(v for v in OTHER_STRINGS[name] if v != value)


def _changed(obj, last: bool = False, first: bool = False):
    """``obj`` with every field changed, as far as the stage rules allow.

    A last stage keeps its one primitive per stroke. A polish stage needs a
    whole-letter reward, settle and no growth, so a polish stage becomes a
    plain one, a later stage that does not grow becomes a polish stage (its
    grow stays 0), and the first stage (which cannot polish) and a growing
    stage keep polish 0 (and so do not prune, stop unpruned or merge). A stage that does not polish
    takes another reward of one per primitive, which the changed agent.kind ('paper') learns from.
    """
    values = {f.name: _other(obj, f.name) for f in dataclasses.fields(obj)}
    if last:
        values["cap"] = 1
    if isinstance(obj, Stage):
        if obj.polish:
            values.update(polish_trials_per_via=0.0, reward="eq5", settle=False, grow=0.0)
        elif not obj.grow and not first:
            values.update(polish_trials_per_via=8.0, reward="whole", settle=True, grow=0.0)
        if not values["polish_trials_per_via"]:
            values["prune"] = False  # only a polish stage prunes
            values["reward"] = "duration_normalized" if obj.reward == "eq5" else "eq5"
        if not values["prune"]:
            # only a pruning stage stops unpruned, merges or closes gaps
            values["stop_unpruned"] = values["prune_merges"] = values["prune_closings"] = False
    return type(obj)(**values)


def _get(data, key):
    for part in key.split("."):
        data = data[int(part)] if isinstance(data, list) else data[part]
    return data


def test_every_field_is_reachable_from_toml_and_from_set():
    default = RunConfig()
    every = _changed(default)
    a, b = to_data(default), to_data(every)
    assert [k for k in keys(default) if _get(a, k) == _get(b, k)] == [
        "stages.0.polish_trials_per_via",
        "stages.0.prune",
        "stages.0.stop_unpruned",
        "stages.0.prune_merges",
        "stages.0.prune_closings",
        "stages.1.grow",
        "stages.2.polish_trials_per_via",
        "stages.2.prune",
        "stages.2.stop_unpruned",
        "stages.2.prune_merges",
        "stages.2.prune_closings",
        "stages.3.grow",
        "stages.3.stop_unpruned",
        "stages.4.cap",
        "stages.4.grow",
    ]
    assert from_toml(to_toml(every)) == every
    # The same configuration from the defaults and one --set per key.
    sets = [f"{k}={tomli_w.dumps({'v': _get(b, k)}).split('=', 1)[1].strip()}" for k in keys(default)]
    assert override(default, sets) == every


def test_every_dataclass_field_has_a_key():
    def fields(cls, prefix=""):
        hints = typing.get_type_hints(cls)
        out = []
        for f in dataclasses.fields(cls):
            tp = hints[f.name]
            if dataclasses.is_dataclass(tp):
                out += fields(tp, f"{prefix}{f.name}.")
            elif f.name == "stages":
                stage = typing.get_args(tp)[0]
                out += [f"stages.{i}.{g.name}" for i in range(len(DEFAULT_STAGES)) for g in dataclasses.fields(stage)]
            else:
                out.append(prefix + f.name)
        return out

    assert sorted(keys(RunConfig())) == sorted(fields(RunConfig))


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_config_prints_each_preset_as_toml_that_reads_back_equal(name, capsys):
    assert main(["config", "--preset", name]) == 0
    assert from_toml(capsys.readouterr().out) == PRESETS[name][1]


def test_learn_takes_a_file_then_set_then_flags(tmp_path):
    from viapoint.cli import _run_config

    path = tmp_path / "run.toml"
    path.write_text('seed = 4\ntrials = 9\n[agent]\ngamma = 0.5\n[teaching]\nsource = "o"\n')
    args = build_parser().parse_args(
        [
            "learn",
            "--config",
            str(path),
            "--set",
            "agent.gamma=0.25",
            "--set",
            "stages.0.threshold_pct=3",
            "--seed",
            "7",
        ]
    )
    config = _run_config(args)
    assert (config.seed, config.trials, config.agent.gamma) == (7, 9, 0.25)
    assert config.teaching.source == "o" and config.stages[0].threshold_pct == 3.0
    assert config.stages[1:] == RunConfig().stages[1:]


@pytest.mark.parametrize(
    "assignment, message",
    [
        ("agent.foo=1", r"unknown configuration key 'agent.foo'; agent takes \['G', "),
        ("foo=1", r"unknown configuration key 'foo'; the top level takes \['agent', "),
        ("seed.x=1", r"unknown configuration key 'seed.x'; seed is a single value"),
        ("agent.gamma=abc", r"agent.gamma must be a number, got a string 'abc'"),
        ("seed=1.5", r"seed must be an integer, got a number 1.5"),
        ("trials=true", r"trials must be an integer or \"auto\", got a boolean True"),
        ("trials=12.5", r"trials must be an integer or \"auto\", got a number 12.5"),
        ("trials=lots", r"trials must be an integer or \"auto\", got a string .lots."),
        ("trials=0", r"trials must be a positive integer or \"auto\", got 0"),
        ("stages.5.cap=1", r"stages.5: index 5 is out of range \(the list has 5 entries\)"),
        ("stages.x.cap=1", r"stages.x: a list is indexed by a number, got 'x'"),
        ("stages.0.slots=0", r"stages.0: stage slots must be an integer >= 1, got 0"),
        ("stages.0.suppress=1", r"stages.0.suppress must be true or false, got an integer 1"),
        ("stages.0={slots=1}", r"stages.0 lacks the required keys stages.0.cap, stages.0.threshold_pct"),
        ("teaching.size_mm=[1]", r"teaching.size_mm must hold 2 values, got 1"),
        (
            "teaching.size_mm.0=abc",
            r"unknown configuration key 'teaching.size_mm.0'; teaching.size_mm is a single value",
        ),
        ("teaching.size_mm=big", r"teaching.size_mm must be \[width, height\], \"auto\" or \"native\", got 'big'"),
        ("teaching.duration_s=true", r"teaching.duration_s must be a number or \"auto\", got a boolean True"),
        ("teaching=3", r"teaching must be a table, got an integer"),
        ("agent.kind=foo", r"agent: unknown agent kind 'foo'"),
        ("reward.alpha=-1", r"reward.alpha must be positive and finite, got -1.0"),
        ("reward.tau_ref_s=nan", r"reward.tau_ref_s must be positive and finite, got nan"),
        ("stages.4.cap=2", r"the last stage must allow exactly one primitive per stroke"),
        ("seed", r"an override is key=value, got 'seed'"),
    ],
)
def test_bad_overrides_are_errors_that_name_the_key(assignment, message):
    with pytest.raises(InvalidInput, match=message):
        override(RunConfig(), [assignment])


@pytest.mark.parametrize(
    "text, message",
    [
        ("[agent]\nfoo = 1", r"unknown configuration key 'agent.foo'"),
        ("[[stages]]\nslots = 1\ncap = 1\nthreshold_pct = 1\nbad = 2", r"unknown configuration key 'stages.0.bad'"),
        ("seed = 'x'", r"seed must be an integer, got a string 'x'"),
        ("stages = 3", r"stages must be a list, got an integer 3"),
        ("seed = 1\nseed = 2", r"is not valid TOML"),
    ],
)
def test_bad_configuration_files_are_errors_that_name_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InvalidInput, match=message) as refused:
        load_config(path)
    assert str(refused.value).startswith(str(path))


def test_learn_with_a_bad_key_exits_before_any_work(tmp_path, capsys):
    assert main(["learn", "--set", "agent.gama=0.3", "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert "unknown configuration key 'agent.gama'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_stages_array_replaces_the_curriculum_and_its_left_out_keys_are_a_bare_stages(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text("[[stages]]\nslots = 10\ncap = 1\nthreshold_pct = 5.25\n")
    config = load_config(path)
    assert config.stages == (Stage(slots=10, cap=1, threshold_pct=5.25),)
    assert config.stages[0].reward == "duration_normalized" != DEFAULT_STAGES[-1].reward
    assert config.agent == RunConfig().agent  # other blocks left out keep their defaults
