"""Newton's method on the KKT equations of a fixed-time planning problem, assembled interval by interval.

With fixed pass times the multiple-shooting problem of :mod:`viapoint.physics.planner`
has equality constraints only: the RK4 defects ``x_{k+1} - F(x_k, u_k, h_k)``, the
via-points ``pen(q) - P`` and the rest states at both ends (fixed variables). Its
optimum solves ``grad L = 0, g = 0`` with ``L = f + lambda' g``.

The Hessian of ``L`` is block diagonal (one block per interval, one per via-point)
and the constraint Jacobian block banded, so every block comes from two small
functions, one of an interval and one of a via-point (:func:`interval_function`,
:func:`via_function`). They depend on the arm, the criterion and the control
parametrization only: one compiled library serves every grid size. The blocks
are scattered into the sparse KKT matrix by precomputed indices
(:class:`KKTSystem`) and factorized by casadi's sparse QR.

Variable order is the planner's: ``w = (vec X, vec U)`` column-major (state of
node k at ``k * nx``), multipliers in the order of its constraints (defect of
interval k at ``k * nx``, then two per via-point).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from viapoint.physics.dynamics import Dynamics


def rk4_step(dyn: Dynamics, linear: bool, substeps: int) -> ca.Function:
    """``rk4``: (x, u, h) -> the state after one grid interval of h seconds.

    State ``x = (q, qd, tau)`` plus, if ``linear``, the torque rate; ``u`` is the
    torque rate (constant) or its slope (linear).
    """
    nx = 8 if linear else 6
    x, u, h = ca.SX.sym("x", nx), ca.SX.sym("u", 2), ca.SX.sym("h")

    def f(x, u):
        if linear:  # x[6:8] is the torque rate, u its slope
            return ca.vertcat(x[2:4], dyn.accel(x[0:2], x[2:4], x[4:6]), x[6:8], u)
        return ca.vertcat(x[2:4], dyn.accel(x[0:2], x[2:4], x[4:6]), u)

    xn, hs = x, (h if substeps == 1 else h / substeps)
    for _ in range(substeps):
        k1 = f(xn, u)
        k2 = f(xn + hs / 2 * k1, u)
        k3 = f(xn + hs / 2 * k2, u)
        k4 = f(xn + hs * k3, u)
        xn = xn + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [x, u, h], [xn])


def interval_cost(x, u, h, linear: bool):
    """Eq. (4) over one interval, integrated exactly: 1/2 integral |torque rate|^2 dt."""
    if linear:  # the rate r0 + u t on [0, h]
        r0 = x[6:8]
        return 0.5 * (ca.sumsqr(r0) + h * ca.dot(r0, u) + h**2 / 3 * ca.sumsqr(u)) * h
    return 0.5 * ca.sumsqr(u) * h


def interval_function(dyn: Dynamics, linear: bool, substeps: int) -> ca.Function:
    """``interval``: (x, u, h, lam) -> (F, c, dF/d(x,u), grad, hess), with ``l = c - lam' F`` of one
    interval: F its end state, c its cost, ``grad`` and ``hess`` (dense) of l in (x, u)."""
    nx = 8 if linear else 6
    x, u, h, lam = ca.SX.sym("x", nx), ca.SX.sym("u", 2), ca.SX.sym("h"), ca.SX.sym("lam", nx)
    F = rk4_step(dyn, linear, substeps)(x, u, h)
    c = interval_cost(x, u, h, linear)
    v = ca.vertcat(x, u)
    hess, grad = ca.hessian(c - ca.dot(lam, F), v)
    # Dense outputs: the buffers that receive them are sized for every entry.
    return ca.Function(
        "interval",
        [x, u, h, lam],
        [ca.densify(F), c, ca.densify(ca.jacobian(F, v)), ca.densify(grad), ca.densify(hess)],
    )


def via_function(dyn: Dynamics) -> ca.Function:
    """``via``: (q, mu) -> (pen, d pen/dq, grad, hess) of ``mu' pen(q)`` at one via-point."""
    q, mu = ca.SX.sym("q", 2), ca.SX.sym("mu", 2)
    pen = dyn.pen(q)
    hess, grad = ca.hessian(ca.dot(mu, pen), q)
    return ca.Function(
        "via", [q, mu], [ca.densify(pen), ca.densify(ca.jacobian(pen, q)), ca.densify(grad), ca.densify(hess)]
    )


