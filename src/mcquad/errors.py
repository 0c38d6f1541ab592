"""The small exception hierarchy of mcquad.

Every error a user can cause is a :class:`ValueError` subclass whose message
names the offending argument, so that Python callers can catch ``ValueError``
and the command line can print one line and exit with status 2.
"""


class McquadError(ValueError):
    """Base class of every error raised deliberately by mcquad."""


class InvalidArgument(McquadError):
    """A function or command received a bad argument (the message names it)."""


class DataError(McquadError):
    """A data file is missing, truncated, corrupt, of a wrong version, or not what was asked for."""


class OutputExists(McquadError):
    """An output directory already holds a different run (pass ``force``/``--force`` to replace it)."""


class BudgetExhausted(McquadError):
    """A reward source was asked for more evaluations than its ``max_evaluations`` allows.

    Raised before the reward function is called, so evaluations never exceed the cap.
    """
