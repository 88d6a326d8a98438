"""The project's exception hierarchy.

Bad user input raises at the edge with one of these; inside the control loop nothing raises for
an infeasible or failed QP (the result carries a status instead).
"""


class RFMPCError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(RFMPCError, ValueError):
    """A configuration or argument value is out of its documented range."""


class ShapeError(RFMPCError, ValueError):
    """An array argument has the wrong shape or contains non-finite numbers."""


class ActionError(RFMPCError, ValueError):
    """A policy's action has the wrong shape or contains non-finite numbers."""
