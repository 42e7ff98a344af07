"""viapoint: learning a handwritten letter through via-points on a physical arm.

The package follows the data of one trial::

    data/        teaching trajectories: letters, recordings, LASA shapes
    physics/     arm (MJCF), dynamics, planner (CTC), MuJoCo execution
    learning/    trial environment, stages, agent, learner, Gymnasium env
    analysis/    movement analysis, greedy via-point extraction
    experiments/ configuration, run folders, summaries
    media/       figures and headless video

Public API::

    arm = viapoint.load_arm()
    plan = viapoint.plan(arm, points, duration=2.6)   # reuses one Planner per arm and criterion
    run = viapoint.execute(arm, plan)
    report = viapoint.compare(plan, run)
    teaching = viapoint.teaching_trajectory("a", arm)
    run = viapoint.learn(viapoint.preset("default"), "runs/a-seed0")   # agent: LocalCreditAgent
"""

import importlib.metadata
import os

# Headless rendering: EGL unless the user chose a backend; must precede `import mujoco`.
os.environ.setdefault("MUJOCO_GL", "egl")

try:
    __version__ = importlib.metadata.version("viapoint")
except importlib.metadata.PackageNotFoundError:  # a checkout on sys.path that was never installed
    __version__ = "unknown"

from viapoint import errors  # noqa: E402
from viapoint.data.letters import letter  # noqa: E402
from viapoint.data.sources import teaching_trajectory  # noqa: E402
from viapoint.data.trajectory import Trajectory, load_recording  # noqa: E402
from viapoint.experiments.config import RunConfig, load_config  # noqa: E402
from viapoint.experiments.presets import PRESETS, preset  # noqa: E402
from viapoint.experiments.runs import learn, learn_and_finish  # noqa: E402
from viapoint.learning.agent import AgentParams, Handover, LocalCreditAgent, PaperAgent, TrialAgent  # noqa: E402
from viapoint.learning.extract import Extraction, extract  # noqa: E402
from viapoint.learning.learner import Learner  # noqa: E402
from viapoint.learning.stages import Stage  # noqa: E402
from viapoint.learning.trial import Rewards, TrialEnv, TrialRecord  # noqa: E402
from viapoint.physics.arm import Arm, load_arm  # noqa: E402
from viapoint.physics.check import Comparison, compare  # noqa: E402
from viapoint.physics.planner import Planner, plan  # noqa: E402
from viapoint.physics.plans import Plan, SolverInfo  # noqa: E402
from viapoint.physics.simulate import Execution, Simulator, execute  # noqa: E402

__all__ = [
    "PRESETS",
    "__version__",
    "AgentParams",
    "Arm",
    "Comparison",
    "Execution",
    "Extraction",
    "Learner",
    "Handover",
    "LocalCreditAgent",
    "PaperAgent",
    "Plan",
    "Planner",
    "Rewards",
    "RunConfig",
    "Simulator",
    "SolverInfo",
    "Stage",
    "Trajectory",
    "TrialAgent",
    "TrialEnv",
    "TrialRecord",
    "compare",
    "errors",
    "execute",
    "extract",
    "learn",
    "learn_and_finish",
    "letter",
    "load_arm",
    "load_config",
    "load_recording",
    "plan",
    "preset",
    "teaching_trajectory",
]

from viapoint.learning import gym_env as _gym_env  # noqa: E402

_gym_env.register()
