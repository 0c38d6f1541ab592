"""What a sweep method is: :class:`Method`, and what a budget-aware one returns, :class:`MethodResult`.

Two kinds of method:

- *per-start* (``kind == "per_start"``): ``per_start(ts, value, *, dt, gamma, **options)
  -> (values (S,) float64, n_points (S,) int64)``, a fixed return estimate and cost per start
  state of the TrajectorySet ``ts`` (or a list of (L,) arrays); the runner's budgeted trials
  resample that table (:func:`mcquad.estimator.budgeted_trials`).
- *budget-aware* (``kind == "budgeted"``): ``trials(ts, value, budget, generators, *, dt, gamma,
  **options) -> MethodResult``; it runs the trials itself, one per generator (a pilot charged to
  the budget, say).

Reports and plots read only the declared properties (``parameter``, ``adaptive``, ``paper``,
``tuned``, ``kind``), never the name.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...estimator import Trials
from ..schema import Check


@dataclass(frozen=True, eq=False)  # compared and hashed by identity
class Method:
    """A sweep method.

    name : registry name, what a spec's ``name = ...`` says.
    parameter : name of the swept parameter (``"h"``, ``"tol"``, ``"max_points"``, ...).
    check_value : validates one parameter value (a :mod:`..schema` check).
    per_start, trials : exactly one is given (see the module docstring).
    options : the options a spec may set, each with its check (``rule``, ``accept``, ...).
    adaptive : where it observes depends on the rewards (plotted at its mean step ĥ, Eq. 16).
    paper : one of the paper's methods (with the trapezoid rule).
    tuned : it tunes itself from the data (no oracle-best parameter to choose).
    peer : another library's sampler, run for comparison (never counted among mcquad's methods).
    auto_grid : for ``auto``'s candidates: ``(mean_length, scale) -> [(options, values), ...]``,
        scale being the pilot's mean |return|; None: never a candidate.
    most_points : for a per-start method whose points depend on the rewards (``adaptive``), an upper
        bound ``(param, length) -> int`` on the points it observes on one trajectory of ``length``
        samples (``evaluate``'s budget rule; None: ``length``).  A method that is not ``adaptive``
        observes points that depend on the length only, so its cost is known before it reads.
    default : the parameter's value where a caller may omit it (``evaluate``), or None.
    """

    name: str
    parameter: str
    check_value: Check
    per_start: Callable | None = None
    trials: Callable | None = None
    options: Mapping[str, Check] = field(default_factory=dict)
    adaptive: bool = False
    paper: bool = False
    tuned: bool = False
    peer: bool = False
    auto_grid: Callable | None = None
    most_points: Callable | None = None
    default: Any = None

    def __post_init__(self):
        if (self.per_start is None) == (self.trials is None):
            raise ValueError(f"method {self.name!r}: give exactly one of per_start and trials")

    def __repr__(self) -> str:
        return f"Method({self.name!r})"

    @property
    def kind(self) -> str:
        """``"per_start"`` or ``"budgeted"``."""
        return "per_start" if self.per_start is not None else "budgeted"

    def cost_bound(self, param, length: int, options: Mapping) -> tuple[int, bool]:
        """``(the most points a per-start call can observe on ``length`` samples, whether it is exact)``.

        Exact for a method that is not ``adaptive`` (its points depend on the length only: it runs
        once on zeros); else ``most_points(param, length)``, or ``length``.
        """
        if not self.adaptive:
            return int(self.per_start([np.zeros(length)], param, dt=1.0, gamma=1.0, **options)[1][0]), True
        return (min(length, int(self.most_points(param, length))) if self.most_points else length), False

    def label(self, param, options: Mapping) -> str:
        """How a candidate of this method is named in ``auto``'s choices: ``"uniform-simpson h=16"``."""
        rule = options.get("rule", "trapezoid")
        return f"{self.name}{'' if rule == 'trapezoid' else '-' + rule} {self.parameter}={param:.4g}"


@dataclass(frozen=True)
class MethodResult:
    """What a budget-aware method returns for T trials.

    trials : the T trials (estimates, trajectories used, points charged).
    mean_points : every point a trial charged (pilot included) per trajectory it used, averaged
        over the feasible trials (NaN if none is): what the budget paid per trajectory.
    choice : (T,) what a self-tuning method chose in each trial (``"infeasible"`` where none), or None.
    details : method-specific diagnostics (e.g. ``pilot_points``), for tests and reports.
    levels : (T,) what each trial's estimate averages in expectation, for the bias probe
        (:func:`mcquad.estimator.probe`): a tuple of ``(weight, values (S,), costs (S,))`` per-start
        tables whose weights sum to 1, or None for an infeasible trial; None if not declared
        (then the sweep gives such a method only the Monte-Carlo interval).
    """

    trials: Trials
    mean_points: float = np.nan
    choice: tuple[str, ...] | None = None
    details: Mapping[str, Any] = field(default_factory=dict)
    levels: tuple | None = None
