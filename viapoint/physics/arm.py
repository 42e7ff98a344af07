"""The arm: compile the MJCF and read every parameter out of the compiled model.

Only this module opens the MJCF. Every other part of viapoint receives an
:class:`Arm` and takes its numbers from it, so the planner's analytic dynamics
and MuJoCo's simulation share one source of truth.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path

import mujoco
import numpy as np

from viapoint.errors import InvalidInput, ModelError, Unreachable

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
DEFAULT_MODEL = MODELS_DIR / "arm.xml"
JOINTS = ("shoulder", "elbow")
#: Distance [m] a pen target must keep from the inner and outer reach limits.
REACH_MARGIN = 0.01


@dataclasses.dataclass(frozen=True, eq=False)
class Arm:
    """A two-link planar arm read from a compiled MuJoCo model.

    Attributes:
        model: the compiled ``mujoco.MjModel`` (robot alone or a scene).
        path: the MJCF file it was compiled from.
        lengths: (2,) upper-arm length and forearm-to-pen length [m].
        masses: (2,) segment masses [kg].
        com: (2, 2) centre of mass of each segment in its own frame [m].
        inertia: (2,) moment of inertia about z at each centre of mass [kg m^2].
        armature: (2,) joint armature [kg m^2].
        damping: (2, 2) joint viscosity B [N m s/rad], symmetric.
        stiffness: (2, 2) joint stiffness K [N m/rad], symmetric.
        q_rest: (2,) rest posture of the spring, K (q - q_rest) [rad].
        home: (2,) the ``home`` keyframe posture [rad].
        timestep: simulation step [s].
        elbow_sign: +1 or -1, the sign of the elbow angle of the home posture;
            inverse kinematics keeps to that branch.
    """

    model: mujoco.MjModel
    path: Path
    lengths: np.ndarray
    masses: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    q_rest: np.ndarray
    home: np.ndarray
    timestep: float
    elbow_sign: float

    @property
    def reach(self) -> tuple[float, float]:
        """Inner and outer radius [m] of the usable annulus, margin included."""
        l1, l2 = self.lengths
        return abs(l1 - l2) + REACH_MARGIN, l1 + l2 - REACH_MARGIN

    def link_vectors(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Upper-arm and forearm-to-pen vectors (..., 2) [m] of joint angles ``q`` (..., 2) [rad]."""
        q = np.asarray(q, dtype=float)
        upper, fore = link_components(self.lengths, q[..., 0], q[..., 0] + q[..., 1], np.cos, np.sin)
        return np.stack(upper, axis=-1), np.stack(fore, axis=-1)

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Pen position of joint angles ``q`` (..., 2) [rad] -> (..., 2) [m]."""
        upper, fore = self.link_vectors(q)
        return upper + fore

    def joint_rates(self, q: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint velocity and acceleration (n, 2) of a pen path with velocity ``vel`` and acceleration ``acc`` (n, 2).

        Solves J qd = v and J qdd = a - dJ/dt qd exactly, J the pen Jacobian at ``q`` (n, 2).
        """
        upper, fore = self.link_vectors(q)

        def perp(v):  # d/dtheta of a rotating vector
            return np.stack([-v[..., 1], v[..., 0]], axis=-1)

        J = np.stack([perp(upper + fore), perp(fore)], axis=-1)
        qd = np.linalg.solve(J, vel[..., None])[..., 0]
        centripetal = -(upper * qd[:, :1] ** 2 + fore * (qd[:, :1] + qd[:, 1:]) ** 2)
        qdd = np.linalg.solve(J, (acc - centripetal)[..., None])[..., 0]
        return qd, qdd

    def check_reachable(self, points: np.ndarray, what: str = "point") -> np.ndarray:
        """Return ``points`` (m, 2) as floats, or raise naming the first bad one."""
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2:
            raise InvalidInput(f"{what}s must have shape (m, 2), got {points.shape}")
        bad = ~np.isfinite(points).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidInput(f"{what} {i} is not finite: {points[i].tolist()}")
        r = np.linalg.norm(points, axis=1)
        inner, outer = self.reach
        out = (r < inner) | (r > outer)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            mm = "; positions are in metres: are these in millimetres?" if r[i] > 10 * outer else ""
            raise Unreachable(
                f"{what} {i} at {points[i].round(4).tolist()} m is {r[i]:.4f} m from the "
                f"shoulder, outside the reachable annulus [{inner:.3f}, {outer:.3f}] m{mm}"
            )
        return points

    def inverse_kinematics(self, points: np.ndarray) -> np.ndarray:
        """Joint angles (m, 2) [rad] that put the pen on ``points`` (m, 2) [m].

        Keeps the elbow on the home posture's branch; raises :class:`Unreachable`.
        """
        points = self.check_reachable(np.atleast_2d(points))
        l1, l2 = self.lengths
        x, y = points[:, 0], points[:, 1]
        c2 = (x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2)
        q2 = self.elbow_sign * np.arccos(np.clip(c2, -1.0, 1.0))
        q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        # Keep the shoulder angle near home so consecutive points do not wrap.
        q1 = self.home[0] + (q1 - self.home[0] + np.pi) % (2 * np.pi) - np.pi
        return np.stack([q1, q2], axis=-1)

    def fingerprint(self) -> str:
        """SHA-256 of the compiled model (MuJoCo's binary MJB form): equal models, equal prints."""
        buffer = np.zeros(mujoco.mj_sizeModel(self.model), dtype=np.uint8)
        mujoco.mj_saveModel(self.model, None, buffer)
        return hashlib.sha256(buffer.tobytes()).hexdigest()

    @property
    def home_pen(self) -> np.ndarray:
        """(2,) pen position of the home posture [m]: the writing area's centre."""
        return self.forward_kinematics(self.home)


