"""Atmosphere models: the paper's exponential one, the 1976 U.S. Standard and NRLMSIS.

A model is a frozen, hashable value (it is part of the :class:`~tradespace.model.constants.Planet`,
so of every cache key) with ``density(h)``: ρ [kg/m³] at altitude h [m] above the
planet's radius, for floats, numpy arrays or CasADi symbols.

- :class:`Exponential`: ρ_SL exp(-h/H) (paper eq. 15), the same expression as always.
- :class:`US76`: the 1976 U.S. Standard Atmosphere (:mod:`tradespace.model.us76`), 0–1000 km.
- :class:`NRLMSIS`: NRLMSIS 2.1 through the ``pymsis`` package, one profile at a given
  place and time (epoch, latitude, longitude) and solar/geomagnetic activity
  (F10.7, its 81-day mean, daily Ap), so every node sees the density of its altitude
  in that one profile.

The tabulated models (US76, NRLMSIS) are computed once on an exact table of log ρ every
:data:`EXACT_STEP_KM` (0–1000 km) and evaluated

- in the NLP (CasADi symbols) by the *fit*: a C2 cubic spline of log ρ fitted to the
  exact table by least squares on a few tens of knots, placed by halving the knot
  interval of the largest error until the error is within :data:`FIT_TOL` over
  0–:data:`FIT_FINE_KM` and :data:`FIT_TOL_HIGH` above (:func:`_fit`). It is written in
  plain CasADi arithmetic (:func:`_piecewise_cubic`: the cubic of the altitude's piece,
  its coefficients picked by comparisons), so the NLP has no external interpolant node
  and its derivatives are those of one cubic;
- numerically (floats and arrays: re-integration, stored node densities, guesses) and
  by the re-integration's CasADi integrator (``exact=True``) by the interpolating
  cubic spline of the exact table, which passes through every tabulated value.

:func:`fit_error` measures the fit against the exact table between its knots.
"""

from __future__ import annotations

import datetime as _dt
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.polynomial import polynomial as P
from scipy import interpolate

from . import backend as B
from .validation import InputError, check_positive, check_range

#: Names of the models (the ``atmosphere`` study key).
ATMOSPHERES = ("exponential", "us76", "nrlmsis")
#: Altitude range of the tables [km].
TABLE_KM = (0.0, 1000.0)
#: Spacing of the exact table [km].
EXACT_STEP_KM = 0.05
#: The NLP's fit: largest error in log ρ (≈ relative density error) over 0–FIT_FINE_KM
#: and above it, and its first knots [km] (the fit halves their intervals as needed).
FIT_TOL = 2e-3
FIT_TOL_HIGH = 5e-3
FIT_FINE_KM = 200.0
FIT_START_KNOTS = (*range(10, 200, 10), 250, 300, 400, 500, 650, 800)
#: Most knots the fit may place (a model that needs more is refused, not slowed down).
FIT_MAX_KNOTS = 150
#: The fit's cubics are in u = z / FIT_SCALE_KM (|u| <= 10 over the table).
FIT_SCALE_KM = 100.0
#: Ranges of the NRLMSIS inputs (F10.7 in solar flux units, Ap, epoch years).
F107_RANGE = (50.0, 400.0)
AP_RANGE = (0.0, 400.0)
EPOCH_YEARS = (1950, 2100)


@dataclass(frozen=True)
class Exponential:
    """ρ = ρ_SL exp(-h/H) (paper eq. 15)."""

    rho_sl: float = 1.225
    scale_height: float = 8500.0

    name = "exponential"

    def __post_init__(self):
        check_positive("atmosphere.rho_sl", self.rho_sl)
        check_positive("atmosphere.scale_height", self.scale_height)

    def density(self, h, exact: bool = False):
        return self.rho_sl * B.exp(-h / self.scale_height)

    def params(self) -> dict:
        return {}


