"""Exception types of cpg-mj.

Every error a user can cause (a bad parameter, a bad schedule string, an unknown mode, a
broken model file) is a :class:`CpgMjError`. The command line prints its message on one
line and exits with status 2; anything else is a bug and keeps its traceback.
"""


class CpgMjError(Exception):
    """Base class of all errors caused by input: printed as one line by the CLI."""


class ParameterError(CpgMjError, ValueError):
    """A parameter is out of its valid range; the message names the field."""


class ModeError(CpgMjError, ValueError):
    """A mode name or transition matrix is unknown or malformed."""


class ScheduleError(CpgMjError, ValueError):
    """A mode-switch schedule string or list is malformed."""


class ConstraintError(CpgMjError, ValueError):
    """A designer constraint, or a constraints file, is malformed."""


class ModelError(CpgMjError, ValueError):
    """A robot or scene model is broken or names an element that does not exist."""


class SimulationFailure(CpgMjError, RuntimeError):
    """A simulation diverged or produced non-finite values."""
