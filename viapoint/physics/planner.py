"""Trajectory generation through via-points by minimum commanded torque change.

One optimal-control problem per (criterion, number of segments, intervals per
segment, free times): state ``x = (q, qd, tau)`` plus, by default, the torque
rate ``u = d tau / dt``; RK4 multiple shooting; cost ``1/2 integral |u|^2 dt``
(eq. 4), integrated exactly for the control's parametrization. Via-points sit
on segment boundaries of the grid. Each structure is built once and cached on
a :class:`Planner`; a call only changes its parameters (points, segment
durations) and bounds.

Two parametrizations of the torque rate (``PlannerSettings.control``):

* ``"linear"`` (default): ``u`` is continuous and piecewise linear (a state,
  its slope the control), so the torque is piecewise quadratic. The cost
  error on a grid of ``n`` intervals falls like ``n^-4``: 8 intervals per
  segment are within 0.05% of a 4x finer grid on random tasks.
* ``"constant"`` (the baseline): ``u`` is piecewise constant (the control),
  the torque piecewise linear; the cost error falls like ``n^-2`` (7.8% at
  8 intervals per segment, 0.8% at 24).

Two solvers (``PlannerSettings.solver``). With fixed pass times the problem
has equality constraints only (dynamics, via-points, the rest states at both
ends), so its optimum solves the KKT equations ``grad L = 0, g = 0``:

* ``"newton"`` (default): Newton's method on those equations with the exact
  Hessian of the Lagrangian, from the spline guess and zero multipliers
  (casadi's QR factorization of the sparse KKT matrix). A problem it does
  not solve within ``NEWTON_MAX_ITER`` iterations goes to IPOPT, and free
  pass times (bounded below) always do.
* ``"ipopt"`` (the baseline): IPOPT/MUMPS for every problem.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import math
import shutil
import threading
import time
import warnings
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from viapoint.errors import InvalidInput, PlanningError
from viapoint.interp import clamped_cubic
from viapoint.limits import check_at_most
from viapoint.physics.arm import Arm
from viapoint.physics.dynamics import Dynamics
from viapoint.physics.jerk import kinematic_plan
from viapoint.physics.kkt import KKTSystem, interval_function, rk4_step, via_function
from viapoint.physics.nlp_cache import Compilation, indexed_library
from viapoint.physics.plans import Plan, SolverInfo

CRITERIA = ("ctc", "tc", "hand_jerk", "angle_jerk")
#: The unit of each criterion's cost, 1/2 the integral of its squared rate (torque change, hand or joint jerk).
COST_UNITS = {"ctc": "N^2 m^2 / s", "tc": "N^2 m^2 / s", "hand_jerk": "m^2 / s^5", "angle_jerk": "rad^2 / s^5"}
#: Criteria solved as an optimal-control problem (the others are closed-form, see viapoint.physics.jerk).
OPTIMAL_CONTROL = ("ctc", "tc")
#: Grid intervals of a whole movement in the baseline's fixed-count grid.
DEFAULT_INTERVALS = 100
#: Fewest intervals per segment (the default grid and the baseline's fixed-count grid).
MIN_INTERVALS = 8
#: With free times a segment keeps at least this fraction of an equal share.
MIN_SEGMENT_FRACTION = 0.2
#: Shortest time per grid interval [s]. Measured: at 1e-5 s (a 1 ms point-to-point movement)
#: IPOPT stops at its acceptable level with torques of 4e5 N m; 1e-4 s keeps a 5x margin over
#: 2e-5 s, where solves still succeed, and admits the learner's shortest primitive (one 20 ms
#: teaching step on 8 intervals, 2.5e-3 s per interval).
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
CONTROLS = ("linear", "constant")
SOLVERS = ("newton", "ipopt")
#: Newton's iterations before a fixed-time problem goes to IPOPT (it takes 2-4 on handwriting).
NEWTON_MAX_ITER = 12
#: Newton stops when every KKT residual (stationarity, then the constraints in rad, rad/s, N m,
#: N m/s and m) is below this times the largest entry of the iterate (at least 1): rounding
#: grows with it (a 20 ms stroke has multipliers of 1e8 and residuals that stall near 1e-8).
#: On a learn run's primitives the second step leaves residuals of 7e-10 (median; at most
#: 9e-8), so 1e-8 ends most plans one factorization earlier than 1e-12 would (2.97 -> 2.13
#: iterations); the pen then moves by at most 11 nm and the cost by 3.6e-8 of itself
#: (scripts/bench.py), and the learner chooses the same trials.
NEWTON_TOL = 1e-8
#: The status of a plan Newton's method solved.
NEWTON_CONVERGED = "Newton_Converged"
#: Statuses of a solved plan, one per solver.
SOLVED = (NEWTON_CONVERGED, "Solve_Succeeded")
#: With free times the grid is sized for segments this many times longer than the longest given
#: one (sized for the longest possible segment, 10 via-points over 2.6 s took 480 intervals and 4.5x
#: the time; tests/test_grid.py checks the accuracy of free-time plans).
FREE_GROWTH = 2.0


@dataclasses.dataclass(frozen=True)
class PlannerSettings:
    """How a movement is discretized and solved.

    Attributes:
        control: "linear" (torque rate continuous, piecewise linear) or
            "constant" (torque rate piecewise constant); see the module docstring.
        interval_s: longest grid interval [s]; a segment of T seconds gets
            ``ceil(T / interval_s)`` intervals (at least ``min_intervals``),
            rounded up to the next of 8, 12, 16, 24, 32, ... so that few
            structures are compiled. None: ``intervals`` per movement.
        intervals: intervals of a whole movement when ``interval_s`` is None
            (each segment gets ``max(min_intervals, ceil(intervals / segments))``).
        min_intervals: fewest intervals per segment.
        substeps: RK4 steps per grid interval.
        tol: IPOPT's ``tol`` and ``constr_viol_tol``. Measured on 200 primitives
            of a learning run: 1e-6 against 1e-10 moves the cost by at most
            1e-8 (relative) and the pen by 5e-9 m, and saves 20% of the iterations.
        mumps_scaling: let MUMPS scale and permute the KKT matrix (IPOPT's
            default). Off, small KKT systems factorize faster.
        multiplier_estimate: start from IPOPT's least-squares estimate of the
            constraint multipliers (its default). Off, they start at zero, which
            saves a linear solve per plan: 7-14% of a solve, the same iterations
            and costs to 1e-15 (measured by scripts/bench.py).
        refine: multiply every segment's interval count (1; 4 gives the
            4x finer reference grid of the accuracy checks).
        solver: "newton" (Newton's method on the KKT equations of fixed-time
            problems, IPOPT for free times and as the fallback) or "ipopt"
            (every problem); see the module docstring.
        newton_tol: Newton's stopping tolerance, relative (see ``NEWTON_TOL``).
    """

    control: str = "linear"
    interval_s: float | None = 0.05
    intervals: int = DEFAULT_INTERVALS
    min_intervals: int = MIN_INTERVALS
    substeps: int = 1
    tol: float = 1e-6
    mumps_scaling: bool = False
    multiplier_estimate: bool = False
    refine: int = 1
    solver: str = "newton"
    newton_tol: float = NEWTON_TOL

    def __post_init__(self):
        if self.control not in CONTROLS:
            raise InvalidInput(f"control must be one of {CONTROLS}, got {self.control!r}")
        if self.solver not in SOLVERS:
            raise InvalidInput(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.interval_s is not None and not (
            isinstance(self.interval_s, (int, float)) and math.isfinite(self.interval_s) and self.interval_s > 0
        ):
            raise InvalidInput(f"interval_s must be a positive number of seconds or None, got {self.interval_s!r}")
        for name in ("intervals", "min_intervals", "substeps", "refine"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InvalidInput(f"{name} must be a positive integer, got {v!r}")
        for name in ("tol", "newton_tol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInput(f"{name} must be a positive number, got {v!r}")

    def segment_intervals(self, segments: int, longest_s: float) -> int:
        """Intervals per segment for ``segments`` segments, the longest ``longest_s`` seconds."""
        if self.interval_s is None:
            n = max(self.min_intervals, math.ceil(self.intervals / segments))
        else:
            n = _size_at_least(max(self.min_intervals, math.ceil(longest_s / self.interval_s - 1e-9)))
        return n * self.refine

    def finer(self, factor: int) -> PlannerSettings:
        """The same settings on a grid ``factor`` times finer in every segment."""
        return dataclasses.replace(self, refine=self.refine * factor)


def _size_at_least(n: int) -> int:
    """The smallest of 1, 2, 3, 4, 6, 8, 12, 16, 24, 32, ... (2^k and 3 * 2^k) that is >= n."""
    size = 1
    while True:
        for candidate in (size, 3 * size // 2):
            if candidate >= n:
                return candidate
        size *= 2


#: Today's default before the speed work: 100 intervals per movement, piecewise-constant
#: torque rate, IPOPT with tolerance 1e-10 and MUMPS scaling; kept to measure against.
BASELINE = PlannerSettings(
    control="constant",
    interval_s=None,
    intervals=DEFAULT_INTERVALS,
    min_intervals=MIN_INTERVALS,
    substeps=1,
    tol=1e-10,
    mumps_scaling=True,
    multiplier_estimate=True,
    solver="ipopt",
)
#: The default: piecewise-linear torque rate, intervals of at most 50 ms and at least 8 per
#: segment, one RK4 step per interval, Newton's method on fixed-time problems, IPOPT (tolerance
#: 1e-6, no MUMPS scaling, zero initial multipliers) on free times (measured by
#: scripts/bench.py against BASELINE; accuracy checked by tests/test_grid.py).
DEFAULT = PlannerSettings()


class _CompiledCode:
    """Code that runs on casadi's virtual machine until its compiled library (``_compilation``) is ready."""

    _compilation: Compilation | None = None
    #: Structures queued for compiling count their solves (set when queued).
    solves: int

    @property
    def what(self) -> str:
        return "code"

    def _load(self, library: str | None) -> None:
        raise NotImplementedError

    def _load_or_compile(self, key: str, code) -> None:
        """Load the library indexed under ``key``; else build for the virtual machine and queue ``code()``
        (what :class:`Compilation` generates C from) for compiling."""
        library = indexed_library(key)
        self._load(library)
        if library is None:
            self._compilation = Compilation(code(), key)
            self.solves = 0
            _QUEUE.append(self)

    def swap_in(self) -> bool:
        """Use the compiled library once it exists; True while it is still pending."""
        if self._compilation is None:
            return False
        library = self._compilation.library()
        if library is None:
            if self._compilation.failed:
                warnings.warn(f"compiling {self.what} failed; planning without jit", stacklevel=3)
                self._compilation = None
                return False
            return True
        self._load(library)
        self._compilation = None
        return False


