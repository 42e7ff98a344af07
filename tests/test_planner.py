"""The CTC planner: boundary conditions, via-points, accuracy, free times."""

import mujoco
import numpy as np
import pytest

import viapoint
from viapoint.physics.planner import BASELINE, Planner, held_planner
from viapoint.physics.tasks import random_task


@pytest.fixture(scope="module")
def ten_via(arm, letter_points):
    return viapoint.plan(arm, letter_points, duration=2.6)


def test_plan_starts_and_ends_at_rest(ten_via):
    for k in (0, -1):
        np.testing.assert_allclose(ten_via.qd[k], 0.0, atol=1e-9)
        np.testing.assert_allclose(ten_via.qdd[k], 0.0, atol=1e-8)


def test_plan_hits_every_via_point_at_its_pass_time(ten_via, letter_points):
    np.testing.assert_allclose(ten_via.pass_times, np.linspace(0, 2.6, 11), atol=1e-12)
    np.testing.assert_allclose(ten_via.pen[ten_via.pass_nodes], letter_points, atol=1e-6, rtol=0)
    pen_at_times = np.stack([np.interp(ten_via.pass_times, ten_via.t, ten_via.pen[:, i]) for i in range(2)], -1)
    np.testing.assert_allclose(pen_at_times, letter_points, atol=1e-6, rtol=0)


def test_planned_torque_equals_mj_inverse_along_the_planned_motion(arm, ten_via):
    data = mujoco.MjData(arm.model)
    for q, qd, qdd, tau in zip(ten_via.q, ten_via.qd, ten_via.qdd, ten_via.tau):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(arm.model, data)
        np.testing.assert_allclose(data.qfrc_inverse, tau, atol=1e-6, rtol=0)


def test_cost_is_within_one_percent_of_a_four_times_finer_grid(arm, letter_points, ten_via):
    fine = Planner(arm, intervals=4 * (len(ten_via.t) - 1)).plan(letter_points, duration=2.6)
    assert len(fine.t) - 1 == 4 * (len(ten_via.t) - 1)
    assert abs(ten_via.cost - fine.cost) / fine.cost < 0.01


def test_point_to_point_cost_is_within_one_percent_of_a_four_times_finer_grid(arm, letter_points):
    pts = letter_points[[0, 5]]
    coarse = viapoint.plan(arm, pts, duration=0.6)
    fine = Planner(arm, intervals=400).plan(pts, duration=0.6)
    assert abs(coarse.cost - fine.cost) / fine.cost < 0.01


def test_cost_equals_half_integral_of_squared_torque_rate(ten_via):
    # The torque rate is linear between nodes: integrate its square exactly (Simpson is exact for quadratics).
    r0, r1, h = ten_via.tau_rate[:-1], ten_via.tau_rate[1:], np.diff(ten_via.t)[:, None]
    assert ten_via.cost == pytest.approx(0.5 * np.sum(h / 3 * (r0**2 + r0 * r1 + r1**2)), rel=1e-9)
    np.testing.assert_allclose(ten_via.tau_at(ten_via.t), ten_via.tau, atol=1e-12)


def test_baseline_cost_equals_half_integral_of_squared_torque_rate(arm, letter_points):
    from viapoint.physics.planner import BASELINE

    plan = Planner(arm, settings=BASELINE).plan(letter_points, duration=2.6)
    assert plan.tau_rate is None and len(plan.t) == 101
    rate = np.diff(plan.tau, axis=0) / np.diff(plan.t)[:, None]
    assert plan.cost == pytest.approx(0.5 * np.sum(rate**2 * np.diff(plan.t)[:, None]), rel=1e-9)


def test_free_pass_times_never_cost_more_than_equal_spacing(arm, letter_points):
    rng = np.random.default_rng(3)
    for _ in range(3):
        idx = np.sort(rng.choice(np.arange(1, 10), size=4, replace=False))
        pts = letter_points[np.r_[0, idx, 10]]
        fixed = viapoint.plan(arm, pts, duration=1.5)
        free = viapoint.plan(arm, pts, duration=1.5, free_times=True)
        assert free.cost <= fixed.cost
        assert free.duration == pytest.approx(1.5)
        np.testing.assert_allclose(free.pen[free.pass_nodes], pts, atol=1e-6)
        assert np.all(np.diff(free.pass_times) >= 0.2 * 1.5 / 5 - 1e-9)


def test_free_pass_times_lower_the_cost_of_an_unevenly_spaced_path(arm):
    c = arm.home_pen
    pts = c + np.array([[-0.06, 0.0], [-0.05, 0.0], [0.06, 0.0]])  # a short hop, then a long one
    fixed = viapoint.plan(arm, pts, duration=1.0)
    free = viapoint.plan(arm, pts, duration=1.0, free_times=True)
    assert free.cost < 0.8 * fixed.cost
    assert free.pass_times[1] < 0.5


def test_given_pass_times_are_respected(arm, letter_points):
    times = np.array([0.0, 0.3, 0.9, 1.2])
    p = viapoint.plan(arm, letter_points[:4], times=times)
    np.testing.assert_allclose(p.pass_times, times, atol=1e-12)
    np.testing.assert_allclose(p.pen[p.pass_nodes], letter_points[:4], atol=1e-6)


def test_tc_criterion_hits_via_points_and_its_torque_is_consistent(arm, letter_points):
    tc = viapoint.plan(arm, letter_points[:6], duration=1.2, criterion="tc")
    ctc = viapoint.plan(arm, letter_points[:6], duration=1.2)
    np.testing.assert_allclose(tc.pen[tc.pass_nodes], letter_points[:6], atol=1e-6)
    data = mujoco.MjData(arm.model)
    for q, qd, qdd, tau in zip(tc.q, tc.qd, tc.qdd, tc.tau):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(arm.model, data)
        np.testing.assert_allclose(data.qfrc_inverse, tau, atol=1e-6)
    assert np.abs(tc.pen - ctc.pen).max() > 1e-4  # a different criterion, a different path


