"""Named run configurations, for ``--preset`` and ``viapoint config --preset``.

They are defined in :mod:`viapoint.experiments.config` beside :class:`RunConfig` (whose configuration
reference lists the ``paper`` preset's values) and exported here.
"""

from viapoint.experiments.config import PRESETS, preset

__all__ = ["PRESETS", "preset"]