class _Problem(_CompiledCode):
    """One NLP structure: ``segments`` segments of ``n`` intervals each.

    With ``newton`` it is solved by Newton's method on its KKT equations (``system``),
    ``solver`` (IPOPT, built on first use) being the fallback; else by ``solver``.
    """

    def __init__(
        self,
        dyn: Dynamics,
        segments: int,
        n: int,
        free_times: bool,
        settings: PlannerSettings,
        jit: bool,
        max_iter: int,
    ):
        self.segments, self.n, self.free_times = segments, n, free_times
        self.linear = settings.control == "linear"
        self.nx = 8 if self.linear else 6
        self.N = segments * n
        self.newton = settings.solver == "newton" and not free_times
        self._dyn, self._settings = dyn, settings
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.tol": settings.tol,
            "ipopt.constr_viol_tol": settings.tol,
            "ipopt.max_iter": max_iter,
        }
        if not settings.mumps_scaling:
            opts.update({"ipopt.mumps_scaling": 0, "ipopt.mumps_permuting_scaling": 0})
        if not settings.multiplier_estimate:
            opts["ipopt.constr_mult_init_max"] = 0.0
        self._opts, self._compilation = opts, None
        self._solver: ca.Function | None = None
        if self.newton:  # no code of its own: the planner's _NewtonFunctions, mapped over its grid
            # (q, qd, tau) at both ends are fixed by the rest states.
            fixed = np.concatenate([np.arange(6), self.N * self.nx + np.arange(6)])
            self.system = KKTSystem(segments, n, self.nx, fixed)
            return
        if not jit:
            self._load(None)
            return
        # Compiled, about 2x faster per solve. The code is cached on disk, and an index keyed by
        # what it is generated from lets later processes load it without generating it. A new
        # structure is solved by casadi's virtual machine (bit for bit the same results) while
        # it compiles in the background.
        self._load_or_compile(_structure_key(dyn, settings, "ipopt", segments, n, free_times), lambda: self._solver)

    def _load(self, library: str | None) -> None:
        """IPOPT on the compiled ``library``, or on casadi's virtual machine (None)."""
        if library:  # casadi's stub types the library path and the NLP dict as separate overloads
            self._solver = ca.nlpsol("ctc", "ipopt", library, self._opts)
        else:
            self._solver = ca.nlpsol("ctc", "ipopt", self._nlp(self._dyn, self._settings), self._opts)

    @property
    def solver(self):
        """IPOPT on this structure (for a Newton structure the fallback, on the virtual machine)."""
        if self._solver is None:
            self._load(None)
        return self._solver

    @property
    def what(self) -> str:
        return f"the NLP of {self.segments} segments"

    def _nlp(self, dyn: Dynamics, settings: PlannerSettings) -> dict:
        segments, n, N, nx, free_times = self.segments, self.n, self.N, self.nx, self.free_times
        step = rk4_step(dyn, self.linear, settings.substeps)

        X = ca.MX.sym("X", nx, N + 1)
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
        if self.linear:  # exact integral of |r0 + u t|^2 over each interval
            r0 = X[6:8, :-1]
            cost = 0.5 * ca.sum2((ca.sum1(r0**2) + dt * ca.sum1(r0 * U) + dt**2 / 3 * ca.sum1(U**2)) * dt)
        else:
            cost = 0.5 * ca.sum2(ca.sum1(U**2) * dt)
        return {"x": w, "p": p, "f": cost, "g": ca.vertcat(*g)}