class _Tabulated:
    """Shared evaluation of a model known on the exact table (subclasses: ``_log_rho``)."""

    def density(self, h, exact: bool = False):
        """ρ [kg/m³] at h [m]: the fit for CasADi symbols unless ``exact``, else the
        interpolating spline of the exact table. Outside the table (below 0 or above
        1000 km) log ρ goes on linearly with the slope of the table's end."""
        lo, hi = TABLE_KM
        if B.is_casadi(h):
            fn, (s_lo, s_hi) = (_casadi_spline(self), _end_slopes(self)) if exact else _fitted(self)
            z = h / 1e3
            zc = ca.fmin(ca.fmax(z, lo), hi)
        else:
            fn, (s_lo, s_hi) = _exact_spline(self), _end_slopes(self)
            z = np.asarray(h, dtype=float) / 1e3
            zc = np.clip(z, lo, hi)
        log_rho = fn(zc) + s_lo * B.fmin(z - lo, 0.0) + s_hi * B.fmax(z - hi, 0.0)
        if B.is_casadi(h):
            return ca.exp(log_rho)
        out = np.exp(log_rho)
        return float(out) if np.ndim(out) == 0 else out

    def table(self, step_km: float = EXACT_STEP_KM) -> tuple[np.ndarray, np.ndarray]:
        """(altitudes [km], ρ [kg/m³]) of the model itself every ``step_km``."""
        z = _grid(step_km)
        return z, self._density_km(z)


def _grid(step_km: float) -> np.ndarray:
    lo, hi = TABLE_KM
    return np.linspace(lo, hi, int(round((hi - lo) / step_km)) + 1)


@functools.lru_cache(maxsize=16)
def _log_table(model, step_km: float) -> tuple[np.ndarray, np.ndarray]:
    z, rho = model.table(step_km)
    return z, np.log(rho)


@functools.lru_cache(maxsize=16)
def _exact_spline(model):
    z, lr = _log_table(model, EXACT_STEP_KM)
    return interpolate.make_interp_spline(z, lr, k=3)  # not-a-knot, like CasADi's


@functools.lru_cache(maxsize=16)
def _end_slopes(model) -> tuple[float, float]:
    """d log ρ/dz [1/km] of the exact table at its two ends."""
    d = _exact_spline(model).derivative()
    return float(d(TABLE_KM[0])), float(d(TABLE_KM[1]))


@functools.lru_cache(maxsize=16)
def _casadi_spline(model):
    """The exact table's interpolating spline as a CasADi function (the re-integration's)."""
    z, lr = _log_table(model, EXACT_STEP_KM)
    return ca.interpolant(f"log_rho_{model.name}_exact", "bspline", [z], lr,
                          {"algorithm": "not_a_knot"})


def _lsq_spline(z, lr, knots):
    t = np.r_[[z[0]] * 4, knots, [z[-1]] * 4]
    return interpolate.make_lsq_spline(z, lr, t, k=3)


@functools.lru_cache(maxsize=16)
def _fitted(model):
    """The fit as a function of z [km] for CasADi symbols, and its slopes at the table's
    two ends [1/km] (for the linear continuation outside)."""
    breaks, coeffs = _fit(model)
    ends = [(0, TABLE_KM[0]), (-1, TABLE_KM[1])]
    slopes = tuple(float(P.polyval(z / FIT_SCALE_KM, P.polyder(coeffs[:, j]))) / FIT_SCALE_KM
                   for j, z in ends)
    return functools.partial(_piecewise_cubic, breaks, coeffs), slopes


