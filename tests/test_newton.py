"""Newton's method on the KKT equations against IPOPT, and its KKT matrix against casadi's own."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from viapoint.physics import planner as planner_module
from viapoint.physics.planner import DEFAULT, NEWTON_CONVERGED, Planner
from viapoint.physics.tasks import random_task

IPOPT = dataclasses.replace(DEFAULT, solver="ipopt")


@pytest.fixture(scope="module")
def planners(arm):
    return Planner(arm, jit=False), Planner(arm, jit=False, settings=IPOPT)


def test_newton_reaches_ipopts_optimum_on_random_tasks(arm, planners):
    newton, ipopt = planners
    rng = np.random.default_rng(31)
    for _ in range(8):
        points, times = random_task(arm, rng)
        a, b = newton.plan(points, times=times), ipopt.plan(points, times=times)
        assert a.solver.status == NEWTON_CONVERGED
        # Newton stops at residuals of 1e-8 of the iterate's size: the pen within 0.1 um of IPOPT's
        # (62 nm at worst on 30 such tasks), far inside the grid's own 15 um.
        assert abs(a.cost - b.cost) <= 1e-7 * b.cost
        np.testing.assert_allclose(a.pen, b.pen, atol=1e-7, rtol=0)
        np.testing.assert_allclose(a.tau, b.tau, atol=1e-6, rtol=0)
    assert newton.newton_fallbacks == 0


def test_a_tighter_newton_tolerance_takes_more_steps_to_ipopts_optimum(arm, letter_points):
    tight = Planner(arm, jit=False, settings=dataclasses.replace(DEFAULT, newton_tol=1e-12))
    ipopt = Planner(arm, jit=False, settings=dataclasses.replace(IPOPT, tol=1e-10))
    default = Planner(arm, jit=False)
    a, b, ref = (
        default.plan(letter_points, duration=2.6),
        tight.plan(letter_points, duration=2.6),
        ipopt.plan(letter_points, duration=2.6),
    )
    assert b.solver.iterations > a.solver.iterations
    assert abs(b.cost - ref.cost) <= 1e-11 * ref.cost < abs(a.cost - ref.cost)


def test_the_shortest_stroke_converges_without_ipopt(arm, planners):
    newton, ipopt = planners
    points = arm.home_pen + np.array([[0.0, 0.0], [0.002, 0.001]])
    a, b = newton.plan(points, duration=0.02), ipopt.plan(points, duration=0.02)  # one teaching step
    assert a.solver.status == NEWTON_CONVERGED
    assert abs(a.cost - b.cost) <= 1e-8 * b.cost


def test_a_problem_newton_does_not_solve_goes_to_ipopt(arm, letter_points, monkeypatch):
    monkeypatch.setattr(planner_module, "NEWTON_MAX_ITER", 1)  # the spline guess is not one step away
    planner = Planner(arm, jit=False)
    plan = planner.plan(letter_points[:4], duration=0.9)
    assert plan.solver.status == "Solve_Succeeded" and planner.newton_fallbacks == 1
    reference = Planner(arm, jit=False, settings=IPOPT).plan(letter_points[:4], duration=0.9)
    assert plan.cost == reference.cost


def test_assembled_kkt_matrix_equals_casadis_exact_jacobian_of_the_kkt_residual(arm, letter_points):
    # Three segments of 8 intervals, at a random iterate with random multipliers.
    planner = Planner(arm, jit=False)
    planner.plan(letter_points[:4], duration=0.9)
    problem = planner.problem(3, 8, False)
    system, functions = problem.system, planner._newton()
    interval, via = functions.mapped(system.N, system.V)
    rng = np.random.default_rng(3)
    nlp = problem._nlp(planner.dyn, planner.settings)
    p_value = np.concatenate([letter_points[1:3].ravel(), [0.3, 0.3, 0.3]])
    y_value = rng.normal(size=system.nw + system.ng) * 0.3
    # casadi: the Lagrangian's exact derivatives on the whole NLP, fixed entries removed
    w, lam = nlp["x"], ca.MX.sym("lam", system.ng)
    y = ca.vertcat(w, lam)
    lagrangian = nlp["f"] + ca.dot(lam, nlp["g"])
    residual = ca.vertcat(ca.gradient(lagrangian, w), nlp["g"])
    exact = ca.Function("exact", [y, nlp["p"]], [residual, ca.jacobian(residual, y)])
    r_exact, J_exact = (np.asarray(v) for v in exact(y_value, p_value))
    keep = system.keep
    # viapoint: the same quantities from the interval and via functions and the index tables
    system._bind(interval, via)
    system.y[:] = y_value
    system.h[:] = 0.3 / 8
    system._evaluate(letter_points[1:3])
    values = np.bincount(system.mapping, weights=system.out[system.source] * system.sign, minlength=system.nnz)
    J = np.asarray(ca.DM(system.sparsity, values))
    np.testing.assert_allclose(system.r[keep], r_exact.ravel()[keep], rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(J, J_exact[np.ix_(keep, keep)], rtol=1e-10, atol=1e-8)


def test_an_unknown_solver_is_invalid_input():
    from viapoint.errors import InvalidInput
    from viapoint.physics.planner import PlannerSettings

    with pytest.raises(InvalidInput, match="solver must be one of .* got 'snopt'"):
        PlannerSettings(solver="snopt")
