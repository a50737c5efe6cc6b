"""The largest Δi reachable under a problem's design limits, as its own small NLP, and
the proof of infeasibility it gives.

When a Δi-target solve under a design limit (heat rate, dynamic pressure, load factor,
heat load) fails, searching on from more starts rarely helps: the usual cause is that
the limit leaves no trajectory reaching the target. :func:`max_delta_i` asks that
question directly. It solves the same transcription (dynamics, boxes, bands, midpoint
band, limits, entry and exit conditions) with the Δi end constraint freed and the cost
replaced by −(1 − cos Δi) (objective :data:`~tradespace.ocp.skip.REACH_OBJECTIVE`: the
NLP is built once per vehicle family, like the target one), from the neighbour's
solution and the failed solve's best iterate. Its optimum is the largest Δi reachable
from those starts:

- below the target by more than :data:`REACH_MARGIN_DEG`: the target is unreachable
  under the limits; the solve stops and its message (:func:`infeasible_message`) names
  the limits active at that optimum (:func:`binding_limits`: peak within
  :data:`BINDING_REL` of the limit), e.g. ``infeasible: the 90 W/cm² heat-rate limit
  binds; the largest Δi reachable is 13.6°``;
- otherwise the target is reachable and the target problem is started from the
  max-Δi trajectory (attempt ``reach->target``).

The optimum is a local one (IPOPT), so the proof is local too: a larger Δi from a start
far from both is not excluded. The tests check the reachable value against direct
target solves on either side of it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..model.constants import DEG
from ..model.orbit import interface_dv
from .skip import REACH_OBJECTIVE
from .spec import Bounds
from .transcription import MultipleShooting, RawResult

#: A target more than this above the largest reachable Δi is proven unreachable [deg].
REACH_MARGIN_DEG = 0.01
#: A limit binds at the max-Δi optimum when its peak there is within this fraction of it.
BINDING_REL = 1e-3
#: A neighbour's solution whose limit value is within this fraction of the limit rides
#: on it: a target beyond the neighbour's Δi is then checked for reach first.
NEAR_REL = 1e-2
#: Start of the message of a solve whose target is proven unreachable (the pipeline
#: records such a failure as final: no retry from other starts).
INFEASIBLE_PREFIX = "infeasible: "
#: The limits the reach solve explains: name → (words, unit as printed).
LIMIT_WORDS = {
    "heat_rate_w_cm2": ("heat-rate", "W/cm²"),
    "dynamic_pressure_kpa": ("dynamic-pressure", "kPa"),
    "load_factor_g": ("load-factor", "g"),
    "heat_load_kj_cm2": ("heat-load", "kJ/cm²"),
}


@dataclass(frozen=True)
class Reach:
    """The largest Δi one max-Δi solve reached, with the limits active there."""

    delta_i_deg: float
    binding: tuple[str, ...]
    start: str          # the start it was solved from ("warm", "best iterate")
    status: str         # IPOPT's return status
    raw: RawResult      # the max-Δi optimum (a start for the target problem)

    def proves_unreachable(self, target_deg: float) -> bool:
        """Whether ``target_deg`` lies beyond this reach by more than the margin."""
        return self.delta_i_deg < target_deg - REACH_MARGIN_DEG


def applies(problem, options) -> bool:
    """Whether a failed solve of ``problem`` is examined: a Δi target, at least one of
    the :data:`LIMIT_WORDS` limits set, and ``options.prove_infeasible``."""
    return (bool(getattr(options, "prove_infeasible", False))
            and problem.target.kind == "delta_i"
            and any(k in LIMIT_WORDS for k in problem.limits.active()))


def reach_nlp(solver) -> MultipleShooting:
    """The max-Δi NLP of ``solver``'s vehicle family, limits and discretisation (from
    its build cache: built once)."""
    o = solver.options
    return solver.cache.transcription(solver.vehicle, solver.planet, o.n_intervals,
                                      o.substeps, solver.limits.active(), o.smoothing,
                                      solver.ipopt_options, REACH_OBJECTIVE, o.parking_alt_m)


def reach_bounds(bounds: Bounds) -> Bounds:
    """The target problem's bounds with the Δi end constraint freed."""
    return dataclasses.replace(bounds, end=dict(bounds.end, cos_i_f=(-1.0, 1.0)))


def delta_i_deg(raw: RawResult, planet) -> float:
    """Δi of an iterate's end points [deg]."""
    d = interface_dv(tuple(raw.X[0]), 0.0, tuple(raw.X[-1]), raw.tf, planet)
    return float(d.delta_i) / DEG


def binding_limits(raw: RawResult, bounds: Bounds) -> tuple[str, ...]:
    """The limits of :data:`LIMIT_WORDS` whose peak at ``raw`` (nodes, interval ends,
    or the integral) is within :data:`BINDING_REL` of their bound."""
    out = []
    for name, (_, hi) in {**bounds.path, **bounds.integral}.items():
        if name not in LIMIT_WORDS or not math.isfinite(hi):
            continue
        if name in bounds.integral:
            peak = raw.end_values.get(name, -math.inf)
        else:
            vals = [np.max(raw.path_values[k]) for k in (name, name + "@end")
                    if k in raw.path_values and np.size(raw.path_values[k])]
            peak = max(vals, default=-math.inf)
        if peak >= hi * (1.0 - BINDING_REL):
            out.append(name)
    return tuple(out)


