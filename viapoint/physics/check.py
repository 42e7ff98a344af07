"""Planned against executed: torques and pen path of one movement."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from viapoint.physics.planner import MAX_JOINT_TORQUE
from viapoint.physics.plans import Plan
from viapoint.physics.simulate import Execution

#: The executed pen may depart from its plan by at most this much [mm] for the execution to follow it:
#: a handwriting movement departs by hundredths of a millimetre (0.03 mm on the default check), one
#: too fast for the simulation's step by millimetres to metres.
FOLLOW_MM = 1.0


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Max and RMS differences between a plan and its open-loop execution.

    Torques in N m (both joints pooled), pen path in mm; ``peak_torque_nm``: the plan's largest joint torque.
    """

    tau_applied_max: float
    tau_applied_rms: float
    tau_inverse_max: float
    tau_inverse_rms: float
    pen_max_mm: float
    pen_rms_mm: float
    peak_torque_nm: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _max_rms(diff: np.ndarray) -> tuple[float, float]:
    return float(np.abs(diff).max()), float(np.sqrt(np.mean(diff**2)))


def compare(plan: Plan, run: Execution) -> Comparison:
    """Compare ``run`` with ``plan`` on the simulation's grid.

    The planned torque is interpolated as the plan defines it
    (:meth:`~viapoint.physics.plans.Plan.tau_at`); the executed pen is interpolated onto the plan's nodes, where the
    planned pen is known exactly.
    """
    dt = run.t[1] - run.t[0]
    applied = run.tau_applied - plan.tau_at(run.t[:-1] + dt / 2)
    pen = np.linalg.norm(run.pen_at(plan.t) - plan.pen, axis=1) * 1e3
    if run.tau_inverse is None:
        inv_max = inv_rms = float("nan")
    else:
        inv_max, inv_rms = _max_rms(run.tau_inverse - plan.tau_at(run.t[1:-1]))
    pen_max, pen_rms = float(pen.max()), float(np.sqrt(np.mean(pen**2)))
    return Comparison(*_max_rms(applied), inv_max, inv_rms, pen_max, pen_rms, float(np.abs(plan.tau).max()))


def departure(comparison: Comparison) -> str | None:
    """Why the execution does not stand for the plan, or None: its pen departs from the plan by more than
    ``FOLLOW_MM``, or the plan's joint torques exceed a human arm's (``MAX_JOINT_TORQUE``)."""
    peak = comparison.peak_torque_nm
    why = []
    if not comparison.pen_max_mm <= FOLLOW_MM:
        why.append(f"the executed pen departs from the plan by {comparison.pen_max_mm:.3g} mm (over {FOLLOW_MM:g} mm)")
    if not peak <= MAX_JOINT_TORQUE:
        why.append(f"the plan's joint torques reach {peak:.3g} N m (a human arm's bound is {MAX_JOINT_TORQUE:g} N m)")
    return "; ".join(why) or None


def write_report(plan: Plan, run: Execution, comparison: Comparison, out: Path) -> dict[str, Path]:
    """Write ``check.json`` and ``check.png`` (torques per joint, both pen paths) into ``out``."""
    from viapoint.io import atomic_write_text, pyplot, save_figure

    plt = pyplot()

    out.mkdir(parents=True, exist_ok=True)
    data = {
        "comparison": comparison.as_dict(),
        "departure": departure(comparison),
        "units": {"tau": "N m", "pen": "mm"},
        "points_m": plan.points.tolist(),
        "pass_times_s": plan.pass_times.tolist(),
        "duration_s": plan.duration,
        "criterion": plan.criterion,
        "cost": plan.cost,
        "solver": dataclasses.asdict(plan.solver),
    }
    json_path = out / "check.json"
    atomic_write_text(json_path, json.dumps(data, indent=2))

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    dt = run.t[1] - run.t[0]
    # The planned torque as the plan defines it between its nodes (quadratic there), not as chords.
    fine = np.linspace(plan.t[0], plan.t[-1], max(400, 20 * len(plan.t)))
    planned = plan.tau_at(fine)
    for j, (ax, name) in enumerate(zip(axes[:2], ("shoulder", "elbow"))):
        ax.plot(fine, planned[:, j], "k-", lw=2.5, label="planned")
        ax.plot(run.t[:-1] + dt / 2, run.tau_applied[:, j], "C1--", lw=1.2, label="applied (actuator)")
        if run.tau_inverse is not None:
            ax.plot(run.t[1:-1], run.tau_inverse[:, j], "C0:", lw=1.2, label="inverse dynamics of executed")
        ax.set(title=f"{name} commanded torque", xlabel="time [s]", ylabel="torque [N m]")
        ax.legend(fontsize=8)
    ax = axes[2]
    ax.plot(plan.pen[:, 0] * 1e3, plan.pen[:, 1] * 1e3, "k-", lw=2.5, label="planned")
    ax.plot(run.pen[:, 0] * 1e3, run.pen[:, 1] * 1e3, "C1--", lw=1.2, label="executed (MuJoCo)")
    ax.plot(plan.points[:, 0] * 1e3, plan.points[:, 1] * 1e3, "o", mfc="none", color="C3", label="via-points")
    ax.set(title=f"pen path (max diff {comparison.pen_max_mm:.4f} mm)", xlabel="x [mm]", ylabel="y [mm]")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return {"json": json_path, "png": save_figure(fig, out / "check.png")}
