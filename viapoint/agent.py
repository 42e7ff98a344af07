"""The actor-critic agent of section 3.2.1 and 3.3: eqs. (10)-(13), Table 1.

One actor per via-point slot of a primitive, each an RBF over (l, k); a
critic over the primitive index. Every random draw takes the caller's
``numpy.random.Generator``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.rbf import GridRBF1D, GridRBF2D


@dataclasses.dataclass(frozen=True)
class AgentParams:
    """Table 1 (paper), plus the open points of MODEL.md 2.5 and 2.8."""

    M_actor_l: float = 10.0  # M^A_i
    M_actor_k: float = 12.0  # M^A_j
    M_critic: float = 10.0  # M^C_k
    gamma: float = 0.20
    eta_actor: float = 2.00
    eta_critic: float = 0.15
    G: float = 5.0
    p: float = 30.0
    T: float = 6.0
    window: int = 30  # W: reach window in samples (MODEL.md 2.5, the paper's p)
    initial_weight: float = 1.0  # actor weights start uniform and positive (MODEL.md 2.8)
    prob_floor: float = 0.001  # Prob is clipped below here before renormalizing (MODEL.md 2.5)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name != "gamma" and not (np.isfinite(v) and v > 0):
                raise InvalidInput(f"agent parameter {f.name} must be positive and finite, got {v!r}")
        if not 0 <= self.gamma <= 1:
            raise InvalidInput(f"gamma must lie in [0, 1], got {self.gamma}")


class Agent:
    """Actors (one per slot) and a critic for primitives l = 0..S-1 over K candidates."""

    def __init__(self, params: AgentParams, slots: int, S: int, K: int):
        if slots < 1 or S < 1 or K < 2:
            raise InvalidInput(f"need slots >= 1, S >= 1, K >= 2; got {slots}, {S}, {K}")
        self.params, self.slots, self.S, self.K = params, slots, S, K
        self.actors = [GridRBF2D(S, K, params.M_actor_l, params.M_actor_k, params.initial_weight) for _ in range(slots)]
        self.critic = GridRBF1D(S, params.M_critic)
        k = np.arange(K)
        self._suppress = lambda j: -params.G / (1.0 + np.exp(-((k[j + 1 :] - j) - params.p) / params.T))

    def candidates(self, start: int) -> np.ndarray:
        """Indices a slot may choose after ``start``: start < k <= min(K-1, start + W)."""
        return np.arange(start + 1, min(self.K - 1, start + self.params.window) + 1)

    def choose(self, slot: int, l: int, start: int, rng: np.random.Generator) -> int:
        """Draw the next point from Prob(l, .) over the reach window, floored and renormalized."""
        cand = self.candidates(start)
        prob = np.maximum(self.actors[slot].prob_row(l)[cand], self.params.prob_floor)
        return int(rng.choice(cand, p=prob / prob.sum()))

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

    def state(self) -> dict:
        return {"actors": [a.weights.copy() for a in self.actors], "critic": self.critic.weights.copy()}

    def load_state(self, state: dict) -> None:
        for a, w in zip(self.actors, state["actors"]):
            a.weights[:] = w
        self.critic.weights[:] = state["critic"]