@functools.lru_cache(maxsize=16)
def _fit(model) -> tuple[np.ndarray, np.ndarray]:
    """The NLP's fit of log ρ(z [km]): (breaks [km], coefficients), the cubic on piece j
    (breaks[j] <= z < breaks[j + 1]) being Σ_i c[i, j] u^i, u = z / :data:`FIT_SCALE_KM`.
    Least squares on the exact table; a knot is added in the middle of the knot interval
    with the largest error (relative to its tolerance) until the errors are within
    :data:`FIT_TOL` and :data:`FIT_TOL_HIGH`."""
    z, lr = _log_table(model, EXACT_STEP_KM)
    tol = np.where(z <= FIT_FINE_KM, FIT_TOL, FIT_TOL_HIGH)
    knots = np.asarray(FIT_START_KNOTS, dtype=float)
    while True:
        spline = _lsq_spline(z, lr, knots)
        excess = np.abs(spline(z) - lr) / tol
        if excess.max() <= 1.0:
            break
        if knots.size >= FIT_MAX_KNOTS:
            raise ValueError(f"the {model.name} atmosphere needs more than {FIT_MAX_KNOTS} "
                             f"knots for a fit within {FIT_TOL:g} of its table")
        edges = np.r_[z[0], knots, z[-1]]
        j = min(np.searchsorted(edges, z[np.argmax(excess)], side="right"), edges.size - 1) - 1
        knots = np.sort(np.r_[knots, 0.5 * (edges[j] + edges[j + 1])])
    breaks = np.r_[z[0], knots]
    shift = P.Polynomial([0.0, FIT_SCALE_KM])  # z of u
    coeffs = [P.Polynomial([spline(b, nu=k) / f for k, f in enumerate((1, 1, 2, 6))])(shift - b).coef
              for b in breaks]
    return breaks, np.array([np.pad(c, (0, 4 - c.size)) for c in coeffs]).T


def _piecewise_cubic(breaks, coeffs, z):
    """The cubic of ``z``'s piece (see :func:`_fit`) in CasADi arithmetic. Its
    coefficients are sums of steps (z >= breaks[j]), constant where they are
    differentiated, so the derivatives are those of one cubic."""
    c = [coeffs[i, 0] for i in range(4)]
    for j in range(1, breaks.size):
        step = z >= breaks[j]
        c = [c[i] + step * (coeffs[i, j] - coeffs[i, j - 1]) for i in range(4)]
    u = z / FIT_SCALE_KM
    return c[0] + u * (c[1] + u * (c[2] + u * c[3]))


@dataclass(frozen=True)
class US76(_Tabulated):
    """The 1976 U.S. Standard Atmosphere, 0–1000 km (:mod:`tradespace.model.us76`)."""

    name = "us76"

    def _density_km(self, z_km):
        from . import us76

        return us76.profile(z_km).rho

    def params(self) -> dict:
        return {}


def parse_epoch(field: str, value) -> str:
    """The canonical ISO form ``YYYY-MM-DDTHH:MM:SS`` (UTC) of an ISO date-time string;
    InputError naming ``field`` otherwise."""
    if isinstance(value, (_dt.datetime, _dt.date)):
        value = value.isoformat()
    if not isinstance(value, str):
        raise InputError(field, value, 'must be an ISO date-time string, "2024-03-20T12:00:00"')
    text = value.strip().removesuffix("Z").removesuffix("z")
    try:
        t = _dt.datetime.fromisoformat(text)
    except ValueError:
        raise InputError(field, value, 'must be an ISO date-time (UTC), e.g. '
                         '"2024-03-20T12:00:00"') from None
    if t.tzinfo is not None:
        t = t.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    lo, hi = EPOCH_YEARS
    if not lo <= t.year <= hi:
        raise InputError(field, value, f"must be a date in the years [{lo}, {hi}]")
    return t.strftime("%Y-%m-%dT%H:%M:%S")


