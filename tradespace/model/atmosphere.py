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

- in the NLP (CasADi symbols) by the *fit*: a cubic B-spline of log ρ through the
  table every :data:`FIT_STEP_KM` (``casadi.interpolant(..., "bspline")``, C2);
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
from scipy import interpolate

from . import backend as B
from .validation import InputError, check_positive, check_range

#: Names of the models (the ``atmosphere`` study key).
ATMOSPHERES = ("exponential", "us76", "nrlmsis")
#: Altitude range of the tables [km].
TABLE_KM = (0.0, 1000.0)
#: Spacing of the exact table [km] and of the NLP's spline knots [km].
EXACT_STEP_KM = 0.05
FIT_STEP_KM = 1.0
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
            fn = _casadi_spline(self, EXACT_STEP_KM if exact else FIT_STEP_KM)
            z = h / 1e3
            zc = ca.fmin(ca.fmax(z, lo), hi)
        else:
            fn = _exact_spline(self)
            z = np.asarray(h, dtype=float) / 1e3
            zc = np.clip(z, lo, hi)
        s_lo, s_hi = _end_slopes(self)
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
def _casadi_spline(model, step_km: float):
    z, lr = _log_table(model, step_km)
    tag = "exact" if step_km == EXACT_STEP_KM else "fit"
    return ca.interpolant(f"log_rho_{model.name}_{tag}", "bspline", [z], lr,
                          {"algorithm": "not_a_knot"})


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
    """Largest relative density error of the NLP fit against the exact table, over
    [lo_km, hi_km], at every exact-table point (so between the fit's knots too)."""
    z, lr = _log_table(model, EXACT_STEP_KM)
    m = (z >= lo_km) & (z <= hi_km)
    fit = np.asarray(_casadi_spline(model, FIT_STEP_KM)(z[m])).ravel()
    return float(np.max(np.abs(np.expm1(fit - lr[m]))))

