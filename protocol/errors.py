"""The one exception hierarchy of multicover.

Every error subclasses :class:`MulticoverError` and, where it fits, a built-in, so
callers may catch either ``ValueError`` or the project's own type.
"""


class MulticoverError(Exception):
    """Base of every error raised by multicover."""


class ConfigError(MulticoverError, ValueError):
    """A configuration file or option is malformed."""


class ProtocolError(MulticoverError, ValueError):
    """A message does not decode or validate; ``field`` names the culprit."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


class SceneError(MulticoverError, ValueError):
    """A scene file is malformed; the message names the key and the problem."""


class PlanError(MulticoverError, ValueError):
    """A plan file is malformed or inconsistent."""


class PlanningError(MulticoverError, RuntimeError):
    """Planning could not produce a result (for example an infeasible segment)."""


class LinkError(MulticoverError, RuntimeError):
    """A MAVLink or zenoh link failed (timeout, refused command, lost heartbeat)."""


class RunError(MulticoverError, ValueError):
    """A run folder's file is missing or corrupt; the message names it."""
