"""viapoint: learning a handwritten letter through via-points on a physical arm.

Public API::

    arm = viapoint.load_arm()
    plan = viapoint.plan(arm, points, duration=2.6)
    run = viapoint.execute(arm, plan)
    report = viapoint.compare(plan, run)
"""

import os

# Headless rendering: EGL unless the user chose a backend; must precede `import mujoco`.
os.environ.setdefault("MUJOCO_GL", "egl")

from viapoint import errors  # noqa: E402
from viapoint.arm import Arm, load_arm  # noqa: E402
from viapoint.check import Comparison, compare  # noqa: E402
from viapoint.planner import Plan, Planner, SolverInfo, plan  # noqa: E402
from viapoint.simulate import Execution, execute  # noqa: E402

__all__ = [
    "Arm",
    "Comparison",
    "Execution",
    "Plan",
    "Planner",
    "SolverInfo",
    "compare",
    "errors",
    "execute",
    "load_arm",
    "plan",
]