class _NewtonFunctions(_CompiledCode):
    """The interval and via-point functions of Newton's method for one arm, criterion and control
    parametrization (every grid size shares them), compiled like an NLP structure."""

    @property
    def what(self) -> str:
        return "Newton's functions"

    def __init__(self, dyn: Dynamics, settings: PlannerSettings, jit: bool):
        self.linear = settings.control == "linear"
        self._dyn, self._substeps = dyn, settings.substeps
        self._compilation = None
        self._mapped: dict[tuple[int, int], tuple[ca.Function, ca.Function | None]] = {}
        if not jit:
            self._load(None)
            return
        self._load_or_compile(_structure_key(dyn, settings, "newton"), lambda: self)

    def _load(self, library: str | None) -> None:
        if library is None:
            self.interval = interval_function(self._dyn, self.linear, self._substeps)
            self.via = via_function(self._dyn)
        else:
            self.interval, self.via = ca.external("interval", library), ca.external("via", library)
        self._mapped = {}

    def mapped(self, intervals: int, vias: int) -> tuple[ca.Function, ca.Function | None]:
        """The interval function mapped over ``intervals``, the via function over ``vias`` (or None)."""
        key = (intervals, vias)
        if key not in self._mapped:
            self._mapped[key] = (self.interval.map(intervals), self.via.map(vias) if vias else None)
        return self._mapped[key]

    def generate_dependencies(self, name: str) -> None:
        """Write both functions' C code to ``name`` (what :class:`Compilation` compiles)."""
        code = ca.CodeGenerator(name)
        code.add(self.interval)  # the virtual machine's functions: only those are compiled
        code.add(self.via)
        code.generate()


