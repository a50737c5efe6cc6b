"""Optimal-control problem statements, kept apart from their transcription.

An :class:`OCPSpec` says *what* is solved: states and controls with names and
nominal scales, the dynamics, the objective, boundary / path / end-point
constraints and the NLP parameters (quantities such as mass or arm length that
enter the dynamics and may change from one solve to the next without rebuilding
the solver). Numeric bounds (boundary values, control boxes, targets) are *not*
part of the statement: they are given to each solve, so one built solver serves a
whole sweep of targets, bands and control modes.

The transcription (:mod:`tradespace.ocp.transcription`) turns a spec into an NLP.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Constraint:
    """A named scalar constraint expression.

    ``fun`` is ``fun(x0, xf, tf, p)`` for end-point constraints and
    ``fun(x, u, p)`` for path constraints (evaluated at every node k = 0..N-1 with
    the control of the interval that starts there, and at node N with the last
    interval's control). Bounds are given at solve time by name.

    ``both_ends``: a path constraint that depends on the controls is also imposed at the
    end of each interval, node k+1 with the control of interval k (k = 0..N-1), so that
    it holds at both ends of every interval and not only where each interval starts.
    """

    name: str
    fun: Callable
    scale: float = 1.0
    unit: str = ""
    both_ends: bool = False


@dataclass(frozen=True)
class OCPSpec:
    """A free-final-time optimal-control problem (any number of states).

    Attributes
    ----------
    name : str
    state_names, control_names : tuple of str
    state_scale, state_offset : tuple of float
        Scaled state = (x - offset) / scale; chosen so scaled states are O(1).
    control_scale : tuple of float
    dynamics : callable
        ``dynamics(x, u, p, pre) -> tuple`` of dx/dt in physical units; x, u tuples of
        scalars, p a dict of parameter symbols, pre the output of ``precompute``.
    precompute : callable or None
        ``precompute(u, p) -> tuple`` of expressions that depend on the controls and
        parameters only (for the aeroshell: its aerodynamic coefficients). Evaluated
        once per interval instead of at every integrator stage.
    objective : callable
        ``objective(x0, xf, tf, p) -> scalar`` to be *minimised*, already O(1).
    end_constraints, path_constraints : tuple of Constraint
    params : dict
        NLP parameters and their default values.
    tf_scale : float
        Nominal final time [s].
    """

    name: str
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    state_scale: tuple[float, ...]
    state_offset: tuple[float, ...]
    control_scale: tuple[float, ...]
    dynamics: Callable
    objective: Callable
    precompute: Callable | None = None
    params: dict[str, float] = field(default_factory=dict)
    end_constraints: tuple[Constraint, ...] = ()
    path_constraints: tuple[Constraint, ...] = ()
    #: ∫ fun(x, u, p) dt over the trajectory, by the trapezoid rule on the nodes
    integral_constraints: tuple[Constraint, ...] = ()
    tf_scale: float = 1000.0
    #: controls whose rate is limited: for each, the transcription adds
    #: |u_{k+1} − u_k| / (t_f/N) with bounds given at solve time under
    #: ``Bounds.path["rate:<control>"]`` [control unit/s]
    rate_controls: tuple[str, ...] = ()
    #: parameters that are static decision variables of the NLP (control co-design),
    #: bounded at solve time by ``Bounds.design``, each scaled by its ``design_scale``
    design: tuple[str, ...] = ()
    design_scale: tuple[float, ...] = ()
    #: equalities ``fun(integrals, p) = 0``, ``integrals`` the values of the
    #: ``integral_constraints`` by name (physical units), divided by ``scale``
    closure_constraints: tuple[Constraint, ...] = ()

    @property
    def nx(self) -> int:
        return len(self.state_names)

    @property
    def nu(self) -> int:
        return len(self.control_names)

    def param_vector(self, values: dict | None = None) -> list[float]:
        """Parameter values in declaration order, defaults filled in."""
        values = dict(values or {})
        unknown = set(values) - set(self.params)
        if unknown:
            raise KeyError(f"unknown parameters {sorted(unknown)}; known: {sorted(self.params)}")
        return [float(values.get(k, v)) for k, v in self.params.items()]


@dataclass
class Bounds:
    """Numeric bounds of one solve, in physical units.

    x_lb, x_ub : arrays (N+1, nx), per node (boundary nodes included, so initial,
        final and midpoint conditions are bounds on the right rows).
    u_lb, u_ub : arrays (N, nu), per interval.
    tf : (lo, hi) final-time bounds [s].
    end, path, integral : {constraint name: (lo, hi)}.
    design : {design variable: (lo, hi)}.
    Constraints of the spec not named here are unbounded (−inf, inf).
    """

    x_lb: Sequence
    x_ub: Sequence
    u_lb: Sequence
    u_ub: Sequence
    tf: tuple[float, float]
    end: dict[str, tuple[float, float]] = field(default_factory=dict)
    path: dict[str, tuple[float, float]] = field(default_factory=dict)
    integral: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: bounds of the design variables (``OCPSpec.design``) by name, physical units; a
    #: design variable not named is held at its parameter value
    design: dict[str, tuple[float, float]] = field(default_factory=dict)
