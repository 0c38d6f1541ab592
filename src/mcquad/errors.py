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


class UserCodeError(McquadError):
    """A function the user gave (a policy, a reward function) raised, or returned what it may not.

    The message names the function and its exception in one line; ``__cause__``
    holds the original exception, which the command line prints in full with
    ``--traceback``.
    """


def _name(fn) -> str:
    name = getattr(fn, "name", None)
    if not isinstance(name, str):
        name = getattr(fn, "__qualname__", None) or type(fn).__name__
        module = getattr(fn, "__module__", None)
        name = f"{module}:{name}" if module and module != "builtins" else name
    return name


class CheckedPolicy:
    """``policy`` as mcquad calls it, ``policy(obs (n, obs_dim), t (n,))``, made safe to run.

    An exception inside the policy becomes :class:`UserCodeError` naming the
    policy; float actions that are NaN or infinite are refused (an env would
    turn them into NaN rewards, or silently into some action).  A TypeError
    raised by the call itself (the policy takes no ``t``) passes through
    unchanged, so callers that retry without ``t`` still can.  Attributes
    (``batched``, ``name``, ...) are those of the policy.
    """

    def __init__(self, policy, what: str = "policy", name: str | None = None):
        self.__wrapped__ = policy
        self._what = what
        self._name = name or _name(policy)

    def __getattr__(self, attr):
        return getattr(self.__wrapped__, attr)

    def __call__(self, *args, **kwargs):
        try:
            out = self.__wrapped__(*args, **kwargs)
        except McquadError:
            raise
        except Exception as e:
            if isinstance(e, TypeError) and e.__traceback__.tb_next is None:
                raise  # the call's own arguments did not fit (no frame inside the policy)
            raise UserCodeError(f"{self._what} {self._name!r} raised "
                                f"{type(e).__name__}: {e}") from e
        import numpy as np

        a = np.asarray(out) if not isinstance(out, np.ndarray) else out
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            bad = a.reshape(-1)[~np.isfinite(a.reshape(-1))][0].item()
            raise UserCodeError(f"{self._what} {self._name!r} returned a non-finite action "
                                f"({bad!r}); actions must be finite numbers")
        return out


def checked_policy(policy, what: str = "policy", name: str | None = None):
    """``policy`` wrapped in :class:`CheckedPolicy` (once: a checked policy is returned as it is);
    ``name`` (default: its module and qualified name) is how messages call it."""
    return policy if isinstance(policy, CheckedPolicy) else CheckedPolicy(policy, what, name)


def checked_reward(fn):
    """A reward function ``fn(obs, action, next_obs) -> (k,)`` whose failures are one line.

    Its exception becomes :class:`UserCodeError` naming it; a result that is not
    numbers (strings, objects, None) or holds NaN/inf is refused the same way.
    """
    import numpy as np

    def reward(*args):
        try:
            out = fn(*args)
        except McquadError:
            raise
        except Exception as e:
            raise UserCodeError(f"reward function {_name(fn)!r} raised {type(e).__name__}: {e}") from e
        try:
            a = np.asarray(out)
            if a.dtype.kind not in "biuf":
                raise TypeError(f"dtype {a.dtype}")
            a = a.astype(np.float64)
        except (TypeError, ValueError) as e:
            raise UserCodeError(f"reward function {_name(fn)!r} returned {type(out).__name__} "
                                f"{str(out)[:40]!r}, not numbers ({e})") from None
        if not np.isfinite(a).all():
            raise UserCodeError(f"reward function {_name(fn)!r} returned a non-finite reward "
                                f"({a.reshape(-1)[~np.isfinite(a.reshape(-1))][0].item()!r})")
        return a

    reward.__wrapped__ = fn
    return reward
