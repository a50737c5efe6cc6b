"""The interface every vehicle model implements, so the optimal-control layer does
not care which vehicle it flies.

A vehicle maps its *aerodynamic* controls (a tuple of scalars: floats, numpy arrays
or CasADi symbols) to wind-axis force coefficients and the reference area they are
normalised by. Bank angle σ is not a vehicle control: it is common to every lifting
vehicle and enters the equations of motion directly (paper eqs. (12)-(13)).

Implementations: :class:`tradespace.model.aero.MorphingAeroshell` (the paper's N-arm
shell) and :class:`tradespace.betts.vehicles.DragPolar` family (fixed lift/drag polars for the
Betts benchmarks).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable


class AeroCoefficients(NamedTuple):
    """Wind-axis coefficients and reference area.

    CD, CY, CL : drag, side-force and lift coefficients [-] (paper eq. (7) axes:
        D along the freestream, L toward body +z rotated by α, Y along body +y).
    S : reference area the coefficients are normalised by [m^2].
    """

    CD: object
    CY: object
    CL: object
    S: object


@runtime_checkable
class Vehicle(Protocol):
    """What the dynamics and the optimal-control layer need from a vehicle."""

    #: label for reports
    name: str
    #: vehicle mass [kg]
    mass_kg: float
    #: stagnation-point radius used for convective heating [m]
    nose_radius_m: float
    #: names of the aerodynamic controls, in order (e.g. ("u1", ..., "u8", "alpha"))
    control_names: tuple[str, ...]
    #: physical bounds of each aerodynamic control, same order, same units as coefficients()
    control_bounds: tuple[tuple[float, float], ...]
    #: a typical magnitude of each control, for NLP scaling
    control_scale: tuple[float, ...]

    def coefficients(self, controls) -> AeroCoefficients:
        """Coefficients for a tuple of controls (floats, numpy arrays or CasADi symbols)."""
        ...

    def default_controls(self) -> tuple[float, ...]:
        """A reasonable control vector for initial guesses (e.g. max L/D)."""
        ...


class FixedCoefficients:
    """A vehicle stand-in whose coefficients are fixed (e.g. for one interval of
    piecewise-constant controls): the equations of motion need only
    ``coefficients()`` and ``mass_kg``. Values may be floats, arrays or CasADi."""

    def __init__(self, coefs, mass_kg):
        self.coef = AeroCoefficients(*coefs)
        self.mass_kg = mass_kg

    def coefficients(self, controls=None) -> AeroCoefficients:
        return self.coef
