"""Named run configurations, for ``--preset`` and ``viapoint config --preset``."""

from __future__ import annotations

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig
from viapoint.learning.agent import AgentParams
from viapoint.learning.stages import PAPER_STAGES, Legibility

#: name -> (description, configuration)
PRESETS: dict[str, tuple[str, RunConfig]] = {
    "default": ("local credit after stage 1, stages scaled to each stroke, a settled and legible final movement",
                RunConfig()),
    "paper": ("the paper's actor-critic (Table 1) on its curriculum 30x1, 4x5, 1x10, unscaled; legibility "
              "reported, not required",
              RunConfig(trials=500, agent=AgentParams(kind="paper"), stages=PAPER_STAGES,
                        legibility=Legibility(required=False))),
}


def preset(name: str) -> RunConfig:
    if name not in PRESETS:
        raise InvalidInput(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name][1]
