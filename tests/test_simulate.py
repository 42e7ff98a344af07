"""Open-loop execution in MuJoCo against the plan."""

import numpy as np
import pytest

import viapoint
from viapoint.errors import InvalidInput, SimulationError


@pytest.fixture(scope="module")
def ten_via_run(arm, letter_points):
    plan = viapoint.plan(arm, letter_points, duration=2.6)
    return plan, viapoint.execute(arm, plan)


def test_ten_via_point_plan_executes_within_five_hundredths_of_a_millimetre(ten_via_run):
    plan, run = ten_via_run
    assert run.t[-1] == pytest.approx(2.6)
    assert viapoint.compare(plan, run).pen_max_mm < 0.05


def test_applied_torque_is_the_planned_torque_at_mid_step(ten_via_run):
    plan, run = ten_via_run
    cmp = viapoint.compare(plan, run)
    assert cmp.tau_applied_max < 1e-9


def test_inverse_dynamics_of_the_executed_motion_recovers_the_planned_torque(ten_via_run):
    plan, run = ten_via_run
    cmp = viapoint.compare(plan, run)
    assert cmp.tau_inverse_rms < 1e-3  # central differences of qd, O(dt^2)
    assert cmp.tau_inverse_max < 1e-2


def _finer(arm, factor: int):
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(arm.path))
    model.opt.timestep = arm.timestep / factor
    return viapoint.physics.arm.arm_from_model(model, arm.path)


def test_the_model_time_step_is_converged_to_a_few_micrometres(arm, ten_via_run):
    plan, run = ten_via_run
    fine = viapoint.execute(_finer(arm, 16), plan)
    samples = np.arange(0.0, 2.6 + 1e-9, 0.02)  # the teaching samples the rewards read
    gap = np.abs(run.pen_at(samples) - fine.pen_at(samples)).max()
    assert gap < 4e-6  # RK4 with the torque held over each step converges as dt^2: about 2.6 um
    assert gap > 0  # the finer step is a different computation


def test_a_one_sample_stroke_executes_within_half_a_millimetre_of_a_fine_step(arm):
    # The shortest primitive a trial can choose, 20 ms from rest to rest (5 steps): its torque changes
    # fastest within one step, so holding it over the step costs most here (0.43 mm; 0.11 mm at 2 ms).
    teaching = viapoint.letter("a", arm)
    fine_arm, worst = _finer(arm, 16), 0.0
    for k in range(0, len(teaching.t) - 1, 6):
        plan = viapoint.plan(arm, teaching.pen[[k, k + 1]], times=[0.0, 0.02])
        samples = np.linspace(0.0, 0.02, 11)
        gap = viapoint.execute(arm, plan).pen_at(samples) - viapoint.execute(fine_arm, plan).pen_at(samples)
        worst = max(worst, float(np.abs(gap).max()))
    assert 1e-6 < worst < 5e-4


def test_execution_is_deterministic(arm, ten_via_run):
    plan, run = ten_via_run
    again = viapoint.execute(arm, plan)
    assert np.array_equal(run.q, again.q) and np.array_equal(run.pen, again.pen)


def test_without_the_off_diagonal_viscosity_the_path_is_missed(arm, ten_via_run, tmp_path):
    from viapoint.physics.arm import MODELS_DIR

    text = (MODELS_DIR / "arm.xml").read_text().replace('damping="0.1"', 'damping="0"')
    path = tmp_path / "arm.xml"
    path.write_text(text)
    diagonal = viapoint.load_arm(path)
    plan, _ = ten_via_run
    run = viapoint.execute(diagonal, plan)
    assert viapoint.compare(plan, run).pen_max_mm > 1.0


def test_non_finite_plan_raises_invalid_input(arm, ten_via_run):
    import dataclasses

    plan, _ = ten_via_run
    tau = plan.tau.copy()
    tau[5, 0] = np.nan
    with pytest.raises(InvalidInput, match="plan.tau holds non-finite"):
        viapoint.execute(arm, dataclasses.replace(plan, tau=tau))


def test_divergent_simulation_raises_simulation_error(arm, ten_via_run):
    import dataclasses

    plan, _ = ten_via_run
    with pytest.raises(SimulationError, match="warned|diverge"):
        viapoint.execute(arm, dataclasses.replace(plan, tau=plan.tau * 1e300))


def test_vectorized_inverse_dynamics_equals_mj_inverse(arm, ten_via_run):
    from viapoint.physics.simulate import mj_inverse_dynamics

    _, run = ten_via_run
    np.testing.assert_allclose(run.tau_inverse, mj_inverse_dynamics(arm, run.q, run.qd), atol=1e-10, rtol=0)
    assert np.abs(run.tau_inverse).max() > 0.1  # a real check: the torques are not small


def test_batched_parallel_execution_equals_one_at_a_time_bit_for_bit(arm, letter_points):
    sim = viapoint.Simulator(arm)
    plans = [
        viapoint.plan(arm, letter_points[a:b], duration=d)
        for a, b, d in ((0, 2, 0.3), (2, 7, 1.1), (0, 11, 2.6), (5, 7, 0.42))
    ]
    alone = [sim.execute(p) for p in plans]
    for threads in (1, 2, 3):
        batch = sim.execute_many(plans, threads=threads)
        for a, b in zip(alone, batch):
            for name in ("t", "q", "qd", "pen", "tau_applied", "tau_inverse"):
                assert np.array_equal(getattr(a, name), getattr(b, name)), (threads, name)
