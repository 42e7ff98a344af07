"""A Gymnasium interface over the trial environment: one episode is one trial.

``gymnasium.make("viapoint/Letter-v0", letter="a")`` (after ``import viapoint``,
or as ``"viapoint:viapoint/Letter-v0"``) writes the letter as a chain of
primitives of one stage of the curriculum, by default the paper's stage 1
(point-to-point primitives, at most 30).

Observation (``MultiDiscrete``), for the point the agent chooses next:
    ``[k, l, slot]``: k the current teaching sample (where the pen is, 0..K-1),
    l the index of the current primitive in the trial (0..total cap - 1),
    slot the via-point slot within it (0..slots - 1); a stage's slots and cap
    are taken per stroke (see :meth:`viapoint.learning.stages.Stage.cap_for`).

Action (``Discrete(W)``): ``a`` chooses sample ``k + 1 + a``, clipped to the
end of the current pen-down stroke (so any action beyond it ends the stroke);
W is the reach window of the agent parameters (30).

Reward: when a primitive is complete (its slots are filled, or it reached
the stroke's end, or the cap forced it to), the reward the learner gets for
it (the stage's reward shaping of its time-aligned error integral); 0 on the
other steps. If the episode is truncated before the letter's end, the
unreached rest is charged to the last primitive, as in the learner.

The episode terminates when the last stroke's end is reached, and is
truncated when the last stroke's cap is spent before its end; ``info`` then
holds the trial's ``mean_error_mm``, ``max_error_mm``, ``n_via`` and
``primitives``. With ``render_mode="rgb_array"``, ``render()`` returns one EGL frame (H, W, 3): the arm at
the end of the episode's movements so far, with their ink over the teaching trajectory; without a
render mode it returns None, as Gymnasium has it.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from viapoint.errors import InvalidInput
from viapoint.learning.agent import stroke_layout
from viapoint.learning.stages import DEFAULT_STAGES, Stage
from viapoint.learning.trial import RewardKind, TrialEnv

ENV_ID = "viapoint/Letter-v0"


class LetterEnv(gymnasium.Env):
    """Write a teaching trajectory through chosen via-points, one trial per episode.

    Args:
        letter: a teaching source (letter or word, recording file, ``lasa:SHAPE[:DEMO]``).
        stage: the curriculum stage whose slots, cap and reward shaping apply.
        reach: reach window W [samples].
        render_mode: None or "rgb_array".
        env: an existing :class:`TrialEnv` to share (its primitive cache too); default one built for ``letter``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        letter: str = "a",
        stage: Stage = DEFAULT_STAGES[0],
        reach: int = 30,
        render_mode: str | None = None,
        env: TrialEnv | None = None,
        size=(640, 480),
    ):
        if render_mode not in (None, "rgb_array"):
            raise InvalidInput(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if stage.reward_kind is not RewardKind.PER_PRIMITIVE:
            what = "the whole letter" if stage.reward_kind is RewardKind.WHOLE_THEN_POINTS else "via-points"
            raise InvalidInput(f"the environment rewards primitives; stage reward {stage.reward!r} rewards {what}")
        if isinstance(reach, bool) or not isinstance(reach, (int, np.integer)) or reach < 1:
            raise InvalidInput(f"reach must be a positive integer of samples, got {reach!r}")
        if env is None:
            from viapoint.data.sources import teaching_trajectory
            from viapoint.physics.arm import load_arm

            arm = load_arm()
            env = TrialEnv(arm, teaching_trajectory(letter, arm))
        self.trial_env, self.stage, self.reach = env, stage, int(reach)
        self.render_mode, self._size, self._writer = render_mode, size, None
        self._layout = stroke_layout(stage, env.strokes)  # (slots, cap) per stroke
        self._S = sum(cap for _, cap in self._layout)
        self.observation_space = spaces.MultiDiscrete([env.K, self._S, max(s for s, _ in self._layout)])
        self.action_space = spaces.Discrete(self.reach)
        self._primitives: list[tuple[int, ...]] = []
        self._points: list[int] = []
        self._stroke = 0
        self._over = True  # no episode before the first reset

    # -- state ---------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        return np.array(
            [self._points[-1], min(len(self._primitives), self._S - 1), len(self._points) - 1], dtype=np.int64
        )

    def _stroke_end(self) -> int:
        return int(self.trial_env.strokes[self._stroke, 1])

    def _count_in_stroke(self) -> int:
        first, last = self.trial_env.strokes[self._stroke]
        return sum(1 for p in self._primitives if first <= p[0] < last)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._primitives, self._stroke, self._over = [], 0, False
        self._points = [int(self.trial_env.strokes[0, 0])]
        return self._obs(), {}

    def step(self, action):
        if self._over:
            raise InvalidInput(
                "no episode is running (it terminated or was truncated, or reset() was not called): call reset()"
            )
        if not self.action_space.contains(action):
            raise InvalidInput(f"action {action!r} is not in {self.action_space}")
        stage, end = self.stage, self._stroke_end()
        slots, cap = self._layout[self._stroke]
        final = self._count_in_stroke() == cap - 1
        choice = min(self._points[-1] + 1 + int(action), end)
        if final and len(self._points) == slots and stage.force_end:
            choice = end  # the cap's last primitive ends at the stroke's end
        self._points.append(choice)
        reward, terminated, truncated = 0.0, False, False
        if choice == end or len(self._points) == slots + 1:
            primitive = tuple(self._points)
            self._primitives.append(primitive)
            reward = self._reward(primitive)
            if choice == end or final:  # the stroke is written, or its cap is spent
                if self._stroke == len(self.trial_env.strokes) - 1:
                    terminated, truncated = choice == end, choice != end
                else:
                    self._stroke += 1
                    self._points = [int(self.trial_env.strokes[self._stroke, 0])]
            else:
                self._points = [choice]
        info = {}
        if terminated or truncated:
            self._over = True
            ev = self.trial_env.evaluate(self._primitives, stage.reward)
            reward = ev.reward.values[-1]  # the rest of an unfinished letter is charged to the last primitive
            info = {
                "mean_error_mm": ev.mean_error_mm,
                "max_error_mm": ev.max_error_mm,
                "n_via": int(sum(len(p) - 1 for p in self._primitives)),
                "primitives": list(self._primitives),
                "rewards": ev.reward.values,
            }
            obs = np.array([self._points[-1], min(len(self._primitives), self._S) - 1, 0], dtype=np.int64)
        else:
            obs = self._obs()
        return obs, float(reward), terminated, truncated, info

    def _reward(self, primitive: tuple[int, ...]) -> float:
        return self.trial_env.primitive_reward(primitive, self.stage.reward)

    # -- rendering -----------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from viapoint.media.render import Movement, Writer

        if self._writer is None:
            self._writer = Writer(size=self._size)
        T = self.trial_env.teaching
        if not self._primitives:
            q = self.trial_env.arm.inverse_kinematics(T.pen[self._points[:1]])
            movement = Movement(
                np.zeros(2),
                np.repeat(q, 2, axis=0),
                np.repeat(T.pen[self._points[:1]], 2, axis=0),
                teaching=T.pen,
                teaching_down=T.pen_down,
            )
        else:
            motion = self.trial_env.path(self._primitives)
            movement = Movement(
                motion.t,
                motion.q,
                motion.pen,
                teaching=T.pen,
                via=T.pen[motion.via],
                pen_down=motion.pen_down,
                teaching_down=T.pen_down,
            )
        return self._writer.frame(movement, float(movement.t[-1]))

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def register() -> None:
    """Register ``viapoint/Letter-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="viapoint.learning.gym_env:LetterEnv")
