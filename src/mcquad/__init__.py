"""mcquad: continuous-time Monte-Carlo policy evaluation under an observation budget.

Returns are estimated from a subset of each trajectory's reward observations
(uniform or adaptive quadrature) with the total number of observations
B = sum_m N_m fixed, so that fewer points per trajectory buy more trajectories.
Importing mcquad registers its Gymnasium environments under ``mcquad/``.
:func:`mcquad.evaluate` estimates any policy's value in any Gymnasium env under a budget.
"""

from .version import __version__

from . import envs as _envs  # noqa: F401  (registers the mcquad/ Gymnasium ids)
from .errors import DataError, InvalidArgument, McquadError, OutputExists
# After this import the name mcquad.evaluate is the function (the module stays importable by its name).
from .evaluate import Evaluation, evaluate
from .trajectories import TrajectorySet

__all__ = ["TrajectorySet", "McquadError", "InvalidArgument", "DataError", "OutputExists", "evaluate",
           "Evaluation", "__version__"]

