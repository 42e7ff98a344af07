"""RBF networks and the actor-critic updates, eqs. (1)-(13), on hand-computed cases."""

import numpy as np
import pytest

from viapoint.errors import InvalidInput
from viapoint.learning.agent import ActorCritic, AgentParams
from viapoint.learning.rbf import GridRBF2D, normalized_gaussian


def test_normalized_gaussian_rows_sum_to_one_and_have_the_right_shape():
    b = normalized_gaussian(np.linspace(0, 9, 7), np.arange(10), 10.0)
    assert b.shape == (7, 10)
    np.testing.assert_allclose(b.sum(axis=1), 1.0, atol=1e-15)


def test_normalized_gaussian_matches_eq_2_by_hand():
    b = normalized_gaussian(np.array([0.0]), np.array([0.0, 1.0, 2.0]), 12.0)
    a = np.exp(-12.0 * np.array([0, 1, 4]) / 2)
    np.testing.assert_allclose(b[0], a / a.sum(), rtol=1e-14)


def test_normalized_gaussian_rejects_bad_shapes_with_value_error():
    with pytest.raises(ValueError, match="1-D"):
        normalized_gaussian(np.zeros((2, 2)), np.arange(3), 1.0)
    with pytest.raises(ValueError, match="shape M must be positive"):
        normalized_gaussian(np.zeros(2), np.arange(3), 0.0)


def test_two_d_basis_factorizes_into_eq_1():
    net = GridRBF2D(3, 4, 10.0, 12.0, 1.0)
    l, k = 1, 2
    a = np.exp(-10.0 * (l - np.arange(3))[:, None] ** 2 / 2 - 12.0 * (k - np.arange(4))[None, :] ** 2 / 2)
    b = a / a.sum()
    assert net.basis_at(l, k) == pytest.approx(b[l, k], rel=1e-14)
    net.weights[:] = np.arange(12.0).reshape(3, 4)
    np.testing.assert_allclose(net.prob_row(l)[k], np.sum(net.weights * b), rtol=1e-13)  # eq. (3)


def test_uniform_weights_give_uniform_prob():
    net = GridRBF2D(5, 20, 10.0, 12.0, 1.0)
    np.testing.assert_allclose(net.prob_row(2), 1.0, atol=1e-14)


def test_one_td_update_by_hand():
    params = AgentParams()
    agent = ActorCritic(params, slots=1, S=3, K=50)
    agent.critic.weights[:] = [0.5, 0.3, 0.1]

    def v(i):
        return float(agent.critic.B[i] @ agent.critic.weights)

    r, l, j = 0.9, 0, 10
    expected_E = r + 0.2 * v(1) - v(0)  # eq. (10)
    w_before = agent.actors[0].weights.copy()
    b_actor = agent.actors[0].basis_at(l, j)
    b_critic = agent.critic.B[l].copy()
    c_before = agent.critic.weights.copy()
    E = agent.update(l, [j], r, v_next=v(1))
    assert E == pytest.approx(expected_E, rel=1e-14)
    assert E > 0
    dw = agent.actors[0].weights - w_before
    assert dw[l, j] == pytest.approx(2.0 * E * b_actor, rel=1e-13)  # eq. (11)
    k = np.arange(j + 1, 50)
    np.testing.assert_allclose(dw[l, j + 1 :], -5.0 / (1 + np.exp(-((k - j) - 30) / 6.0)), rtol=1e-13)  # eq. (12)
    assert dw[l, j + 30] == pytest.approx(-2.5)
    assert np.all(dw[l, :j] == 0) and np.all(dw[1:] == 0)
    np.testing.assert_allclose(agent.critic.weights - c_before, 0.15 * E * b_critic, rtol=1e-12, atol=1e-16)  # eq. (13)


def test_negative_td_error_does_not_suppress_later_points():
    agent = ActorCritic(AgentParams(), slots=1, S=2, K=40)
    agent.critic.weights[:] = 1.0
    before = agent.actors[0].weights.copy()
    E = agent.update(0, [5], r=0.1, v_next=0.0)
    assert E < 0
    dw = agent.actors[0].weights - before
    assert dw[0, 5] < 0 and np.count_nonzero(dw) == 1


def test_choices_stay_in_the_reach_window_and_are_seeded():
    agent = ActorCritic(AgentParams(reach=30), slots=1, S=4, K=130)
    a = [agent.choose(0, 0, 10, np.random.default_rng(7)) for _ in range(50)]
    b = [agent.choose(0, 0, 10, np.random.default_rng(7)) for _ in range(50)]
    assert a == b
    rng = np.random.default_rng(1)
    picks = [agent.choose(0, 0, 10, rng) for _ in range(500)]
    # Well inside the letter the window, not its end, bounds the choice: 11 ... 10 + reach, each drawn.
    assert set(picks) == set(range(11, 41))
    assert set(agent.choose(0, 0, 110, rng) for _ in range(500)) == set(range(111, 130))  # the end bounds it


def test_bad_agent_parameter_is_rejected():
    with pytest.raises(InvalidInput, match="eta_actor must be positive"):
        AgentParams(eta_actor=-1.0)
    with pytest.raises(InvalidInput, match="gamma must lie in"):
        AgentParams(gamma=1.5)