#: Code of this process waiting for its compiled library (IPOPT structures and Newton's
#: functions), oldest first.
_QUEUE: list[_CompiledCode] = []


#: Solves of a new structure before it is compiled: structures a run needs only once or twice
#: (half of the 13-18 IPOPT structures a default run needed before Newton's method) cost less on the
#: virtual machine than their compile.
COMPILE_AFTER = 3


def _pending(p: _CompiledCode) -> Compilation:
    """A queued structure's compilation: swap_in keeps a structure queued only while it has one."""
    assert p._compilation is not None, f"{p.what} is queued without a compilation"
    return p._compilation


def _advance_compilations() -> None:
    """Swap in finished libraries; keep one compiling child running per process."""
    _QUEUE[:] = [p for p in _QUEUE if p.swap_in()]
    if any(_pending(p).running() for p in _QUEUE):
        return
    for p in sorted(_QUEUE, key=lambda p: -p.solves):  # the most used first
        compilation = _pending(p)
        if p.solves >= COMPILE_AFTER and compilation._pid is None:
            compilation.start()
            if compilation.running():
                return


def finish_compiling() -> None:
    """Compile every structure this process built and use the libraries (benchmarks call it)."""
    for p in _QUEUE:
        p.solves = max(p.solves, COMPILE_AFTER)
    while _QUEUE:
        _advance_compilations()
        for p in _QUEUE:
            if p._compilation is not None:
                p._compilation.wait()
        _advance_compilations()


@functools.cache
def _code_digest() -> str:
    """Digest of the sources and library version the NLP code is generated from."""
    h = hashlib.sha256(ca.__version__.encode())  # type: ignore[attr-defined]  # casadi's stub omits __version__
    for module in ("planner", "kkt", "dynamics", "arm"):
        h.update((Path(__file__).parent / f"{module}.py").read_bytes())
    return h.hexdigest()


