"""Optimal control of the skip: problem (28), transcription, solve strategy, solution.

- :mod:`~tradespace.ocp.skip`: problem (28) as an OCPSpec, its bounds and modes;
- :mod:`~tradespace.ocp.problem`: :class:`SkipProblem`, what one solve is;
- :mod:`~tradespace.ocp.spec` / :mod:`~tradespace.ocp.transcription`: problem
  statements and their multiple-shooting NLP;
- :mod:`~tradespace.ocp.guesses`: simulated initial guesses;
- :mod:`~tradespace.ocp.strategy`: the order of starts tried by one solve;
- :mod:`~tradespace.ocp.solution`: the solution object and its post-processing;
- :mod:`~tradespace.ocp.cache`: built NLPs per vehicle family;
- :mod:`~tradespace.ocp.codesign`: design variables in the NLP (co-design), the gross mass;
- :mod:`~tradespace.ocp.solve`: :class:`SkipEntrySolver`, :func:`solve_skip` and the
  sized-mass fixed point.
"""

from .cache import BuildCache
from .problem import SizedMass, SkipProblem
from .skip import STATE_SCALE, ControlBands, Limits, SkipBoxes, Target
from .solution import SkipSolution, WarmStart
from .solve import SkipEntrySolver, SolveOptions, solve_skip

__all__ = [
    "STATE_SCALE", "BuildCache", "ControlBands", "Limits", "SizedMass", "SkipBoxes",
    "SkipEntrySolver", "SkipProblem", "SkipSolution", "SolveOptions", "Target", "WarmStart",
    "solve_skip",
]