class KKTSystem:
    """Index tables and work arrays of one structure: ``segments`` segments of ``n`` intervals, ``nx``
    states. ``fixed`` lists the entries of w held at given values (they have no stationarity row and
    no column in the reduced system Newton solves).

    Functions are called through casadi's buffer interface on views of the
    iterate, so an iteration copies nothing between numpy and casadi.
    """

    def __init__(self, segments: int, n: int, nx: int, fixed: np.ndarray):
        self.nx, self.fixed = nx, np.asarray(fixed)
        N = self.N = segments * n
        V = self.V = segments - 1
        nv = nx + 2
        self.nw = nw = nx * (N + 1) + 2 * N
        self.ng = nx * N + 2 * V
        self.via_nodes = np.arange(1, segments) * n
        # var[k, a]: the index in w of entry a of (x_k, u_k)
        var = np.empty((N, nv), dtype=np.int64)
        var[:, :nx] = np.arange(N)[:, None] * nx + np.arange(nx)
        var[:, nx:] = nx * (N + 1) + np.arange(N)[:, None] * 2 + np.arange(2)
        defect = nw + np.arange(N)[:, None] * nx + np.arange(nx)  # (N, nx) multiplier rows
        q_via = self.via_nodes[:, None] * nx + np.arange(2)  # (V, 2) entries of w
        via_row = nw + nx * N + np.arange(V)[:, None] * 2 + np.arange(2)  # (V, 2)
        self.var, self.q_via, self.via_row = var.ravel(), q_via.ravel(), via_row.ravel()
        # One output array for every function result; a map's (m, p*N) output is column-major,
        # so entry (k, b, a) of its (N, p, m) view is block k's (a, b).
        sizes = {
            "F": nx * N,
            "c": N,
            "JF": nx * nv * N,
            "grad": nv * N,
            "hess": nv * nv * N,
            "pen": 2 * V,
            "Jp": 4 * V,
            "vgrad": 2 * V,
            "vhess": 4 * V,
            "one": 1,
        }
        self.out = np.zeros(sum(sizes.values()))
        self.at, start = {}, 0
        for name, size in sizes.items():
            self.at[name] = slice(start, start + size)
            start += size
        self.out[self.at["one"]] = 1.0
        pos = {name: np.arange(sl.start, sl.stop) for name, sl in self.at.items()}
        one = np.full(N * nx, pos["one"][0])

        def block(rows, cols, shape):
            return np.broadcast_to(rows, shape).ravel(), np.broadcast_to(cols, shape).ravel()

        triplets = [  # (rows, cols, source in out, sign), the constraint Jacobian twice (and transposed)
            (*block(var[:, None, :], var[:, :, None], (N, nv, nv)), pos["hess"], 1.0),
            (*block(q_via[:, None, :], q_via[:, :, None], (V, 2, 2)), pos["vhess"], 1.0),
            (*block(defect[:, None, :], var[:, :, None], (N, nv, nx)), pos["JF"], -1.0),
            (*block(var[:, :, None], defect[:, None, :], (N, nv, nx)), pos["JF"], -1.0),
            (defect.ravel(), nx + np.arange(N * nx), one, 1.0),  # + identity on x_{k+1}
            (nx + np.arange(N * nx), defect.ravel(), one, 1.0),
            (*block(via_row[:, None, :], q_via[:, :, None], (V, 2, 2)), pos["Jp"], 1.0),
            (*block(q_via[:, :, None], via_row[:, None, :], (V, 2, 2)), pos["Jp"], 1.0),
        ]
        rows = np.concatenate([t[0] for t in triplets])
        cols = np.concatenate([t[1] for t in triplets])
        source = np.concatenate([t[2] for t in triplets])
        sign = np.concatenate([np.full(np.size(t[0]), t[3]) for t in triplets])
        # The reduced system: fixed entries of w lose their rows and columns.
        keep = np.ones(nw + self.ng, dtype=bool)
        keep[self.fixed] = False
        self.keep = np.flatnonzero(keep)
        self.constraint = self.keep >= nw  # rows of the reduced system that are constraints
        reduced = np.full(nw + self.ng, -1, dtype=np.int64)
        reduced[self.keep] = np.arange(len(self.keep))
        kept = (reduced[rows] >= 0) & (reduced[cols] >= 0)
        size = len(self.keep)
        self.sparsity, mapping = ca.Sparsity.triplet(
            size, size, reduced[rows[kept]].tolist(), reduced[cols[kept]].tolist(), True
        )
        self.mapping, self.source, self.sign = np.asarray(mapping, dtype=np.int64), source[kept], sign[kept]
        self.nnz = self.sparsity.nnz()
        A, b = ca.MX.sym("A", self.sparsity), ca.MX.sym("b", size)
        self.linear_solve = ca.Function("kkt_solve", [A, b], [ca.solve(A, b, "qr")])
        self.y = np.zeros(nw + self.ng)  # the iterate: w, then the multipliers
        self.h = np.zeros(N)
        self.q = np.zeros(2 * V)
        self.r = np.zeros(nw + self.ng)
        self.values = np.zeros(self.nnz)
        self.rhs = np.zeros(size)
        self.step = np.zeros(size)
        # (interval, via, their buffer calls, the linear solve's): set by _bind before each solve
        self._bound: tuple[ca.Function, ca.Function | None, list, tuple] | None = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_bound"] = None  # casadi's buffers hold raw pointers into this object's arrays
        return state

    @staticmethod
    def _buffer(f: ca.Function, args: list, results: list):
        buffer, call = f.buffer()
        for i, a in enumerate(args):
            buffer.set_arg(i, memoryview(a))  # type: ignore[call-arg]  # casadi's stub wrongly requires size
        for i, a in enumerate(results):
            buffer.set_res(i, memoryview(a))  # type: ignore[call-arg]  # casadi's stub wrongly requires size
        return buffer, call

    def _bind(self, interval: ca.Function, via: ca.Function | None) -> None:
        if self._bound is not None and self._bound[0] is interval and self._bound[1] is via:
            return
        nx, N, nw, y, out, at = self.nx, self.N, self.nw, self.y, self.out, self.at
        calls = [
            self._buffer(
                interval,
                [y[: nx * N], y[nx * (N + 1) : nw], self.h, y[nw : nw + nx * N]],
                [out[at[k]] for k in ("F", "c", "JF", "grad", "hess")],
            )
        ]
        if via is not None:
            calls.append(
                self._buffer(via, [self.q, y[nw + nx * N :]], [out[at[k]] for k in ("pen", "Jp", "vgrad", "vhess")])
            )
        self._bound = (interval, via, calls, self._buffer(self.linear_solve, [self.values, self.rhs], [self.step]))

    def _evaluate(self, P: np.ndarray) -> float | None:
        """Residual (into ``r``) and every block (into ``out``) at the iterate; the cost, None if a call failed."""
        nx, N, nw, y, out, at, r = self.nx, self.N, self.nw, self.y, self.out, self.at, self.r
        if self.V:
            np.take(y, self.q_via, out=self.q)
        assert self._bound is not None, "_bind comes first"
        for buffer, call in self._bound[2]:
            call()
            if buffer.ret() != 0:  # casadi leaves the outputs as they were
                return None
        r[:] = 0.0
        r[self.var] = out[at["grad"]]
        r[nx : nx * (N + 1)] += y[nw : nw + nx * N]  # d/dx_{k+1} of lam_k' x_{k+1}
        r[nw : nw + nx * N] = y[nx : nx * (N + 1)] - out[at["F"]]
        if self.V:
            r[self.q_via] += out[at["vgrad"]]
            r[self.via_row] = out[at["pen"]] - P.ravel()
        return float(out[at["c"]].sum())

    def solve(
        self,
        interval: ca.Function,
        via: ca.Function | None,
        w0: np.ndarray,
        fixed_values,
        h: np.ndarray,
        P: np.ndarray,
        tol: float,
        max_iter: int,
    ):
        """Newton's method from ``w0`` (its fixed entries set to ``fixed_values``) and zero multipliers;
        ``interval`` and ``via`` mapped over the N intervals and V via-points, ``h`` (N,) the interval
        lengths [s], ``P`` (V, 2) the via-points [m].

        Returns (w, cost, iterations); w and cost are None when no iterate
        within ``max_iter`` meets the test below, a residual is not finite or
        a call fails. Stationarity rows must be below ``tol`` times the
        iterate's largest entry (multipliers included), constraint rows below
        ``tol`` times the largest variable (each at least 1): rounding grows
        with those magnitudes. A KKT point is not checked to be a minimum.
        """
        self._bind(interval, via)
        y, keep = self.y, self.keep
        y[: self.nw] = w0
        y[self.nw :] = 0.0
        y[self.fixed] = fixed_values
        self.h[:] = h
        self.step[:] = 0.0
        constraint = self.constraint
        if self._evaluate(P) is None:
            return None, None, 0
        for iteration in range(1, max_iter + 1):
            self.values[:] = np.bincount(self.mapping, weights=self.out[self.source] * self.sign, minlength=self.nnz)
            np.take(self.r, keep, out=self.rhs)
            assert self._bound is not None, "_bind comes first"
            buffer, call = self._bound[3]
            call()
            if buffer.ret() != 0:  # a singular KKT matrix
                return None, None, iteration
            y[keep] -= self.step
            cost = self._evaluate(P)
            if cost is None:
                return None, None, iteration
            r = np.abs(self.r[keep])
            stationarity, feasibility = float(np.max(r[~constraint])), float(np.max(r[constraint]))
            if not (math.isfinite(stationarity) and math.isfinite(feasibility)):
                return None, None, iteration
            if stationarity <= tol * max(1.0, float(np.max(np.abs(y)))) and feasibility <= tol * max(
                1.0, float(np.max(np.abs(y[: self.nw])))
            ):
                return y[: self.nw].copy(), cost, iteration
        return None, None, max_iter
