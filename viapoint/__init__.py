"""viapoint: learning a handwritten letter through via-points on a physical arm.

Public API::

    arm = viapoint.load_arm()
    plan = viapoint.plan(arm, points, duration=2.6)
    run = viapoint.execute(arm, plan)
    report = viapoint.compare(plan, run)
"""

from viapoint import errors
from viapoint.arm import Arm, load_arm
from viapoint.check import Comparison, compare
from viapoint.planner import Plan, Planner, SolverInfo, plan
from viapoint.simulate import Execution, execute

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
