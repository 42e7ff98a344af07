"""Named run configurations, for ``--preset`` and ``viapoint config --preset``."""

from __future__ import annotations

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig

#: name -> (description, configuration)
PRESETS: dict[str, tuple[str, RunConfig]] = {
    "default": ("the default configuration", RunConfig()),
    "paper": ("the paper's agent (Table 1) with the curriculum 30x1, 4x5, 1x10", RunConfig()),
}


def preset(name: str) -> RunConfig:
    if name not in PRESETS:
        raise InvalidInput(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name][1]
