"""The analytic casadi model against MuJoCo, at seeded random states."""

import mujoco
import numpy as np
import pytest

from viapoint.physics.dynamics import Dynamics


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(42)
    return (
        rng.uniform(-np.pi, np.pi, size=(25, 2)),
        rng.uniform(-6, 6, size=(25, 2)),
        rng.uniform(-40, 40, size=(25, 2)),
    )


def _forward(arm, q, qd):
    data = mujoco.MjData(arm.model)
    data.qpos[:], data.qvel[:] = q, qd
    mujoco.mj_forward(arm.model, data)
    return data


def test_mass_matrix_matches_mj_fullM(arm, states):
    dyn = Dynamics(arm)
    for q, qd, _ in zip(*states):
        data = _forward(arm, q, qd)
        full = np.zeros((2, 2))
        mujoco.mj_fullM(arm.model, data, full)
        np.testing.assert_allclose(np.array(dyn.mass(q)), full, atol=1e-9, rtol=0)


def test_bias_forces_match_qfrc_bias(arm, states):
    dyn = Dynamics(arm)
    for q, qd, _ in zip(*states):
        data = _forward(arm, q, qd)
        np.testing.assert_allclose(np.array(dyn.bias(q, qd)).ravel(), data.qfrc_bias, atol=1e-9, rtol=0)


def test_passive_forces_match_qfrc_passive_off_diagonal_included(arm, states):
    dyn = Dynamics(arm)
    for q, qd, _ in zip(*states):
        data = _forward(arm, q, qd)
        np.testing.assert_allclose(np.array(dyn.passive(q, qd)).ravel(), data.qfrc_passive, atol=1e-9, rtol=0)
    # The off-diagonal terms are really there: a shoulder velocity loads the elbow.
    data = _forward(arm, arm.q_rest, np.array([1.0, 0.0]))
    assert data.qfrc_passive[1] == pytest.approx(-0.10, abs=1e-12)


def test_commanded_torque_matches_mj_inverse(arm, states):
    dyn = Dynamics(arm)
    data = mujoco.MjData(arm.model)
    for q, qd, qdd in zip(*states):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(arm.model, data)
        np.testing.assert_allclose(np.array(dyn.torque(q, qd, qdd)).ravel(), data.qfrc_inverse, atol=1e-9, rtol=0)


def test_forward_dynamics_inverts_commanded_torque(arm, states):
    dyn = Dynamics(arm)
    for q, qd, qdd in zip(*states):
        tau = dyn.torque(q, qd, qdd)
        np.testing.assert_allclose(np.array(dyn.accel(q, qd, tau)).ravel(), qdd, atol=1e-9)


@pytest.mark.parametrize("viscoelastic", [True, False])
def test_row_wise_numpy_calls_equal_casadis_own_evaluation_bit_for_bit(arm, viscoelastic):
    dyn = Dynamics(arm, viscoelastic=viscoelastic)
    rng = np.random.default_rng(3)
    for n in (1, 9, 81):
        q, qd, u = rng.normal(size=(3, n, 2))
        for name, args in (("torque", (q, qd, u)), ("accel", (q, qd, u)), ("passive", (q, qd))):
            direct = np.asarray(getattr(dyn, name).map(n)(*(a.T for a in args))).T
            np.testing.assert_array_equal(getattr(dyn, f"{name}_np")(*args), direct, err_msg=f"{name}, n={n}")
    strided = np.asfortranarray(q)  # any memory layout is read as rows
    np.testing.assert_array_equal(dyn.passive_np(strided, qd), dyn.passive_np(q, qd))


def test_row_wise_calls_reject_arrays_that_are_not_n_by_2_of_one_length(arm):
    from viapoint.errors import InvalidInput

    dyn = Dynamics(arm)
    q = np.zeros((5, 2))
    with pytest.raises(InvalidInput, match=r"torque takes \(n, 2\) arrays of equal length, got \[\(5, 3\)"):
        dyn.torque_np(np.zeros((5, 3)), q, q)
    with pytest.raises(InvalidInput, match="equal length"):
        dyn.passive_np(q, np.zeros((6, 2)))