def _structure_key(dyn: Dynamics, settings: PlannerSettings, *code) -> str:
    """Digest of everything generated code depends on: the arm, the criterion's dynamics, the control
    parametrization and ``code`` (("ipopt", segments, n, free_times) or ("newton",))."""
    arm = dyn.arm
    h = hashlib.sha256(_code_digest().encode())
    for a in (arm.lengths, arm.masses, arm.com, arm.inertia, arm.armature, arm.damping, arm.stiffness, arm.q_rest):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    h.update(repr((dyn.viscoelastic, settings.control, settings.substeps, *code)).encode())
    return h.hexdigest()[:32]


class Planner:
    """Plans movements for one arm and criterion, caching each NLP structure.

    Args:
        arm: the arm.
        criterion: "ctc" (minimum commanded torque change, the model's B and K),
            "tc" (minimum torque change, B = K = 0 in the criterion's torque),
            "hand_jerk" or "angle_jerk" (closed form, torques by inverse dynamics).
        intervals: a fixed count of grid intervals per movement instead of the
            settings' grid (each segment gets ``max(min_intervals, ceil(intervals / segments))``).
        jit: compile each NLP with the system C compiler (default: when one
            is on PATH, else casadi's SX virtual machine, about 2x slower).
        max_iter: IPOPT's iteration limit; a solve that reaches it fails.
            (Newton's is ``NEWTON_MAX_ITER``, after which IPOPT takes over.)
        settings: grid, control parametrization and solver options
            (:data:`DEFAULT`; :data:`BASELINE` is the earlier configuration).

    A planner solves in work arrays of its own: use one per thread.
    """

    def __init__(
        self,
        arm: Arm,
        criterion: str = "ctc",
        intervals: int | None = None,
        jit: bool | None = None,
        max_iter: int = 200,
        settings: PlannerSettings = DEFAULT,
    ):
        _check_choices(criterion, settings)
        if intervals is not None:
            if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 1:
                raise InvalidInput(f"intervals must be a positive integer, got {intervals!r}")
            settings = dataclasses.replace(settings, interval_s=None, intervals=int(intervals))
        self.arm = arm
        self.criterion = criterion
        self.settings = settings
        self.dyn = Dynamics(arm, viscoelastic=criterion != "tc")
        self.full = Dynamics(arm) if criterion == "tc" else self.dyn
        self._problems: dict[tuple[int, int, bool], _Problem] = {}
        if jit is None:
            jit = shutil.which("gcc") is not None or shutil.which("cc") is not None
            if not jit:
                warnings.warn("no C compiler on PATH: planning without jit, about 2x slower", stacklevel=2)
        self.jit = bool(jit)
        self.max_iter = int(max_iter)
        #: Fixed-time problems Newton's method left to IPOPT (in this process; worker processes keep their own).
        self.newton_fallbacks = 0
        self._newton_functions: _NewtonFunctions | None = None

    def _newton(self) -> _NewtonFunctions:
        """Newton's interval and via-point functions, built (or loaded) on first use."""
        if self._newton_functions is None:
            self._newton_functions = _NewtonFunctions(self.dyn, self.settings, self.jit)
        return self._newton_functions

    @property
    def intervals(self) -> int | None:
        """The fixed interval count per movement, or None when the grid follows the durations."""
        return self.settings.intervals if self.settings.interval_s is None else None

    def segment_intervals(self, seg_T: np.ndarray, free_times: bool) -> int:
        """Intervals per segment for segments of ``seg_T`` seconds.

        With free times a segment may grow (up to the whole duration less the
        other segments' minimum shares); the grid is sized for segments of
        up to ``FREE_GROWTH`` times the longest given one.
        """
        segments = len(seg_T)
        longest = float(np.max(seg_T))
        if free_times and segments > 1:
            total = float(np.sum(seg_T))
            longest = min(FREE_GROWTH * longest, total - (segments - 1) * MIN_SEGMENT_FRACTION * total / segments)
        return self.settings.segment_intervals(segments, longest)

    def problem(self, segments: int, n: int, free_times: bool) -> _Problem:
        """The NLP of ``segments`` segments of ``n`` intervals each, built on first use."""
        key = (segments, n, free_times)
        if key not in self._problems:
            self._problems[key] = _Problem(self.dyn, segments, n, free_times, self.settings, self.jit, self.max_iter)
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
        check_at_most(float(times[-1]), "MAX_DURATION_S", "movement duration [s]")  # before any grid is sized on it
        self._check_grid(times, duration)
        return points, times

    def _check_grid(self, times: np.ndarray, duration) -> None:
        """Raise InvalidInput, naming the shortest allowed time, for movements too short for the time grids."""
        steps = np.diff(times)
        if self.criterion in OPTIMAL_CONTROL:
            segments = len(steps)
            n = self.segment_intervals(steps, free_times=False)
            least = n * MIN_INTERVAL_S
            short = steps < least * (1 - 1e-9)  # the named shortest itself is allowed
            if duration is not None and short.any():
                raise InvalidInput(
                    f"duration {duration:.3g} s is too short for the planner's grid: {segments} "
                    f"segments of {n} intervals need at least {segments * least:.3g} s "
                    f"(MIN_INTERVAL_S = {MIN_INTERVAL_S} s per interval)"
                )
            if short.any():
                i = int(np.flatnonzero(short)[0])
                raise InvalidInput(
                    f"segment {i} (times[{i}]={times[i]:.6g} to times[{i + 1}]={times[i + 1]:.6g}) "
                    f"lasts {steps[i]:.3g} s, too short for the planner's grid: with {n} intervals "
                    f"it must last at least {least:.3g} s (MIN_INTERVAL_S = {MIN_INTERVAL_S} s "
                    "per interval)"
                )
        shortest = MIN_STEPS * self.arm.timestep
        if times[-1] < shortest * (1 - 1e-9):
            raise InvalidInput(
                f"a movement of {times[-1]:.3g} s is too short: it must span at least {MIN_STEPS} "
                f"simulation steps of {self.arm.timestep} s, {shortest:.3g} s"
            )

    # -- solving ----------------------------------------------------------
    def plan(self, points, times=None, duration=None, free_times: bool = False) -> Plan:
        """Plan through ``points`` (m, 2) [m]; see :func:`viapoint.plan`."""
        points, times = self._check(points, times, duration, free_times)
        if self.criterion not in OPTIMAL_CONTROL:
            if free_times:
                raise InvalidInput(f"free_times is available for {OPTIMAL_CONTROL}, not for {self.criterion!r}")
            return kinematic_plan(self.arm, points, times, self.criterion, self.dyn)
        q_pts = self.arm.inverse_kinematics(points)
        seg_T = np.diff(times)
        free_times = free_times and len(points) > 2
        n = self.segment_intervals(seg_T, free_times)
        fixed, w_fixed = self._solve(points, q_pts, seg_T, n, free=False)
        if not free_times:
            return fixed
        try:
            free, _ = self._solve(points, q_pts, seg_T, n, free=True, warm=w_fixed)
        except PlanningError as exc:
            return dataclasses.replace(
                fixed, solver=dataclasses.replace(fixed.solver, status=f"kept fixed times; free search: {exc.status}")
            )
        total = SolverInfo(
            free.solver.status,
            fixed.solver.iterations + free.solver.iterations,
            fixed.solver.seconds + free.solver.seconds,
        )
        # The free-time problem is nonconvex: never return worse than its start.
        if free.cost > fixed.cost:
            worse = dataclasses.replace(total, status="kept fixed times; free search ended worse")
            return dataclasses.replace(fixed, solver=worse)
        return dataclasses.replace(free, solver=total)

    def plan_fixed(self, points, times, warm: np.ndarray | None = None) -> tuple[Plan, np.ndarray]:
        """Plan through ``points`` at fixed ``times`` (an optimal-control criterion only) on the grid
        :meth:`plan` uses, and also return the solver's variables, from which another solve of the
        same grid (:meth:`segment_intervals`) can start as ``warm``: (plan, variables).

        :meth:`plan` never warm-starts (a cached plan must equal a recomputed one bit for bit); this
        is for measuring what a warm start would save.
        """
        if self.criterion not in OPTIMAL_CONTROL:
            raise InvalidInput(f"plan_fixed is available for {OPTIMAL_CONTROL}, not for {self.criterion!r}")
        points, times = self._check(points, times, None, False)
        seg_T = np.diff(times)
        return self._solve(
            points,
            self.arm.inverse_kinematics(points),
            seg_T,
            self.segment_intervals(seg_T, False),
            free=False,
            warm=warm,
        )

    def _guess(self, q_pts, seg_T, prob: _Problem) -> tuple[np.ndarray, np.ndarray]:
        """Initial states and controls (X, U) from a clamped cubic spline through the via-points in joint space."""
        node_t = np.concatenate([[0.0], np.cumsum(np.repeat(seg_T / prob.n, prob.n))])
        knots = np.concatenate([[0.0], np.cumsum(seg_T)])
        q, qd, qdd = clamped_cubic(knots, q_pts, node_t)
        tau = self.dyn.torque_np(q, qd, qdd)
        h = np.diff(node_t)[:, None]
        if prob.linear:
            rate = np.gradient(tau, node_t, axis=0)
            return np.hstack([q, qd, tau, rate]).T, (np.diff(rate, axis=0) / h).T
        return np.hstack([q, qd, tau]).T, (np.diff(tau, axis=0) / h).T

    def _solve(self, points, q_pts, seg_T, n: int, free: bool, warm: np.ndarray | None = None):
        """Solve one structure; returns the plan and the solver's variables (to warm-start from)."""
        segments = len(points) - 1
        prob = self.problem(segments, n, free)
        compiling = self._newton() if prob.newton else prob  # built first, so this solve counts
        if _QUEUE:
            if compiling._compilation is not None:
                compiling.solves += 1
            _advance_compilations()
        N, nx = prob.N, prob.nx
        if warm is not None:
            w0_parts = [warm[: nx * (N + 1) + 2 * N]]
        else:
            X0, U0 = self._guess(q_pts, seg_T, prob)
            w0_parts = [X0.ravel(order="F"), U0.ravel(order="F")]
        lbX = np.full((nx, N + 1), -np.inf)
        ubX = np.full((nx, N + 1), np.inf)
        for col, qb in ((0, q_pts[0]), (N, q_pts[-1])):
            rest_tau = self._rest_torque(qb)
            lbX[:6, col] = ubX[:6, col] = np.concatenate([qb, np.zeros(2), rest_tau])
        lbw_parts = [lbX.ravel(order="F"), np.full(2 * N, -np.inf)]
        ubw_parts = [ubX.ravel(order="F"), np.full(2 * N, np.inf)]
        via = points[1:-1].T.ravel(order="F")
        total = float(seg_T.sum())
        if free:
            w0_parts.append(seg_T)
            lbw_parts.append(np.full(segments, MIN_SEGMENT_FRACTION * total / segments))
            ubw_parts.append(np.full(segments, np.inf))
            p = np.concatenate([via, [total]])
        else:
            p = np.concatenate([via, seg_T])
        start = time.perf_counter()
        w0, lbw, ubw = np.concatenate(w0_parts), np.concatenate(lbw_parts), np.concatenate(ubw_parts)
        w, newton_iterations = None, 0
        if prob.newton:
            interval_map, via_map = self._newton().mapped(N, segments - 1)  # ``compiling``, built above
            h = np.repeat(seg_T / n, n)
            w, cost, newton_iterations = prob.system.solve(
                interval_map,
                via_map,
                w0,
                lbw[prob.system.fixed],
                h,
                points[1:-1],
                self.settings.newton_tol,
                NEWTON_MAX_ITER,
            )
            if w is None:
                self.newton_fallbacks += 1
        if w is not None:
            info = SolverInfo(NEWTON_CONVERGED, newton_iterations, time.perf_counter() - start)
        else:  # IPOPT; after Newton's method, its iterations and time count too
            solver = prob.solver
            sol = solver(x0=w0, p=p, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
            stats = solver.stats()
            info = SolverInfo(
                str(stats["return_status"]), newton_iterations + int(stats["iter_count"]), time.perf_counter() - start
            )
            if not stats["success"]:
                after = f" (after {newton_iterations} of Newton's method)" if prob.newton else ""
                raise PlanningError(
                    f"{self.criterion} planning through {len(points)} points over {total:.3f} s failed: "
                    f"{info.status} after {info.iterations} iterations{after}",
                    status=info.status,
                )
            w, cost = np.asarray(sol["x"]).ravel(), float(sol["f"])
        X = w[: nx * (N + 1)].reshape(nx, N + 1, order="F").T
        if free:
            seg_T = w[-segments:]
        plan = self._make_plan(X, seg_T, n, points, cost, info)
        check_solution(plan, f"{self.criterion} planning through {len(points)} points over {total:.3g} s")
        return plan, w

    def _rest_torque(self, q: np.ndarray) -> np.ndarray:
        """The criterion's torque that holds the arm still at ``q``: K (q - q_rest), or zero for "tc"."""
        if not self.dyn.viscoelastic:
            return np.zeros(2)
        return self.arm.stiffness @ (q - self.arm.q_rest)

    def _make_plan(self, X, seg_T, n, points, cost, info) -> Plan:
        t = np.concatenate([[0.0], np.cumsum(np.repeat(seg_T / n, n))])
        q, qd, tau_state = X[:, 0:2], X[:, 2:4], X[:, 4:6]
        qdd = self.dyn.accel_np(q, qd, tau_state)
        tau = tau_state if self.dyn is self.full else tau_state - self.full.passive_np(q, qd)
        tau_rate = None
        if X.shape[1] == 8:
            tau_rate = X[:, 6:8]
            if self.dyn is not self.full:  # d/dt of -(-B qd - K (q - q_rest)) = B qdd + K qd
                tau_rate = tau_rate + qdd @ self.arm.damping.T + qd @ self.arm.stiffness.T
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
            tau_rate=tau_rate,
        )


