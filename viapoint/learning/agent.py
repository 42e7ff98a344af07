"""The actor-critic agent of the paper (section 3.2.1 and 3.3): eqs. (10)-(13), Table 1.

One actor per via-point slot of a primitive, each a normalized Gaussian RBF
network over (l, k): l the primitive's index in the trial, k the candidate
teaching sample; a critic over the primitive index. Every random draw takes
the caller's ``numpy.random.Generator``.

Any agent with the :class:`TrialAgent` methods can replace it in the learner.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np

from viapoint.errors import InvalidInput, LearningError
from viapoint.learning.rbf import GridRBF1D, GridRBF2D, normalized_gaussian
from viapoint.learning.stages import Stage
from viapoint.learning.trial import RewardKind, Rewards
from viapoint.limits import MAX_AGENT_NUMBERS, check_at_most, limit_text


@dataclasses.dataclass(frozen=True)
class Handover:
    """What the learner hands an agent at the start of a stage.

    Attributes:
        start: the previous stage's last movement (None in the first stage); a polish stage starts from it.
        trial_cap: trials the run's budget leaves this stage before its final window (None: no budget).
    """

    start: list[tuple[int, ...]] | None = None
    trial_cap: int | None = None


@runtime_checkable
class TrialAgent(Protocol):
    """What the learner needs of an agent.

    The learner runs the learning stages with its ``agent`` and the polish stages (``stage.polish``; their
    reward is the whole letter's) with its ``polish`` agent; an agent that searches a run alone is given as
    both, on a curriculum of one polish stage (the ``random`` preset's). Optional attributes:

    - ``needs_start = False``: the agent may polish from the first stage, with no movement handed over;
    - ``raw_rewards = True``: in a polish stage it gets every trial's rewards as scored, and the learner's
      verdict in ``Rewards.accepted`` (else a trial above the threshold or illegible earns zero);
    - ``upcoming()``: movements it will try next, which the trial environment computes ahead on its workers.
    """

    def begin_stage(self, stage: Stage, strokes: np.ndarray, K: int, handover: Handover | None = None) -> None:
        """Start a stage on a teaching trajectory of ``K`` samples with pen-down ``strokes`` (s, 2); ``handover``
        holds the previous stage's last movement and the trials the budget leaves (an agent may ignore it)."""

    def choose(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        """The primitives (tuples of sample indices) of the next trial."""

    def update(self, primitives: list[tuple[int, ...]], rewards: Rewards) -> list[float]:
        """Learn from one trial's rewards; returns one TD error per entry of ``rewards.flat``."""

    def state(self) -> dict[str, np.ndarray]:
        """The learned parameters as named arrays (for checkpoints)."""

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`state` returned, after :meth:`begin_stage` of the same stage."""


@dataclasses.dataclass(frozen=True)
class AgentParams:
    """Table 1 of the paper, plus the points it leaves open.

    Attributes:
        M_actor_l, M_actor_k: shape of the actor's units along l and k (M^A_i, M^A_j).
        M_critic: shape of the critic's units (M^C_k).
        gamma: discount rate of eq. (6).
        eta_actor, eta_critic: learning rates of eqs. (11) and (13).
        G, p, T: gain, position and softness of eq. (12)'s suppression [samples].
        reach: reach window W [samples]: a primitive starting at k_s may
            choose k_s < k <= k_s + W (the paper's p).
        initial_weight: actor weights start uniform and positive.
        prob_floor: Prob is clipped below here before renormalizing over the
            reach window (0.001: at 0.01 the floor's mass in a 30-point window
            made almost every stage-1 trial stray from the learned chain).
        eta_preference: step of the softmax actors of :class:`LocalCreditAgent`
            per unit of normalized advantage (0.7 with ``explore_fraction``
            0.3: the final movement of 'a' first settles after 321-437 trials
            on seeds 0-2, the paper's about 300; when it was chosen, 1.0
            settled sooner on worse placements and 0.5 took about 430).
        baseline_rate: rate of the running reward baseline (the critic) and
            of the running advantage scale of :class:`LocalCreditAgent`.
        explore_fraction: chance that a slot of :class:`LocalCreditAgent`
            samples its softmax in a trial; otherwise it plays its most
            preferred point, so fewer neighbours move at once and each
            local reward speaks more about its own slot's choice.
        prior_width: width of :class:`LocalCreditAgent`'s initial Gaussian preferences [spacings]: one
            spacing of an even spread of the stroke's points, so that the reach window rarely cuts a
            choice short and neighbouring slots start apart.
        kind: which agent: "paper" (:class:`PaperAgent`) and "local_credit" (:class:`LocalCreditAgent`)
            learn a curriculum, the baselines "random", "cma", "cma_count" and "ppo" search one stage
            of one movement per stroke (:mod:`viapoint.learning.baselines`; their settings are the
            ``[baseline]`` block).
    """

    M_actor_l: float = 10.0
    M_actor_k: float = 12.0
    M_critic: float = 10.0
    gamma: float = 0.20
    eta_actor: float = 2.00
    eta_critic: float = 0.15
    G: float = 5.0
    p: float = 30.0
    T: float = 6.0
    reach: int = 30
    initial_weight: float = 1.0
    prob_floor: float = 0.001
    eta_preference: float = 0.7
    baseline_rate: float = 0.1
    explore_fraction: float = 0.3
    prior_width: float = 1.0
    kind: str = "local_credit"

    def __post_init__(self):
        if self.kind not in AGENT_KINDS:
            raise InvalidInput(f"unknown agent kind {self.kind!r}; choose one of {sorted(AGENT_KINDS)}")
        for f in dataclasses.fields(self):
            if f.name == "kind":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise InvalidInput(f"agent parameter {f.name} must be a number, got {v!r}")
            if f.name != "gamma" and not (np.isfinite(v) and v > 0):
                raise InvalidInput(f"agent parameter {f.name} must be positive and finite, got {v!r}")
        if not 0 <= self.gamma <= 1:
            raise InvalidInput(f"gamma must lie in [0, 1], got {self.gamma}")
        if not isinstance(self.reach, (int, np.integer)) or self.reach < 1:
            raise InvalidInput(f"agent parameter reach must be an integer >= 1, got {self.reach!r}")
        # Ranges in which the updates stay finite over any trial budget.
        for name, limit in (
            ("eta_actor", "MAX_LEARNING_RATE"),
            ("eta_preference", "MAX_LEARNING_RATE"),
            ("eta_critic", "MAX_AVERAGING_RATE"),
            ("baseline_rate", "MAX_AVERAGING_RATE"),
            ("initial_weight", "MAX_AGENT_GAIN"),
            ("G", "MAX_AGENT_GAIN"),
            ("reach", "MAX_TEACHING_SAMPLES"),
            ("prior_width", "MAX_TEACHING_SAMPLES"),
        ):
            check_at_most(getattr(self, name), limit, f"agent parameter {name}")
        for name in ("prob_floor", "explore_fraction"):
            if not getattr(self, name) <= 1:
                raise InvalidInput(f"agent parameter {name} is a probability: at most 1, got {getattr(self, name)!r}")


#: The agents a configuration can name (their classes are defined below).
#: The learning agents: an actor-critic per stage of a curriculum.
LEARNING_KINDS = ("paper", "local_credit")
#: The baseline agents (:mod:`viapoint.learning.baselines`): a search over one movement per stroke.
BASELINE_KINDS = ("random", "cma", "cma_count", "ppo")
AGENT_KINDS = LEARNING_KINDS + BASELINE_KINDS


class ActorCritic:
    """Actors (one per slot) and a critic for primitives l = 0..S-1 over K candidates (eqs. 1-3, 7-13)."""

    def __init__(self, params: AgentParams, slots: int, S: int, K: int):
        if slots < 1 or S < 1 or K < 2:
            raise InvalidInput(f"need slots >= 1, S >= 1, K >= 2; got {slots}, {S}, {K}")
        check_agent_numbers(slots, S, K)
        self.params, self.slots, self.S, self.K = params, slots, S, K
        bases = (
            normalized_gaussian(np.arange(S), np.arange(S), params.M_actor_l),
            normalized_gaussian(np.arange(K), np.arange(K), params.M_actor_k),
        )
        self.actors = [
            GridRBF2D(S, K, params.M_actor_l, params.M_actor_k, params.initial_weight, bases) for _ in range(slots)
        ]
        self.critic = GridRBF1D(S, params.M_critic)
        k = np.arange(K)
        self._suppress = lambda j: -params.G / (1.0 + np.exp(-((k[j + 1 :] - j) - params.p) / params.T))

    def candidates(self, start: int, end: int | None = None) -> np.ndarray:
        """Indices a slot may choose after ``start``: start < k <= min(end, start + W); ``end`` defaults to K - 1."""
        end = self.K - 1 if end is None else end
        return np.arange(start + 1, min(end, start + self.params.reach) + 1)

    def choose(self, slot: int, l: int, start: int, rng: np.random.Generator, end: int | None = None) -> int:
        """Draw the next point from Prob(l, .) over the reach window, floored and renormalized."""
        cand = self.candidates(start, end)
        prob = np.maximum(self.actors[slot].prob_row(l)[cand], self.params.prob_floor)
        total = prob.sum()
        if not np.isfinite(total):
            raise LearningError(
                f"the actor of slot {slot} has non-finite probabilities for primitive {l} "
                f"(eta_actor {self.params.eta_actor:g}, eta_critic {self.params.eta_critic:g}): "
                "its weights diverged"
            )
        return int(rng.choice(cand, p=prob / total))

    def value(self, i: int) -> float:
        return self.critic.value(i) if i < self.S else 0.0

    def update(self, l: int, chosen: list[int], r: float, v_next: float, suppress: bool = True) -> float:
        """Eqs. (10)-(13) for primitive ``l`` with the points ``chosen`` by its slots.

        Returns the TD error E = r + gamma V(l+1) - V(l); ``v_next`` is V(l+1)
        (0 after the trial's last primitive). ``suppress=False`` skips eq. (12).
        """
        p = self.params
        E = r + p.gamma * v_next - self.critic.value(l)  # eq. (10)
        for actor, j in zip(self.actors, chosen):
            actor.weights[l, j] += p.eta_actor * E * actor.basis_at(l, j)  # eq. (11)
            if E > 0 and suppress:
                actor.weights[l, j + 1 :] += self._suppress(j)  # eq. (12)
        self.critic.weights += p.eta_critic * E * self.critic.B[l]  # eq. (13)
        return float(E)


def stroke_layout(stage: Stage, strokes: np.ndarray) -> list[tuple[int, int]]:
    """(slots, cap) of ``stage`` on each pen-down stroke."""
    return [(stage.slots_for(int(b - a + 1)), stage.cap_for(int(b - a + 1))) for a, b in strokes]


def agent_numbers(slots: int, S: int, K: int) -> int:
    """Numbers the tables of a stage hold: actors and softmax preferences (slots x S x K each), the
    shared bases (K x K, S x S) and the critic."""
    return 2 * slots * S * K + K * K + S * S + S


def check_agent_numbers(slots: int, S: int, K: int, where: str = "a stage") -> None:
    """Raise InvalidInput, before anything is allocated, if a stage's tables exceed MAX_AGENT_NUMBERS."""
    n = agent_numbers(int(slots), int(S), int(K))
    if n > MAX_AGENT_NUMBERS:
        raise InvalidInput(
            f"{where} of {slots} via-points per primitive and {S} primitives on {K} teaching "
            f"samples needs agent tables of {n} numbers, over the limit of "
            f"{limit_text('MAX_AGENT_NUMBERS')}; lower its slots or cap (or per_samples' scaling), "
            "or the trajectory's samples"
        )


def check_stages_fit(stages, strokes: np.ndarray, K: int) -> None:
    """:func:`check_agent_numbers` for every stage of a curriculum (before its growth), before the first trial."""
    for i, stage in enumerate(stages):
        layout = stroke_layout(stage, strokes)
        check_agent_numbers(max(s for s, _ in layout), sum(c for _, c in layout), K, f"stages.{i}")


def _check_finite(state: dict[str, np.ndarray], names) -> None:
    """Raise InvalidInput naming the first learned array of ``names`` that holds NaN or inf."""
    for name in names:
        if name in state and not np.isfinite(np.asarray(state[name], dtype=float)).all():
            raise InvalidInput(f"agent state: {name} holds NaN or inf")


class PaperAgent:
    """The paper's agent: a fresh :class:`ActorCritic` per stage, trials built slot by slot.

    Within each pen-down stroke, a primitive starts where the previous one
    ended; its slots choose increasing points in turn, and a choice of the
    stroke's last sample ends it. With ``force_end`` the last primitive the
    stage's cap allows ends at the stroke's last sample.
    """

    def __init__(self, params: AgentParams = AgentParams()):
        self.params = params
        self.stage: Stage | None = None
        self.net: ActorCritic | None = None

    @property
    def _stage(self) -> Stage:
        """The current stage: :meth:`begin_stage` sets it before anything reads it."""
        assert self.stage is not None, "begin_stage comes first"
        return self.stage

    @property
    def _net(self) -> ActorCritic:
        """The current stage's actor-critic: :meth:`begin_stage` builds it before anything reads it."""
        assert self.net is not None, "begin_stage comes first"
        return self.net

    def begin_stage(self, stage: Stage, strokes: np.ndarray, K: int, handover: Handover | None = None) -> None:
        self.stage, self.strokes = stage, np.asarray(strokes)
        self.layout = stroke_layout(stage, self.strokes)
        self.net = ActorCritic(self.params, max(s for s, _ in self.layout), sum(c for _, c in self.layout), K)

    def choose(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        return self._choose(rng)

    def _choose(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        stage = self._stage
        prims: list[tuple[int, ...]] = []
        point = 0  # index of the chosen point in the trial, as point rewards count them
        for (first, last), (slots, cap) in zip(self.strokes, self.layout):
            k, count = int(first), 0
            while k < last and count < cap:
                pts = [k]
                final = count == cap - 1
                for slot in range(slots):
                    if final and slot == slots - 1 and stage.force_end:
                        pts.append(int(last))
                        point += 1
                        break
                    pts.append(self._pick(slot, len(prims), pts[-1], int(last), rng, point))
                    point += 1
                    if pts[-1] == last:
                        break
                prims.append(tuple(pts))
                count += 1
                k = pts[-1]
        return prims

    def _pick(self, slot: int, l: int, start: int, last: int, rng: np.random.Generator, point: int) -> int:
        """Slot ``slot`` of primitive ``l`` chooses the point after ``start`` (the stroke ends at ``last``)."""
        return self._net.choose(slot, l, start, rng, end=last)

    def update(self, primitives: list[tuple[int, ...]], rewards: Rewards) -> list[float]:
        td = []
        for i, (p, r) in enumerate(zip(primitives, rewards.values)):
            v_next = self._net.value(i + 1) if i + 1 < len(primitives) else 0.0
            td.append(self._net.update(i, list(p[1:]), r, v_next, suppress=self._stage.suppress))
        return td

    def state(self) -> dict[str, np.ndarray]:
        return {"actors": np.stack([a.weights for a in self._net.actors]), "critic": self._net.critic.weights.copy()}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        _check_finite(state, ("actors", "critic", "preference", "baseline", "scale"))
        actors = np.asarray(state["actors"], dtype=float)
        if actors.shape != (len(self._net.actors), *self._net.actors[0].weights.shape):
            raise InvalidInput(f"agent state: actor weights of shape {actors.shape} do not fit this stage")
        for a, w in zip(self._net.actors, actors):
            a.weights[:] = w
        self._net.critic.weights[:] = state["critic"]


class LocalCreditAgent(PaperAgent):
    """The paper's agent, with local credit in the stages rewarded per via-point.

    Stage 1 (one reward per primitive) runs the paper's actor-critic
    unchanged. In a stage whose reward is a point reward (``"local_l8"`` by
    default) every slot's choice gets its own reward, from the error between
    its two neighbouring points (the part of the letter that moving it
    changes), instead of one reward shared by all slots of a primitive:

    * each (primitive l, slot) has a softmax actor over the candidate
      samples k, starting from a Gaussian around an even spread of the
      stroke's points (``_prior``);
    * it learns by the policy gradient of a bandit with a baseline: with
      advantage A = (r - b) / s (b the slot's running mean reward, its
      critic; s the stage's running scale of r - b),
      ``h[k] += eta A (1[k chosen] - pi(k))``;
    * in each trial a slot explores (samples its softmax) with chance
      ``explore_fraction`` and otherwise plays its most preferred point, so
      that few neighbours move at once and a local reward speaks about its
      own slot's choice; only exploring slots learn.

    The softmaxes sharpen until the trials repeat, which a ``settle`` stage
    waits for: the final movement is the learned policy, not a lucky draw.
    """

    def begin_stage(self, stage: Stage, strokes: np.ndarray, K: int, handover: Handover | None = None) -> None:
        super().begin_stage(stage, strokes, K, handover)
        self.local = stage.reward_kind is RewardKind.PER_POINT
        if self.local:
            rows, slots = self._net.S, self._net.slots
            self.preference = self._prior(K)
            self.baseline = np.zeros((rows, slots))
            self.seen = np.zeros((rows, slots), dtype=bool)
            self.scale = np.zeros(1)
        # (point, primitive, slot, choice, candidates, explored) of each local choice this trial
        self._decisions: list[tuple[int, int, int, int, np.ndarray, bool]] = []

    def _prior(self, K: int) -> np.ndarray:
        """Initial softmax preferences: a Gaussian, ``prior_width`` spacings wide, around each slot's share of its
        stroke if the points spread evenly, so that the reach window rarely cuts a choice short. It
        uses only the stroke's sample count, not its shape."""
        pref = np.zeros((self._net.S, self._net.slots, K))
        k = np.arange(K)
        row = 0
        for (first, last), (slots, cap) in zip(self.strokes, self.layout):
            n = slots * cap
            spacing = max((last - first) / n, 1.0) * self.params.prior_width
            for j in range(n):
                pref[row + j // slots, j % slots] = -0.5 * ((k - (first + (j + 1) * (last - first) / n)) / spacing) ** 2
            row += cap
        return pref

    def choose(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        self._decisions = []
        return super().choose(rng)

    def _pick(self, slot: int, l: int, start: int, last: int, rng: np.random.Generator, point: int) -> int:
        if not self.local:
            return super()._pick(slot, l, start, last, rng, point)
        cand = self._net.candidates(start, last)
        h = self.preference[l, slot, cand]
        if not np.isfinite(h).all():
            raise LearningError(
                f"the softmax of slot {slot} of primitive {l} has non-finite preferences "
                f"(eta_preference {self.params.eta_preference:g}): they diverged"
            )
        explore = self.params.explore_fraction >= 1 or rng.random() < self.params.explore_fraction
        if explore:
            pi = np.exp(h - h.max())
            choice = int(rng.choice(cand, p=pi / pi.sum()))
        else:
            choice = int(cand[np.argmax(h)])
        self._decisions.append((point, l, slot, choice, cand, explore))
        return choice

    def update(self, primitives: list[tuple[int, ...]], rewards: Rewards) -> list[float]:
        if not self.local:
            return super().update(primitives, rewards)
        p, td = self.params, [0.0] * len(rewards.values)
        for point, l, slot, k, cand, explore in self._decisions:
            r = rewards.values[point]
            if not self.seen[l, slot]:
                self.baseline[l, slot], self.seen[l, slot] = r, True
            delta = r - self.baseline[l, slot]
            self.baseline[l, slot] += p.baseline_rate * delta
            if not explore:
                continue
            self.scale[0] += p.baseline_rate * (delta * delta - self.scale[0])
            advantage = delta / np.sqrt(self.scale[0]) if self.scale[0] > 0 else 0.0
            h = self.preference[l, slot, cand]
            pi = np.exp(h - h.max())
            pi /= pi.sum()
            self.preference[l, slot, cand] -= p.eta_preference * advantage * pi
            self.preference[l, slot, k] += p.eta_preference * advantage
            td[point] = float(delta)
        return td

    def state(self) -> dict[str, np.ndarray]:
        out = super().state()
        if self.local:
            out.update(
                preference=self.preference.copy(),
                baseline=self.baseline.copy(),
                seen=self.seen.copy(),
                scale=self.scale.copy(),
            )
        return out

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        super().load_state(state)
        if self.local:
            for name in ("preference", "baseline", "seen", "scale"):
                getattr(self, name)[...] = state[name]


def make_agent(params: AgentParams) -> TrialAgent:
    """The learning agent ``params.kind`` names (baselines: :func:`~viapoint.experiments.runs.make_search_agent`)."""
    if params.kind not in LEARNING_KINDS:
        raise InvalidInput(f"agent kind {params.kind!r} is a baseline, not a learning agent")
    return {"paper": PaperAgent, "local_credit": LocalCreditAgent}[params.kind](params)