def test_problem_structure_is_built_once_and_reused(arm, letter_points):
    planner = Planner(arm)
    planner.plan(letter_points[:3], duration=1.0)
    problem = planner.problem(2, 12, False)
    for shift in (0.0, 0.01, -0.01):
        planner.plan(letter_points[:3] + shift, duration=0.9 + shift)
    assert planner.problem(2, 12, False) is problem
    assert len(planner._problems) == 1


def test_a_loop_of_plan_calls_gives_a_held_planners_plans_on_one_reused_planner(arm):
    rng = np.random.default_rng(3)
    tasks = [random_task(arm, rng, via=(0, 3), duration=(0.3, 1.2)) for _ in range(6)]
    held = Planner(arm)
    for points, times in tasks:
        a, b = viapoint.plan(arm, points, times=times), held.plan(points, times=times)
        for name in ("t", "q", "qd", "qdd", "tau", "pen", "pass_times"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert a.cost == b.cost
    assert held_planner(arm) is held_planner(arm)
    assert held_planner(arm, "tc") is not held_planner(arm)
    assert held_planner(arm, settings=BASELINE) is not held_planner(arm)
    assert held_planner(viapoint.load_arm()) is not held_planner(arm)  # an arm is the same arm by identity


def test_grid_follows_the_longest_segment(arm, letter_points):
    planner = Planner(arm)
    # 50 ms intervals, at least 8 per segment, rounded up to 8, 12, 16, 24, 32, ...
    for duration, n in ((0.1, 8), (0.4, 8), (0.41, 12), (0.6, 12), (0.61, 16), (2.0, 48)):
        assert len(planner.plan(letter_points[[0, 3]], duration=duration).t) - 1 == n, duration
    plan = planner.plan(letter_points[:3], times=[0.0, 0.1, 1.0])
    assert len(plan.t) - 1 == 2 * 24
    assert Planner(arm, intervals=100).plan(letter_points[:3], duration=1.0).t.size == 101


@pytest.mark.parametrize("solver", ["newton", "ipopt"])
def test_new_code_is_solved_at_once_and_compiled_in_the_background_bit_for_bit(arm, tmp_path, monkeypatch, solver):
    import dataclasses

    from viapoint.physics import planner as planner_module

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path))
    monkeypatch.setattr(planner_module, "_QUEUE", [])
    settings = dataclasses.replace(planner_module.DEFAULT, solver=solver)
    pts = arm.home_pen + np.array([[-0.03, 0.0], [0.0, 0.02], [0.03, 0.0]])

    def compiled_code(planner):  # Newton's functions serve every structure; IPOPT compiles each
        return planner._newton() if solver == "newton" else planner.problem(2, 8, False)

    planner = Planner(arm, settings=settings)
    first = planner.plan(pts, duration=0.5)
    assert compiled_code(planner)._compilation is not None  # solved by casadi's virtual machine meanwhile
    planner_module.finish_compiling()
    assert compiled_code(planner)._compilation is None and list((tmp_path / "jit").glob("nlp_*.so"))
    compiled = planner.plan(pts, duration=0.5)
    for name in ("q", "qd", "tau", "tau_rate"):
        assert np.array_equal(getattr(first, name), getattr(compiled, name)), name
    assert first.cost == compiled.cost
    later = Planner(arm, settings=settings)  # another planner (or process) loads the library through the index
    later.plan(pts, duration=0.5)
    assert compiled_code(later)._compilation is None


def test_bad_planner_settings_raise_invalid_input_naming_the_value():
    from viapoint.errors import InvalidInput
    from viapoint.physics.planner import PlannerSettings

    with pytest.raises(InvalidInput, match="control must be one of .* got 'cubic'"):
        PlannerSettings(control="cubic")
    with pytest.raises(InvalidInput, match="interval_s must be a positive number of seconds or None, got -0.1"):
        PlannerSettings(interval_s=-0.1)
    with pytest.raises(InvalidInput, match="substeps must be a positive integer, got 0"):
        PlannerSettings(substeps=0)
    with pytest.raises(InvalidInput, match="tol must be a positive number, got nan"):
        PlannerSettings(tol=float("nan"))
    with pytest.raises(InvalidInput, match="newton_tol must be a positive number, got 0"):
        PlannerSettings(newton_tol=0)


def test_a_failed_compile_warns_and_keeps_planning_on_the_virtual_machine(arm, tmp_path, monkeypatch):
    from viapoint.physics import nlp_cache
    from viapoint.physics import planner as planner_module

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path))
    monkeypatch.setattr(planner_module, "_QUEUE", [])

    def broken(solver):
        raise viapoint.errors.PlanningError("no compiler", status="compile_failed")

    monkeypatch.setattr(nlp_cache, "compiled_library", broken)  # the forked child inherits it
    pts = arm.home_pen + np.array([[-0.03, 0.0], [0.03, 0.01]])
    planner = Planner(arm)
    before = planner.plan(pts, duration=0.4)
    with pytest.warns(UserWarning, match="compiling Newton's functions failed; planning without jit"):
        planner_module.finish_compiling()
    assert planner._newton()._compilation is None and not list((tmp_path / "jit").glob("nlp_*.so"))
    assert planner.plan(pts, duration=0.4).cost == before.cost
