"""Trajectory generation through via-points by minimum commanded torque change.

One optimal-control problem per (criterion, number of segments, free times):
state ``x = (q, qd, tau)``, control ``u = d tau / dt`` held constant on each
interval, RK4 multiple shooting, cost ``1/2 sum |u|^2 dt`` (eq. 4, exact for
piecewise-constant ``u``). Via-points sit on segment boundaries of the grid.
Each structure is built once and cached on a :class:`Planner`; a call only
changes its parameters (points, segment durations) and bounds.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
import warnings

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

from viapoint.errors import InvalidInput, PlanningError
from viapoint.physics.arm import Arm
from viapoint.physics.dynamics import Dynamics
from viapoint.physics.jerk import kinematic_plan
from viapoint.physics.nlp_cache import compiled_library
from viapoint.physics.plans import Plan, SolverInfo

CRITERIA = ("ctc", "tc", "hand_jerk", "angle_jerk")
#: Criteria solved as an optimal-control problem (the others are closed-form, see viapoint.physics.jerk).
OPTIMAL_CONTROL = ("ctc", "tc")
#: Default grid intervals per movement; each segment gets at least MIN_INTERVALS.
DEFAULT_INTERVALS = 100
MIN_INTERVALS = 8
#: With free times a segment keeps at least this fraction of an equal share.
MIN_SEGMENT_FRACTION = 0.2
#: Shortest time per grid interval [s]. Measured: at 1e-5 s (a 1 ms point-to-point movement)
#: IPOPT stops at its acceptable level with torques of 4e5 N m; 1e-4 s keeps a 5x margin over
#: 2e-5 s, where solves still succeed, and admits the learner's shortest primitive (one 20 ms
#: teaching step on 100 intervals, 2e-4 s per interval).
MIN_INTERVAL_S = 1e-4
#: A movement spans at least this many of the arm's simulation steps, so that its execution
#: has an inner sample (inverse dynamics, the plan-execution comparison).
MIN_STEPS = 2
#: Largest joint torque [N m] a plan that IPOPT solved only to its "acceptable" level may hold.
#: Human shoulder flexors, the strongest joint of the arm, reach about 90 N m at most (mean peak
#: static torque of young men, 89.9 N m; "Dynamic shoulder flexion strength for use in
#: occupational risk analysis and clinical assessment"), elbow flexors less. Handwriting plans
#: stay far below (31 N m at most over the 1057 plans of the default seed-0 learn run).
MAX_JOINT_TORQUE = 100.0
#: IPOPT's status for a solve that met only its looser "acceptable" tolerances.
ACCEPTABLE = "Solved_To_Acceptable_Level"


class _Problem:
    """One NLP structure: ``segments`` segments of ``n`` intervals each."""

    def __init__(self, dyn: Dynamics, segments: int, n: int, free_times: bool, jit: bool, max_iter: int):
        self.segments, self.n, self.free_times = segments, n, free_times
        N = segments * n
        self.N = N
        x = ca.SX.sym("x", 6)
        u = ca.SX.sym("u", 2)
        h = ca.SX.sym("h")

        def f(x, u):
            return ca.vertcat(x[2:4], dyn.accel(x[0:2], x[2:4], x[4:6]), u)

        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u)
        k3 = f(x + h / 2 * k2, u)
        k4 = f(x + h * k3, u)
        step = ca.Function("rk4", [x, u, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])

        X = ca.MX.sym("X", 6, N + 1)
        U = ca.MX.sym("U", 2, N)
        P = ca.MX.sym("P", 2, max(segments - 1, 0))
        if free_times:
            T = ca.MX.sym("T", segments)
            duration = ca.MX.sym("duration")
            w = ca.vertcat(ca.vec(X), ca.vec(U), T)
            p = ca.vertcat(ca.vec(P), duration)
        else:
            T = ca.MX.sym("T", segments)
            w = ca.vertcat(ca.vec(X), ca.vec(U))
            p = ca.vertcat(ca.vec(P), T)
        dt = ca.repmat(ca.transpose(T / n), n, 1)  # (n, segments) -> column-major by segment
        dt = ca.reshape(dt, 1, N)
        X_next = step.map(N)(X[:, :-1], U, dt)
        g = [ca.vec(X[:, 1:] - X_next)]
        pen = dyn.pen
        for s in range(1, segments):
            g.append(pen(X[0:2, s * n]) - P[:, s - 1])
        if free_times:
            g.append(ca.sum1(T) - duration)
        cost = 0.5 * ca.sum2(ca.sum1(U**2) * dt)
        nlp = {"x": w, "p": p, "f": cost, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.tol": 1e-10,
            "ipopt.constr_viol_tol": 1e-10,
            "ipopt.max_iter": max_iter,
        }
        if jit:  # about 2x faster per solve; the compiled code is cached on disk
            self.solver = ca.nlpsol("ctc", "ipopt", compiled_library(ca.nlpsol("ctc", "ipopt", nlp, opts)), opts)
        else:
            self.solver = ca.nlpsol("ctc", "ipopt", nlp, {**opts, "expand": True})


class Planner:
    """Plans movements for one arm and criterion, caching each NLP structure.

    Args:
        arm: the arm.
        criterion: "ctc" (minimum commanded torque change, the model's B and K),
            "tc" (minimum torque change, B = K = 0 in the criterion's torque),
            "hand_jerk" or "angle_jerk" (closed form, torques by inverse dynamics).
        intervals: grid intervals of a whole movement; each segment gets
            ``max(MIN_INTERVALS, ceil(intervals / segments))``.
        jit: compile each NLP with the system C compiler (default: when one
            is on PATH, else casadi's SX virtual machine, about 2x slower).
        max_iter: IPOPT's iteration limit; a solve that reaches it fails.
    """

    def __init__(
        self,
        arm: Arm,
        criterion: str = "ctc",
        intervals: int = DEFAULT_INTERVALS,
        jit: bool | None = None,
        max_iter: int = 200,
    ):
        if criterion not in CRITERIA:
            raise InvalidInput(f"unknown criterion {criterion!r}; choose one of {CRITERIA}")
        if not isinstance(intervals, (int, np.integer)) or intervals < 1:
            raise InvalidInput(f"intervals must be a positive integer, got {intervals!r}")
        self.arm = arm
        self.criterion = criterion
        self.intervals = int(intervals)
        self.dyn = Dynamics(arm, viscoelastic=criterion != "tc")
        self.full = Dynamics(arm) if criterion == "tc" else self.dyn
        self._problems: dict[tuple[int, int, bool], _Problem] = {}
        if jit is None:
            jit = shutil.which("gcc") is not None or shutil.which("cc") is not None
            if not jit:
                warnings.warn("no C compiler on PATH: planning without jit, about 2x slower", stacklevel=2)
        self.jit = bool(jit)
        self.max_iter = int(max_iter)

    def intervals_per_segment(self, segments: int) -> int:
        """Grid intervals of each segment of a movement with ``segments`` segments."""
        return max(MIN_INTERVALS, math.ceil(self.intervals / segments))

    def problem(self, segments: int, free_times: bool) -> _Problem:
        n = self.intervals_per_segment(segments)
        key = (segments, n, free_times)
        if key not in self._problems:
            self._problems[key] = _Problem(self.dyn, segments, n, free_times, self.jit, self.max_iter)
        return self._problems[key]

    # -- input checks ---------------------------------------------------
    def _check(self, points, times, duration, free_times):
        points = _numbers(points, "points")
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
            raise InvalidInput(f"points must have shape (m, 2) with m >= 2, got {points.shape}")
        self.arm.check_reachable(points)
        m = len(points)
        numeric = (int, float, np.integer, np.floating)
        if duration is not None and (isinstance(duration, bool) or not isinstance(duration, numeric)):
            raise InvalidInput(f"duration must be a number of seconds, got {_short(duration)}")
        if times is not None:
            times = _numbers(times, "times")
            if times.shape != (m,):
                raise InvalidInput(f"times must have shape ({m},) to match points, got {times.shape}")
            if not np.isfinite(times).all():
                raise InvalidInput(f"times must be finite, got {times.tolist()}")
            if times[0] != 0.0:
                raise InvalidInput(f"times must start at 0, got {times[0]}")
            steps = np.diff(times)
            if np.any(steps <= 0):
                i = int(np.flatnonzero(steps <= 0)[0])
                raise InvalidInput(
                    f"pass times must be strictly increasing: times[{i}]={times[i]} >= times[{i + 1}]={times[i + 1]}"
                )
            if duration is not None and not math.isclose(duration, times[-1]):
                raise InvalidInput(f"duration {duration} disagrees with times[-1]={times[-1]}")
        else:
            if duration is None:
                raise InvalidInput("give times=, or duration= for equally spaced pass times")
            if not (math.isfinite(duration) and duration > 0):
                raise InvalidInput(f"duration must be a positive finite number of seconds, got {duration!r}")
            times = np.linspace(0.0, float(duration), m)
        self._check_grid(times, duration)
        return points, times

    def _check_grid(self, times: np.ndarray, duration) -> None:
        """Raise InvalidInput, naming the shortest allowed time, for movements too short for the time grids."""
        steps = np.diff(times)
        if self.criterion in OPTIMAL_CONTROL:
            segments = len(steps)
            n = self.intervals_per_segment(segments)
            least = n * MIN_INTERVAL_S
            short = steps < least * (1 - 1e-9)  # the named shortest itself is allowed
            if duration is not None and short.any():
                raise InvalidInput(f"duration {duration:.3g} s is too short for the planner's grid: {segments} "
                                   f"segments of {n} intervals need at least {segments * least:.3g} s "
                                   f"(MIN_INTERVAL_S = {MIN_INTERVAL_S} s per interval)")
            if short.any():
                i = int(np.flatnonzero(short)[0])
                raise InvalidInput(f"segment {i} (times[{i}]={times[i]:.6g} to times[{i + 1}]={times[i + 1]:.6g}) "
                                   f"lasts {steps[i]:.3g} s, too short for the planner's grid: with {n} intervals "
                                   f"it must last at least {least:.3g} s (MIN_INTERVAL_S = {MIN_INTERVAL_S} s "
                                   "per interval)")
        shortest = MIN_STEPS * self.arm.timestep
        if times[-1] < shortest * (1 - 1e-9):
            raise InvalidInput(f"a movement of {times[-1]:.3g} s is too short: it must span at least {MIN_STEPS} "
                               f"simulation steps of {self.arm.timestep} s, {shortest:.3g} s")

    # -- solving ----------------------------------------------------------
    def plan(self, points, times=None, duration=None, free_times: bool = False) -> Plan:
        """Plan through ``points`` (m, 2) [m]; see :func:`viapoint.plan`."""
        points, times = self._check(points, times, duration, free_times)
        if self.criterion not in OPTIMAL_CONTROL:
            if free_times:
                raise InvalidInput(f"free_times is available for {OPTIMAL_CONTROL}, not for {self.criterion!r}")
            return kinematic_plan(self.arm, points, times, self.criterion, self.dyn)
        q_pts = self.arm.inverse_kinematics(points)
        fixed = self._solve(points, q_pts, np.diff(times), free=False)
        if not free_times or len(points) == 2:
            return fixed
        try:
            free = self._solve(points, q_pts, np.diff(times), free=True, warm=fixed)
        except PlanningError as exc:
            return dataclasses.replace(
                fixed, solver=dataclasses.replace(fixed.solver, status=f"kept fixed times; free search: {exc.status}")
            )
        total = SolverInfo(free.solver.status, fixed.solver.iterations + free.solver.iterations,
                           fixed.solver.seconds + free.solver.seconds)
        # The free-time problem is nonconvex: never return worse than its start.
        if free.cost > fixed.cost:
            return dataclasses.replace(fixed, solver=dataclasses.replace(total, status="kept fixed times; free search ended worse"))
        return dataclasses.replace(free, solver=total)

    def _guess(self, q_pts, seg_T, prob: _Problem):
        node_t = np.concatenate([[0.0], np.cumsum(np.repeat(seg_T / prob.n, prob.n))])
        knots = np.concatenate([[0.0], np.cumsum(seg_T)])
        spline = CubicSpline(knots, q_pts, bc_type="clamped")
        q, qd, qdd = spline(node_t), spline(node_t, 1), spline(node_t, 2)
        tau = self.dyn.torque_np(q, qd, qdd)
        u = np.diff(tau, axis=0) / np.diff(node_t)[:, None]
        return q, qd, tau, u

    def _solve(self, points, q_pts, seg_T, free: bool, warm: Plan | None = None) -> Plan:
        segments = len(points) - 1
        prob = self.problem(segments, free)
        N, n = prob.N, prob.n
        if warm is not None:
            X0 = np.hstack([warm.q, warm.qd, self._state_tau(warm)]).T
            U0 = (np.diff(self._state_tau(warm), axis=0) / np.diff(warm.t)[:, None]).T
        else:
            q, qd, tau, u = self._guess(q_pts, seg_T, prob)
            X0, U0 = np.hstack([q, qd, tau]).T, u.T
        lbX = np.full((6, N + 1), -np.inf)
        ubX = np.full((6, N + 1), np.inf)
        for col, qb in ((0, q_pts[0]), (N, q_pts[-1])):
            rest_tau = -np.asarray(self.dyn.passive(qb, np.zeros(2))).ravel()
            lbX[:, col] = ubX[:, col] = np.concatenate([qb, np.zeros(2), rest_tau])
        w0 = [X0.ravel(order="F"), U0.ravel(order="F")]
        lbw = [lbX.ravel(order="F"), np.full(2 * N, -np.inf)]
        ubw = [ubX.ravel(order="F"), np.full(2 * N, np.inf)]
        via = points[1:-1].T.ravel(order="F")
        total = float(seg_T.sum())
        if free:
            w0.append(seg_T)
            lbw.append(np.full(segments, MIN_SEGMENT_FRACTION * total / segments))
            ubw.append(np.full(segments, np.inf))
            p = np.concatenate([via, [total]])
        else:
            p = np.concatenate([via, seg_T])
        start = time.perf_counter()
        sol = prob.solver(
            x0=np.concatenate(w0), p=p, lbx=np.concatenate(lbw), ubx=np.concatenate(ubw), lbg=0.0, ubg=0.0
        )
        seconds = time.perf_counter() - start
        stats = prob.solver.stats()
        info = SolverInfo(str(stats["return_status"]), int(stats["iter_count"]), seconds)
        if not stats["success"]:
            raise PlanningError(
                f"{self.criterion} planning through {len(points)} points over {total:.3f} s failed: {info.status} "
                f"after {info.iterations} iterations",
                status=info.status,
            )
        w = np.asarray(sol["x"]).ravel()
        X = w[: 6 * (N + 1)].reshape(6, N + 1, order="F").T
        if free:
            seg_T = w[-segments:]
        plan = self._make_plan(X, seg_T, n, points, float(sol["f"]), info)
        check_solution(plan, f"{self.criterion} planning through {len(points)} points over {total:.3g} s")
        return plan

    def _state_tau(self, plan: Plan) -> np.ndarray:
        """The solver's torque state: commanded torque less what the criterion's model leaves out."""
        if self.dyn is self.full:
            return plan.tau
        return plan.tau + self.full.passive_np(plan.q, plan.qd)

    def _make_plan(self, X, seg_T, n, points, cost, info) -> Plan:
        t = np.concatenate([[0.0], np.cumsum(np.repeat(seg_T / n, n))])
        q, qd, tau_state = X[:, 0:2], X[:, 2:4], X[:, 4:6]
        qdd = self.dyn.accel_np(q, qd, tau_state)
        tau = tau_state if self.dyn is self.full else tau_state - self.full.passive_np(q, qd)
        nodes = np.arange(len(points)) * n
        return Plan(
            t=t,
            q=q,
            qd=qd,
            qdd=qdd,
            tau=tau,
            pen=self.arm.forward_kinematics(q),
            points=points,
            pass_times=t[nodes],
            pass_nodes=nodes,
            cost=cost,
            criterion=self.criterion,
            solver=info,
        )


def check_solution(plan: Plan, what: str) -> None:
    """Raise PlanningError for a plan IPOPT solved only to its acceptable level with torques beyond
    ``MAX_JOINT_TORQUE``: such a plan is a numerical artefact, not a movement."""
    peak = float(np.abs(plan.tau).max())
    if plan.solver.status == ACCEPTABLE and not peak <= MAX_JOINT_TORQUE:
        raise PlanningError(f"{what} reached only IPOPT's acceptable level, with joint torques up to {peak:.3g} N m, "
                            f"beyond the physiological bound of {MAX_JOINT_TORQUE:g} N m", status=ACCEPTABLE)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _numbers(value, name: str) -> np.ndarray:
    """``value`` as a float array; raises InvalidInput naming it unless it is a rectangular array of real numbers."""
    try:
        raw = np.asarray(value)
    except ValueError:
        raise InvalidInput(f"{name} must be a rectangular array of numbers, got the ragged {_short(value)}") from None
    if raw.dtype.kind not in "iuf":
        raise InvalidInput(f"{name} must hold real numbers, got {raw.dtype} values: {_short(value)}")
    return raw.astype(float)


def plan(arm: Arm, points, times=None, duration=None, free_times: bool = False, criterion: str = "ctc") -> Plan:
    """Plan one movement of the pen through ``points``.

    A convenience that builds a :class:`Planner` for this call; to plan many
    movements, hold a :class:`Planner` and call its ``plan``, which builds each
    problem structure once.

    Args:
        arm: from :func:`viapoint.load_arm`.
        points: (m, 2) pen positions [m]: start, via-points, end.
        times: (m,) pass times [s] starting at 0, strictly increasing.
        duration: total time [s]; with ``times=None`` the points are equally
            spaced in time (and, with ``free_times``, that is the first guess).
        free_times: optimize the pass times too (each segment keeps at least
            ``MIN_SEGMENT_FRACTION`` of an equal share).
        criterion: "ctc" (default), "tc", "hand_jerk" or "angle_jerk".

    Raises:
        InvalidInput, Unreachable: before solving, naming the bad value.
        PlanningError: the solver did not converge (``.status`` holds why).
    """
    return Planner(arm, criterion).plan(points, times=times, duration=duration, free_times=free_times)