def _check_choices(criterion: str, settings: PlannerSettings) -> None:
    if criterion not in CRITERIA:
        raise InvalidInput(f"unknown criterion {criterion!r}; choose one of {CRITERIA}")
    if not isinstance(settings, PlannerSettings):
        raise InvalidInput(f"settings must be a PlannerSettings, got {type(settings).__name__}")


#: Planners ``plan`` holds, per thread (a planner solves in work arrays of its own), least recently used first out.
HELD_PLANNERS = 8
_held = threading.local()


def held_planner(arm: Arm, criterion: str = "ctc", settings: PlannerSettings = DEFAULT) -> Planner:
    """The planner :func:`plan` reuses for (``arm``, ``criterion``, ``settings``) in this thread.

    It is built on first use and kept among the ``HELD_PLANNERS`` most recently
    used; it plans exactly as a fresh :class:`Planner` does (planners keep no
    warm starts), only without building each problem structure again. An arm
    is the same arm by identity: a held planner holds it, so its id cannot be
    reused while the planner is held.
    """
    planners = getattr(_held, "planners", None)
    if planners is None:
        planners = _held.planners = collections.OrderedDict()
    key = (id(arm), criterion, settings)
    planner = planners.get(key)
    if planner is None or planner.arm is not arm:
        planner = planners[key] = Planner(arm, criterion, settings=settings)
        while len(planners) > HELD_PLANNERS:
            planners.popitem(last=False)
    planners.move_to_end(key)
    return planner