def limit_values_at(ms: MultipleShooting, job, X, U, tf) -> dict[str, float]:
    """The largest value of each path limit over the nodes of the trajectory (X, U, tf)
    and the heat-load integral (trapezoid rule), in the NLP's units (those of
    ``job.bounds``)."""
    import casadi as ca

    N = ms.N
    w = ms.pack(X, U, tf)
    Xs = w[: ms.nx * (N + 1)].reshape(N + 1, ms.nx).T
    Us = w[ms.nx * (N + 1): ms.nx * (N + 1) + ms.nu * N].reshape(N, ms.nu).T
    Uext = np.hstack([Us, Us[:, -1:]])
    P = np.tile(np.reshape(ms.spec.param_vector(job.params), (-1, 1)), (1, N + 1))
    out = {}
    if ms.Fpath is not None:
        vals = np.asarray(ms.Fpath.map(N + 1)(ca.DM(Xs), ca.DM(Uext), ca.DM(P)))
        for i, c in enumerate(ms.spec.path_constraints):
            out[c.name] = float(np.max(vals[i])) * c.scale
    if ms.Fint is not None:
        iv = np.asarray(ms.Fint.map(N + 1)(ca.DM(Xs), ca.DM(Uext), ca.DM(P)))
        wts = np.ones(N + 1)
        wts[0] = wts[-1] = 0.5
        for i, c in enumerate(ms.spec.integral_constraints):
            out[c.name] = float(iv[i] @ wts) * (tf / N) * c.scale
    return out


def rides_on_a_limit(ms: MultipleShooting, job, warm, planet) -> bool:
    """Whether the warm start (a neighbour's solution) reaches less Δi than the target
    (by more than :data:`REACH_MARGIN_DEG`) while a limit of :data:`LIMIT_WORDS` is within :data:`NEAR_REL` of its bound: the
    target then lies beyond the neighbour along a limit it already rides on."""
    X, U, tf = warm.X, warm.U, warm.tf
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
        return False
    d = interface_dv(tuple(X[0]), 0.0, tuple(X[-1]), tf, planet)
    if not float(d.delta_i) / DEG < job.problem.target.value_deg - REACH_MARGIN_DEG:
        return False        # a neighbour at the same target (or beyond it)
    bounds = {**job.bounds.path, **job.bounds.integral}
    values = limit_values_at(ms, job, X, U, tf)
    return any(name in LIMIT_WORDS and v >= bounds[name][1] * (1.0 - NEAR_REL)
               for name, v in values.items() if name in bounds)


def max_delta_i(solver, job, starts: list[tuple[str, np.ndarray]]
                ) -> tuple[Reach | None, list[tuple]]:
    """The largest Δi of the max-Δi NLP over ``starts`` (label, scaled point) of
    ``job`` (a :class:`~tradespace.ocp.strategy.SolveJob`), None if no start converged;
    and the attempt records (label ``reach<-START``)."""
    ms = reach_nlp(solver)
    bounds = reach_bounds(job.bounds)
    use = "warm" if solver.options.one_solver else "cold"
    best, records = None, []
    for label, w0 in starts:
        try:
            raw = ms.solve(bounds, w0, job.params, use=use)
        except Exception as exc:  # CasADi/IPOPT error: record, keep going
            records.append((f"reach<-{label}", f"error: {exc}", math.nan, 0))
            continue
        records.append((f"reach<-{label}", raw.status, raw.objective, raw.iterations))
        if not (raw.success and np.all(np.isfinite(raw.w))):
            continue
        r = Reach(delta_i_deg(raw, solver.planet), binding_limits(raw, bounds), label,
                  raw.status, raw)
        if best is None or r.delta_i_deg > best.delta_i_deg:
            best = r
    return best, records


def _deg_text(value: float, target: float) -> str:
    """``value`` with one decimal, or more when one would round it up to ``target``."""
    for digits in (1, 2, 3):
        text = f"{value:.{digits}f}"
        if float(text) < target:
            return text
    return f"{value:.4f}"


def infeasible_message(problem, reach: Reach) -> str:
    """Why ``problem``'s Δi target is unreachable: the binding limits (their values as
    the problem gives them, with its heating constant) and the largest Δi reached."""
    target = problem.target.value_deg
    names = [f"{getattr(problem.limits, n):g} {LIMIT_WORDS[n][1]} {LIMIT_WORDS[n][0]}"
             for n in reach.binding]
    if not names:
        why = "no design limit is active at the largest Δi: the control and state bounds bind"
    elif len(names) == 1:
        why = f"the {names[0]} limit binds"
    else:
        why = f"the {', '.join(names[:-1])} and {names[-1]} limits bind"
    return (f"{INFEASIBLE_PREFIX}{why}; the largest Δi reachable is "
            f"{_deg_text(reach.delta_i_deg, target)}° (target {target:g}°; max-Δi solve "
            f"from the {reach.start}: {reach.status})")


__all__ = ["BINDING_REL", "INFEASIBLE_PREFIX", "LIMIT_WORDS", "NEAR_REL", "REACH_MARGIN_DEG",
           "Reach", "applies", "binding_limits", "delta_i_deg", "infeasible_message",
           "limit_values_at", "max_delta_i", "reach_bounds", "reach_nlp", "rides_on_a_limit"]