@dataclass(frozen=True)
class NRLMSIS(_Tabulated):
    """NRLMSIS 2.1 (``pymsis``) at one place and time, tabulated over 0–1000 km.

    f107 : daily F10.7 of the previous day [sfu]; f107a : its 81-day mean [sfu];
    ap : daily Ap; epoch : ISO date-time (UTC); lat_deg, lon_deg : geographic
    latitude and longitude of the profile [deg]. Altitudes are pymsis's geodetic
    ones, taken as the height above the spherical planet.
    """

    f107: float = 150.0
    f107a: float = 150.0
    ap: float = 4.0
    epoch: str = "2000-03-20T12:00:00"
    lat_deg: float = 0.0
    lon_deg: float = 0.0

    name = "nrlmsis"

    def __post_init__(self):
        for f, rng in (("f107", F107_RANGE), ("f107a", F107_RANGE), ("ap", AP_RANGE),
                       ("lat_deg", (-90.0, 90.0)), ("lon_deg", (-180.0, 360.0))):
            check_range(f"atmosphere.{f}", getattr(self, f), *rng)
        object.__setattr__(self, "epoch", parse_epoch("atmosphere.epoch", self.epoch))

    def _density_km(self, z_km):
        return msis_density(self, z_km)

    def params(self) -> dict:
        return {k: getattr(self, f) for k, f in MSIS_KEYS.items()}


def msis_density(model: NRLMSIS, z_km) -> np.ndarray:
    """ρ [kg/m³] of ``model`` straight from pymsis at altitudes ``z_km`` (no table)."""
    import pymsis

    z = np.atleast_1d(np.asarray(z_km, dtype=float))
    date = np.datetime64(model.epoch)
    out = pymsis.calculate(date, model.lon_deg, model.lat_deg, z, f107s=[model.f107],
                           f107as=[model.f107a], aps=[[model.ap] * 7])
    return np.asarray(out[..., pymsis.Variable.MASS_DENSITY], dtype=float).reshape(z.shape)


#: The study keys of the NRLMSIS inputs and the fields of :class:`NRLMSIS` they fill.
MSIS_KEYS = {"f107": "f107", "f107a": "f107a", "ap": "ap", "epoch": "epoch",
             "entry_lat_deg": "lat_deg", "entry_lon_deg": "lon_deg"}


def atmosphere_model(name: str | None = None, **params):
    """The model of study key ``atmosphere`` (None or "exponential": None, so the planet
    keeps its own eq. 15) with the NRLMSIS inputs ``params`` by study-key name (None
    values: the defaults). InputError naming the field for a bad name or input."""
    given = {k: v for k, v in params.items() if v is not None}
    unknown = set(given) - set(MSIS_KEYS)
    if unknown:
        raise InputError("atmosphere", name, f"unknown inputs {sorted(unknown)}")
    if name in (None, "exponential", "us76") and given:
        raise InputError(sorted(given)[0], given[sorted(given)[0]],
                         'is an NRLMSIS input: set atmosphere = "nrlmsis" to use it')
    if name is None or name == "exponential":
        return None
    if name == "us76":
        return US76()
    if name == "nrlmsis":
        return NRLMSIS(**{MSIS_KEYS[k]: v for k, v in given.items()})
    raise InputError("atmosphere", name, f"must be one of {list(ATMOSPHERES)}")


def exact(model):
    """The model as the re-integration evaluates it (CasADi symbols too on the exact
    table); the exponential is its own."""
    return model if model is None or isinstance(model, Exponential) else _Exact(model)


@dataclass(frozen=True)
class _Exact:
    """A tabulated model whose CasADi evaluation is the exact table's spline."""

    model: object

    @property
    def name(self) -> str:
        return self.model.name

    def density(self, h, exact: bool = True):
        return self.model.density(h, exact=True)

    def params(self) -> dict:
        return self.model.params()


def fit_error(model, lo_km: float = 0.0, hi_km: float = 200.0) -> float:
    """Largest relative density error of the NLP fit (its CasADi expression, evaluated)
    against the exact table, over [lo_km, hi_km], at every exact-table point (so between
    the fit's knots too)."""
    z, lr = _log_table(model, EXACT_STEP_KM)
    m = (z >= lo_km) & (z <= hi_km)
    h = ca.SX.sym("h")
    fit = np.asarray(ca.Function("rho", [h], [model.density(h)])(1e3 * z[m])).ravel()
    return float(np.max(np.abs(fit / np.exp(lr[m]) - 1.0)))