def plan(
    arm: Arm,
    points,
    times=None,
    duration=None,
    free_times: bool = False,
    criterion: str = "ctc",
    settings: PlannerSettings = DEFAULT,
) -> Plan:
    """Plan one movement of the pen through ``points``.

    Repeated calls reuse one :class:`Planner` per (arm, criterion, settings)
    and thread (:func:`held_planner`), so each problem structure is built
    once; the plans equal those of a fresh planner.

    Args:
        arm: from :func:`viapoint.load_arm`.
        points: (m, 2) pen positions [m]: start, via-points, end.
        times: (m,) pass times [s] starting at 0, strictly increasing.
        duration: total time [s]; with ``times=None`` the points are equally
            spaced in time (and, with ``free_times``, that is the first guess).
        free_times: optimize the pass times too (each segment keeps at least
            ``MIN_SEGMENT_FRACTION`` of an equal share).
        criterion: "ctc" (default), "tc", "hand_jerk" or "angle_jerk".
        settings: grid, control parametrization and solver options (:data:`DEFAULT`).

    Raises:
        InvalidInput, Unreachable: before solving, naming the bad value.
        PlanningError: the solver did not converge (``.status`` holds why).
    """
    _check_choices(criterion, settings)
    return held_planner(arm, criterion, settings).plan(points, times=times, duration=duration, free_times=free_times)


def check_solution(plan: Plan, what: str) -> None:
    """Raise PlanningError for a plan IPOPT solved only to its acceptable level with torques beyond
    ``MAX_JOINT_TORQUE``: such a plan is a numerical artefact, not a movement."""
    peak = float(np.abs(plan.tau).max())
    if plan.solver.status == ACCEPTABLE and not peak <= MAX_JOINT_TORQUE:
        raise PlanningError(
            f"{what} reached only IPOPT's acceptable level, with joint torques up to {peak:.3g} N m, "
            f"beyond the physiological bound of {MAX_JOINT_TORQUE:g} N m",
            status=ACCEPTABLE,
        )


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
