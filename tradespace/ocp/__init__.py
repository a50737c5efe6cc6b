"""Optimal control of the skip: problem statements, transcription, solve modes."""

from .skip import ControlBands, Limits, SkipBoxes, Target
from .solve import SkipEntrySolver, SkipSolution, SolveOptions, WarmStart, solve_skip

__all__ = [
    "ControlBands", "Limits", "SkipBoxes", "SkipEntrySolver", "SkipSolution", "SolveOptions",
    "Target", "WarmStart", "solve_skip",
]