def link_components(lengths, q1, q12, cos, sin):
    """((x1, y1), (x2, y2)): the upper-arm and forearm-to-pen vectors for shoulder angle ``q1``
    and absolute forearm angle ``q12``.

    ``cos``/``sin`` are numpy's or casadi's, so the numeric and the symbolic
    kinematics are one formula.
    """
    l1, l2 = lengths
    return (l1 * cos(q1), l1 * sin(q1)), (l2 * cos(q12), l2 * sin(q12))


def _name_id(model: mujoco.MjModel, objtype: mujoco.mjtObj, name: str, path: Path) -> int:
    idx = mujoco.mj_name2id(model, objtype, name)
    if idx < 0:
        raise ModelError(f"{path}: no {objtype.name[6:].lower()} named {name!r}")
    return idx


def load_arm(path: str | Path | None = None) -> Arm:
    """Compile an MJCF arm (default ``models/arm.xml``) and read its parameters.

    Raises:
        ModelError: the file is missing, does not compile, or is not the
            expected two-hinge planar arm with ``pen`` site and joint motors.
    """
    path = Path(path) if path is not None else DEFAULT_MODEL
    if not path.is_file():
        raise ModelError(f"arm model file not found: {path}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ModelError(f"{path} does not compile: {exc}") from exc
    return arm_from_model(model, path)


def arm_from_model(model: mujoco.MjModel, path: Path) -> Arm:
    """Read an :class:`Arm` out of a compiled model; see :func:`load_arm`."""
    if model.nq != 2 or model.nv != 2:
        raise ModelError(f"{path}: expected 2 hinge joints, got nq={model.nq}")
    joints = [_name_id(model, mujoco.mjtObj.mjOBJ_JOINT, n, path) for n in JOINTS]
    bodies = [_name_id(model, mujoco.mjtObj.mjOBJ_BODY, n, path) for n in ("upper_arm", "forearm")]
    pen = _name_id(model, mujoco.mjtObj.mjOBJ_SITE, "pen", path)
    for j, name in zip(joints, JOINTS):
        act = _name_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name, path)
        if model.actuator_trnid[act, 0] != j or model.actuator_gear[act, 0] != 1.0:
            raise ModelError(f"{path}: actuator {name!r} must drive joint {name!r} with gear 1")
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelError(f"{path}: joint {name!r} must be a hinge")
        if not np.allclose(model.jnt_axis[j], [0, 0, 1]):
            raise ModelError(f"{path}: joint {name!r} axis {model.jnt_axis[j]} is not z")
    if np.any(model.opt.gravity[:2] != 0):
        raise ModelError(f"{path}: gravity {model.opt.gravity} has an in-plane part")
    if model.body_parentid[bodies[1]] != bodies[0] or model.site_bodyid[pen] != bodies[1]:
        raise ModelError(f"{path}: expected upper_arm -> forearm -> site pen")

    forearm_pos = model.body_pos[bodies[1]]
    pen_pos = model.site_pos[pen]
    if abs(forearm_pos[1]) > 1e-12 or abs(pen_pos[1]) > 1e-12:
        raise ModelError(f"{path}: forearm and pen must lie on each link's x axis")
    lengths = np.array([forearm_pos[0], pen_pos[0]])

    masses = model.body_mass[bodies].copy()
    com = model.body_ipos[bodies, :2].copy()
    inertia = np.empty(2)
    for i, b in enumerate(bodies):
        rot: np.ndarray = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[b])
        rot = rot.reshape(3, 3)
        inertia[i] = (rot @ np.diag(model.body_inertia[b]) @ rot.T)[2, 2]

    damping = np.diag(model.dof_damping.copy())
    stiffness = np.diag(model.jnt_stiffness[joints].copy())
    spring_force = stiffness @ model.qpos_spring[joints]  # K_joint q_spring
    for t in range(model.ntendon):
        adr, num = model.tendon_adr[t], model.tendon_num[t]
        coef = np.zeros(2)
        for w in range(adr, adr + num):
            if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT:
                raise ModelError(f"{path}: tendon {t} is not a fixed tendon")
            coef[joints.index(model.wrap_objid[w])] = model.wrap_prm[w]
        lo, hi = model.tendon_lengthspring[t]
        if model.tendon_stiffness[t] and lo != hi:
            raise ModelError(f"{path}: tendon {t} has a spring dead band [{lo}, {hi}]")
        damping += model.tendon_damping[t] * np.outer(coef, coef)
        stiffness += model.tendon_stiffness[t] * np.outer(coef, coef)
        spring_force += model.tendon_stiffness[t] * coef * lo
    if np.linalg.matrix_rank(stiffness) == 2:
        q_rest = np.linalg.solve(stiffness, spring_force)
    else:
        q_rest = model.qpos_spring[joints].copy()

    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    home = model.key_qpos[key].copy() if key >= 0 else model.qpos0.copy()
    return Arm(
        model=model,
        path=path,
        lengths=lengths,
        masses=masses,
        com=com,
        inertia=inertia,
        armature=model.dof_armature.copy(),
        damping=damping,
        stiffness=stiffness,
        q_rest=q_rest,
        home=home,
        timestep=float(model.opt.timestep),
        elbow_sign=1.0 if home[1] >= 0 else -1.0,
    )


def with_timestep(arm: Arm, timestep: float, enable: int = 0) -> Arm:
    """A copy of ``arm`` that steps at ``timestep`` [s] (``arm`` is left as it is).

    ``enable``: ``mujoco.mjtDisableBit`` flags of simulation stages the model
    disables that the copy runs again (e.g. ``mjDSBL_CONSTRAINT``: the first
    version's model ran the constraint stage, which changes no number here).
    """
    import copy

    if not (math.isfinite(timestep) and timestep > 0):
        raise ModelError(f"timestep must be a positive number of seconds, got {timestep!r}")
    model = copy.deepcopy(arm.model)
    model.opt.timestep = timestep
    model.opt.disableflags &= ~int(enable)
    return arm_from_model(model, arm.path)
