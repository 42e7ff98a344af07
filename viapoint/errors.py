"""The exceptions viapoint raises. Each message names the offending value."""


class ViapointError(Exception):
    """Base class of every error viapoint raises on purpose."""


class InvalidInput(ViapointError, ValueError):
    """An argument has the wrong shape, a NaN, or a value out of its range."""


class Unreachable(InvalidInput):
    """A pen position lies outside the arm's reachable annulus (with margin)."""


class UnsafePath(InvalidInput):
    """A path viapoint would write or read is a symbolic link, not a regular file or folder, or leads out of
    its folder."""


class ModelError(ViapointError):
    """The MJCF is missing, does not compile, or lacks a required element."""


class PlanningError(ViapointError):
    """The optimal-control solver did not converge; ``status`` says why."""

    def __init__(self, message: str, status: str = "unknown"):
        super().__init__(message)
        self.status = status


class LearningError(ViapointError):
    """The agent's weights or probabilities stopped being finite (a learning rate too large)."""


class SimulationError(ViapointError):
    """MuJoCo raised a warning or the simulated state diverged."""


class RenderError(ViapointError):
    """Offscreen rendering or video encoding failed."""


class CacheError(ViapointError):
    """A cache folder (compiled NLPs, primitives) or the cache key is unusable or unsafe (wrong owner or
    permissions, not viapoint's)."""


class Terminated(SystemExit):
    """A sweep's driver got SIGTERM; its workers were stopped. ``code`` is the shell's 128 + SIGTERM.

    Not a :class:`ViapointError`: like ``KeyboardInterrupt``, it ends the command, and finished runs are kept.
    """
