"""The one registry of study parameters: name, section, type, unit, default, check,
description and whether it enters the job key.

Everything else is generated from or checked against :data:`PARAMS`:

- study parsing, grid expansion and job keys (:mod:`tradespace.study`);
- the parameter and effort columns of the ``runs`` table (:mod:`tradespace.store.schema`);
- the typed job configuration that the solver adapter and the sensitivity re-solves
  build from a job's parameters (:mod:`tradespace.pipeline.config`);
- the defaults of the model dataclasses (the reference vehicle of
  :class:`~tradespace.model.aero.MorphingAeroshell`, :class:`~tradespace.ocp.ControlBands`,
  :class:`~tradespace.ocp.SolveOptions`): they read :func:`default`;
- ``docs/studies.md``, the study-file reference (:mod:`tradespace.docgen`; a test checks
  the committed file equals what it generates).

Adding a parameter means adding one :class:`Param` here (and using it where the solver
is configured, :mod:`tradespace.pipeline.config`); ``tests/test_parameters.py`` fails
until its check, description and column exist.

The reference values (the paper's Table 2 vehicle, the 130 km interface, the 500 km
parking orbit) are explained in ``docs/model.md`` §2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..model import atmosphere as ATM
from ..model import reference as REF
from ..model.aero import PRESSURE_RULES
from ..model.constants import CP_MAX_NEWTONIAN, INTERFACE_ALT_M, PARKING_ALT_M
from ..model.dispersions import CORRELATION_RANGE_KM, SIGMA_RANGES
from ..model.heating import SUTTON_GRAVES_K
from ..model.validation import InputError, check_choice, check_int, check_range

#: Solve modes (the model's: tradespace.model.reference).
MODES = REF.MODES
#: Costs the optimal-control problem can minimise (docs/model.md §6).
OBJECTIVES = REF.OBJECTIVES
#: Largest arm count a study may use (and so of arm columns in the trajectories table).
MAX_ARMS = 24
#: Sections of a study file that hold fixed parameter values.
SECTIONS = ("vehicle", "mission", "solver")
#: The section of the job parameters the ``[optimize]`` table sets (co-design): they are
#: written through its ``variables``, ``bounds`` and ``multistart``, never by name.
OPTIMIZE_SECTION = "optimize"
#: Vehicle parameters a study may optimise (``[optimize] variables``): the continuous
#: geometry that is an NLP parameter (the arm count changes the NLP: a grid axis).
OPTIMIZABLE = ("arm_length_m", "nose_radius_m")
#: Sections of the Monte Carlo of dispersed, closed-loop flights (:data:`MC_PARAMS`): not
#: job parameters, so they never enter a job key.
MC_SECTIONS = ("dispersions", "guidance")
#: Guidance laws a Monte Carlo flight may use (the flight core's
#: ``tradespace.ocp.guidance.GUIDANCE_KINDS``; a test checks they agree).
GUIDANCE_KINDS = ("replan", "open_loop")
#: Parameters of which a study sets exactly one.
TARGETS = ("delta_i_target_deg", "heading_target_deg")
#: Pressure rules of the Newtonian panels (the keys of the model's PRESSURE_RULES).
PRESSURE_RULE_CHOICES = tuple(PRESSURE_RULES)
#: Named Sutton–Graves constants (the keys of the model's SUTTON_GRAVES_K).
HEATING_CONSTANT_CHOICES = tuple(SUTTON_GRAVES_K)
#: Midpoint band limits [km]: the band must lie between these altitudes.
BAND_LIMITS_KM = (20.0, INTERFACE_ALT_M / 1e3)


def canon_float(v) -> float:
    """Round to 12 significant digits so that 0.1 + 0.2 and 0.3 give one key."""
    x = float(f"{float(v):.12g}")
    return 0.0 if x == 0.0 else x


# ---------------------------------------------------------------- checks

def _is_unset(value) -> bool:
    return value is None or (isinstance(value, str) and value.lower() == "none")


def _float_check(lo, hi, lo_open, unit, optional):
    def check(field, value):
        if optional and _is_unset(value):
            return None
        return canon_float(check_range(field, value, lo, hi, lo_open=lo_open, unit=unit))
    return check


def _int_check(lo, hi):
    def check(field, value):
        if isinstance(value, float) and not value.is_integer():
            raise InputError(field, value, "must be an integer")
        return check_int(field, value, lo, hi)
    return check


def _choice_check(choices, unset_value=None):
    def check(field, value):
        if unset_value is not None and _is_unset(value):
            return None
        if not isinstance(value, str):
            raise InputError(field, value, f"must be a string, one of {list(choices)}")
        v = check_choice(field, value, choices)
        return None if v == unset_value else v
    return check


def _bool_check(field, value):
    if not isinstance(value, bool):
        raise InputError(field, value, "must be true or false")
    return value


def _unset_as_null(check, unset_value):
    """``check`` that also accepts "none" and stores ``unset_value`` as None (unset)."""
    def wrapped(field, value):
        if _is_unset(value):
            return None
        v = check(field, value)
        same = (v is unset_value) if isinstance(unset_value, bool) else (v == unset_value)
        return None if same else v
    return wrapped


def _datetime_check(field, value):
    """An ISO date-time (UTC) in its canonical form, or "none" (unset)."""
    return None if _is_unset(value) else ATM.parse_epoch(field, value)


def _band_check(field, value):
    """A midpoint altitude band [min_km, max_km] inside BAND_LIMITS_KM, or "none"."""
    if _is_unset(value):
        return None
    lo_km, hi_km = BAND_LIMITS_KM
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise InputError(field, value, 'must be [min_km, max_km] or "none"')
    lo = canon_float(check_range(f"{field}[0]", value[0], lo_km, hi_km, unit="km"))
    hi = canon_float(check_range(f"{field}[1]", value[1], lo_km, hi_km, unit="km"))
    if not lo < hi:
        raise InputError(field, list(value), f"needs min < max (both in [{lo_km:g} km, "
                         f"{hi_km:g} km])")
    return (lo, hi)


# ---------------------------------------------------------------- the registry

#: Value kinds and the Arrow type of their runs column(s) ("dictionary": dictionary<int32,
#: string>, schema 2).
KINDS = {"float": "double", "int": "int32", "bool": "bool", "choice": "dictionary",
         "band": "double", "datetime": "dictionary"}


@dataclass(frozen=True)
class Param:
    """One study parameter.

    name : key in the study file and column of the runs table (unit suffix in the name).
    section : the study-file table it belongs in: "vehicle", "mission" or "solver".
    kind : "float", "int", "bool", "choice", "band" (a [min, max] pair stored as
        two columns, :attr:`columns`) or "datetime" (an ISO date-time string, UTC,
        stored in its canonical form).
    unit : unit string ("" if none), as in the Parquet field metadata.
    default : value when the study does not set it (None = unset).
    allowed : the allowed values, in words (used in errors and docs).
    description : what the parameter means (runs-column metadata and docs).
    lo, hi, lo_open : numeric range (float and int kinds).
    choices : allowed strings (choice kind).
    optional : None ("none") is accepted and means unset.
    in_key : the value enters the job key (False for effort limits: raising them and
        running ``--retry-failed`` re-runs only the failures).
    key_when_unset : False for optional parameters added after keys were first issued:
        while unset they are left out of the key, so adding them changed no key.
    label, short_label, symbol, coord_label : how reports name it (below; "" where a
        report shows the bare name).
    """

    name: str
    section: str
    kind: str
    unit: str
    default: Any
    allowed: str
    description: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    optional: bool = False
    in_key: bool = True
    key_when_unset: bool = True
    #: the runs columns of a band parameter (lower and upper edge) with descriptions
    band_columns: tuple[tuple[str, str], ...] = ()
    #: the value that means "unset" (choice, bool or float kinds): stored and keyed as
    #: null, so a parameter added later with its old meaning as this value changed no key
    unset_value: Any = None
    #: what figures, captions and prose call it, with the unit as printed ("arm length L
    #: (m)"); "": the name with its unit
    label: str = ""
    #: the compact form of table headers, design descriptions and comparisons ("L (m)");
    #: "": the name, without unit
    short_label: str = ""
    #: the symbol of compact design labels and tick labels ("L" as in "L=4.52")
    symbol: str = ""
    #: the title of its axis in the explorer's parallel coordinates, the shortest form
    #: ("L (m)"; a band: the stem of its two edges, "band" for "band min" and "band
    #: max"); "": the name
    coord_label: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Param {self.name}: kind = {self.kind!r} is not one of {list(KINDS)}")
        if self.section not in (*SECTIONS, OPTIMIZE_SECTION, *MC_SECTIONS):
            raise ValueError(f"Param {self.name}: section = {self.section!r} is not one of "
                             f"{[*SECTIONS, OPTIMIZE_SECTION, *MC_SECTIONS]}")

    @property
    def check(self) -> Callable[[str, Any], Any]:
        """``check(field, value) -> canonical value``; raises InputError naming ``field``."""
        if self.kind == "float" and self.unset_value is not None:
            return _unset_as_null(_float_check(self.lo, self.hi, self.lo_open, self.unit,
                                               True), float(self.unset_value))
        if self.kind == "float":
            return _float_check(self.lo, self.hi, self.lo_open, self.unit, self.optional)
        if self.kind == "int":
            return _int_check(int(self.lo), int(self.hi))
        if self.kind == "choice":
            return _choice_check(self.choices, self.unset_value)
        if self.kind == "bool":
            return _bool_check if self.unset_value is None else _unset_as_null(
                _bool_check, self.unset_value)
        if self.kind == "datetime":
            return _datetime_check
        return _band_check

    @property
    def numeric(self) -> bool:
        return self.kind in ("float", "int")

    @property
    def integer(self) -> bool:
        return self.kind == "int"

    @property
    def categorical(self) -> bool:
        """Grid axes of this parameter keep the study file's order (not sorted)."""
        return self.kind == "choice"

    @property
    def columns(self) -> tuple[str, ...]:
        """Names of the runs columns (and job parameters) this parameter fills."""
        return tuple(c for c, _ in self.band_columns) if self.kind == "band" else (self.name,)


def _rng(lo, hi, lo_open, unit):
    u = f" {unit}" if unit else ""
    return f"{'(' if lo_open else '['}{lo:g}{u}, {hi:g}{u}]"


def _float(name, section, unit, default, lo, hi, description, *, lo_open=False,
           optional=False, **kw) -> Param:
    allowed = _rng(lo, hi, lo_open, unit) + (', or "none" (unset)' if optional else "")
    return Param(name, section, "float", unit, default, allowed, description, lo=lo, hi=hi,
                 lo_open=lo_open, optional=optional, **kw)


def _limit(name, unit, hi, what, **labels) -> Param:
    return _float(name, "mission", unit, None, 0, hi, f"Design limit on {what} (null = no "
                  "limit).", lo_open=True, optional=True, key_when_unset=False, **labels)


def optimize_bound_names(name: str) -> tuple[str, str]:
    """The job parameters holding the ``[optimize.bounds]`` of ``name``:
    ``optimize_<stem>_min_<unit>`` and ``…_max_<unit>``."""
    stem, unit = name.rsplit("_", 1)
    return f"optimize_{stem}_min_{unit}", f"optimize_{stem}_max_{unit}"


def _optimize_bounds(param: Param) -> tuple[Param, Param]:
    """The two job parameters of one ``[optimize]`` variable's bounds, in its unit and
    allowed range."""
    return tuple(_float(col, OPTIMIZE_SECTION, param.unit, None, param.lo, param.hi,
                        f"{side} bound of `{param.name}` when the optimizer chooses it "
                        f"(`[optimize.bounds]`; null: not optimised).",
                        lo_open=param.lo_open, optional=True, key_when_unset=False)
                 for col, side in zip(optimize_bound_names(param.name), ("Lower", "Upper"),
                                      strict=True))


#: How the NRLMSIS inputs apply (the start of their descriptions).
_MSIS_ONLY = ('NRLMSIS input, only with `atmosphere = "nrlmsis"` (refused with another; '
              "beside an `atmosphere` axis unset in the other atmospheres' jobs, each then "
              "solved once): ")


def _msis(name, unit, lo, hi, what) -> Param:
    return _float(name, "mission", unit, None, lo, hi, _MSIS_ONLY + what, optional=True, key_when_unset=False)


#: Every study parameter, in canonical order (the order of grid axes and job parameters).
PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("mode", "mission", "choice", "", REF.MODE, f"one of {list(MODES)}",
          "Solve mode: `max_ld` (controls held in bands around the max-L/D shape), "
          "`free` (full control box) or `rigid` (arms fixed at the max-L/D shape for the "
          "whole skip, α and σ in the full box).", choices=MODES),
    _float("delta_i_target_deg", "mission", "deg", None, 0, 60, "Target inclination change "
           "at the exit interface (null when the job targets a heading).", lo_open=True,
           label="Δi target (deg)", short_label="Δi (deg)", coord_label="Δi target"),
    _float("heading_target_deg", "mission", "deg", None, 0, 90, "Target final heading "
           "ψ(t_f), 0 = east, positive toward north (null when the job targets Δi); the "
           "entry heads east, so the skip turns north by this angle.", lo_open=True,
           label="ψ_f target (deg)", short_label="ψ_f target (deg)",
           coord_label="ψ_f target"),
    Param("n_arms", "vehicle", "int", "", REF.N_ARMS, f"an integer in [3, {MAX_ARMS}]",
          "Number of aeroshell arms N.", lo=3, hi=MAX_ARMS, label="N arms",
          short_label="N arms", symbol="N", coord_label="N arms"),
    _float("arm_length_m", "vehicle", "m", REF.ARM_LENGTH_M, 0.5, 20, "Arm length L.", lo_open=True,
           label="arm length L (m)", short_label="L (m)", symbol="L", coord_label="L (m)"),
    _float("nose_radius_m", "vehicle", "m", REF.NOSE_RADIUS_M, 0.05, 3, "Nose (stagnation-point) radius "
           "r_n.", label="nose radius r_n (m)", short_label="r_n (m)", symbol="r_n",
           coord_label="r_n (m)"),
    _float("mass_kg", "vehicle", "kg", REF.MASS_KG, 10, 1e5, "Vehicle mass m (the entry mass; "
           "ignored with `mass_model = \"sized\"`, where it may not be an axis or sampled).",
           lo_open=True, label="mass m (kg)",
           short_label="m (kg)", symbol="m", coord_label="m (kg)"),
    Param("mass_model", "vehicle", "choice", "", None, 'one of ["fixed", "sized"]; "fixed" '
          "is stored as null", "How the entry mass is set: `fixed` (unset): `mass_kg`; "
          "`sized`: `payload_mass_kg` plus arms, fabric, nose heat shield and actuators "
          "sized from the design and the run's own heat load (docs/model.md §9).",
          choices=("fixed", "sized"), optional=True, key_when_unset=False,
          unset_value="fixed"),
    _float("payload_mass_kg", "vehicle", "kg", None, 0, 1e5, "Payload mass of a sized "
           "vehicle (`mass_model = \"sized\"`, where it is required: a study without it is "
           "refused when read; null otherwise).",
           lo_open=True, optional=True, key_when_unset=False),
    Param("mid_alt_band_km", "mission", "band", "km", None,
          f'[min, max] with {BAND_LIMITS_KM[0]:g} <= min < max <= {BAND_LIMITS_KM[1]:g} km, '
          'or "none"', "Altitude band the middle node must lie in (case study 2).",
          optional=True, band_columns=(
              ("mid_alt_min_km", "Lower edge of the midpoint altitude band (null: no band)."),
              ("mid_alt_max_km", "Upper edge of the midpoint altitude band (null: no band).")),
          label="midpoint band (km)", short_label="mid band (km)", coord_label="band"),
    _float("parking_alt_km", "mission", "km", PARKING_ALT_M / 1e3, INTERFACE_ALT_M / 1e3, 40000,
           "Circular parking-orbit altitude of the mission budget and of the parking-orbit "
           "plane-change baseline.", lo_open=True, label="parking altitude (km)",
           short_label="parking alt. (km)", coord_label="parking (km)"),
    Param("objective", "mission", "choice", "", REF.OBJECTIVE, f"one of {list(OBJECTIVES)}",
          "Cost minimised: `interface` = ΔV_deorbit² + ΔV_recirc² at the 130 km interface "
          "(paper problem 28); `interface_sum` = ΔV_deorbit + ΔV_recirc; `mission` = sum of "
          "squares of the mission budget's burns from and back to the parking orbit; "
          "`gross_mass` = the gross mass m_entry · exp(ΔV_mission / (g₀ I_sp)) in the "
          "parking orbit, ΔV_mission the sum of those burns' magnitudes (needs "
          "`mass_model = \"sized\"` and `isp_s`; docs/model.md §11).",
          choices=OBJECTIVES),
    _float("interface_alt_max_km", "mission", "km", None, INTERFACE_ALT_M / 1e3, 300,
           "Upper bound of the entry/exit interface altitude (null = (28)'s ≥ 130 km with a "
           "300 km guard; 130 = fixed at 130 km).", optional=True, key_when_unset=False,
           label="interface alt. max (km)", coord_label="interface max"),
    _limit("max_heat_rate_w_cm2", "W/cm^2", 1e5, "the Sutton–Graves stagnation heat rate, "
           "imposed at every node", label="heat-rate limit (W/cm²)", coord_label="q̇ limit"),
    _limit("max_dynamic_pressure_kpa", "kPa", 1e4, "the dynamic pressure ½ρV², at every node",
           label="q limit (kPa)", coord_label="q limit"),
    _limit("max_load_factor_g", "g", 100, "the aerodynamic load factor |L, D, Y|/(m g_SL), "
           "at every node", label="load-factor limit (g)", coord_label="n limit"),
    _limit("max_heat_load_kj_cm2", "kJ/cm^2", 1e4, "the total heat load ∫q̇ dt (trapezoid "
           "rule on the nodes)", label="heat-load limit (kJ/cm²)", coord_label="Q limit"),
    _float("max_arm_rate_deg_s", "vehicle", "deg/s", None, 0, 1000, "Arm actuator rate "
           "limit: each arm's deflection changes between consecutive intervals by at most "
           "this rate × the interval duration t_f/N (null = no limit).", lo_open=True,
           optional=True, key_when_unset=False),
    # modelling options (docs/model.md §8): unset = today's model, so no key changed
    Param("nose_drag", "vehicle", "bool", "", None, "true or false; true (the default) is "
          "stored as null", "Modelling option: include the Newtonian hemisphere nose drag "
          "ΔC_D = (C_p,max/2) π r_n²/S (unset = true; false: shell panels only).",
          optional=True, key_when_unset=False, unset_value=True),
    _float("cp_max", "vehicle", "", None, 1, 2, "Modelling option: the Newtonian pressure "
           "coefficient C_p,max (unset = 2, Table 2; 1.83937 is modified Newtonian for "
           "γ = 1.4); 2 is stored as null.", lo_open=True, optional=True,
           key_when_unset=False, unset_value=CP_MAX_NEWTONIAN),
    Param("pressure_rule", "vehicle", "choice", "", None,
          f'one of {list(PRESSURE_RULE_CHOICES)}; "newtonian" is stored as null',
          "Modelling option: the panel pressure in eqs. (3)–(5): `newtonian` (unset, "
          "C_p,max cos²η) or `paper_literal` (the printed integrand, C_p,max cos⁴η).",
          choices=PRESSURE_RULE_CHOICES, optional=True, key_when_unset=False,
          unset_value="newtonian"),
    Param("heating_constant", "vehicle", "choice", "", None,
          f'one of {list(HEATING_CONSTANT_CHOICES)}; "paper" is stored as null',
          "Modelling option: the Sutton–Graves constant k of the heat rate (eq. 29): `paper` "
          "(unset, 1.83e-4) or `sutton_graves_1971` (1.7415e-4). q̇, the heat load and their "
          "limits scale exactly with k.", choices=HEATING_CONSTANT_CHOICES, optional=True,
          key_when_unset=False, unset_value="paper"),
    Param("atmosphere", "mission", "choice", "", None,
          f'one of {list(ATM.ATMOSPHERES)}; "exponential" is stored as null',
          "Atmosphere model: `exponential` (unset, the paper's eq. 15, ρ_SL = 1.225 kg/m³, "
          "H = 8.5 km), `us76` (the 1976 U.S. Standard Atmosphere, 0–1000 km) or `nrlmsis` "
          "(NRLMSIS 2.1 at `epoch`, `entry_lat_deg`, `entry_lon_deg` with `f107`, `f107a`, "
          "`ap`) (docs/model.md §10).", choices=ATM.ATMOSPHERES, optional=True,
          key_when_unset=False, unset_value="exponential", short_label="atmosphere",
          coord_label="atmosphere"),
    _msis("f107", "", *ATM.F107_RANGE, "Daily F10.7 solar radio flux of the previous day, "
          f"in solar flux units (1e-22 W m⁻² Hz⁻¹; unset = {ATM.NRLMSIS.f107:g})."),
    _msis("f107a", "", *ATM.F107_RANGE, "81-day mean F10.7 in solar flux units (unset = "
          f"`f107` when that is set, else {ATM.NRLMSIS.f107a:g})."),
    _msis("ap", "", *ATM.AP_RANGE, f"Daily geomagnetic Ap index (unset = {ATM.NRLMSIS.ap:g})."),
    Param("epoch", "mission", "datetime", "", None, f"an ISO date-time (UTC) in the years "
          f"[{ATM.EPOCH_YEARS[0]}, {ATM.EPOCH_YEARS[1]}], or \"none\"", _MSIS_ONLY + "the date and time of the "
          f"profile (unset = {ATM.NRLMSIS.epoch}).", optional=True, key_when_unset=False),
    _msis("entry_lat_deg", "deg", -90, 90, "Geographic latitude of the profile (unset = 0)."),
    _msis("entry_lon_deg", "deg", -180, 360, "Geographic longitude of the profile (unset = 0)."),
    Param("n_intervals", "solver", "int", "", REF.N_INTERVALS, "an integer in [10, 200]",
          "Number of multiple-shooting intervals.", lo=10, hi=200, short_label="intervals",
          coord_label="intervals"),
    Param("multistart", "solver", "bool", "", False, "true or false",
          "Whether the solver tried several (3) initial guesses on a cold start and kept "
          "the best."),
    Param("warm_start", "solver", "bool", "", None, "true or false (a fixed value, not an "
          "axis); true is stored as null",
          "Whether a job may start from a solved neighbour's solution (unset: true). "
          "`false`: every job starts cold (with `multistart`, from several guesses), so "
          "its optimum does not depend on the order the study ran in; slower.",
          optional=True, key_when_unset=False, unset_value=True),
    _float("arm_band_deg", "solver", "deg", REF.ARM_BAND_DEG, 0, 52, "Half-width of the band the arm "
           "deflections are held in around the max-L/D shape (mode `max_ld`).", lo_open=True,
           short_label="arm band (deg)", coord_label="arm band"),
    _float("alpha_band_deg", "solver", "deg", REF.ALPHA_BAND_DEG, 0, 20, "Half-width of the angle-of-attack "
           "band around the max-L/D α (mode `max_ld`).", lo_open=True,
           short_label="α band (deg)", coord_label="α band"),
    _float("bank_band_deg", "solver", "deg", REF.BANK_BAND_DEG, 0, 180, "Half-width of the bank-angle band "
           "around 90° (mode `max_ld`).", lo_open=True, short_label="σ band (deg)",
           coord_label="σ band"),
    Param("max_iter", "solver", "int", "", REF.MAX_ITER, "an integer in [1, 100000]",
          "IPOPT iteration limit (not part of the key).", lo=1, hi=100000, in_key=False),
    _float("max_wall_s", "solver", "s", REF.MAX_WALL_S, 0, 86400, "Per-job wall-time limit given to "
           "the solver; the runner kills a worker that overruns it by a margin (not part of "
           "the key).", lo_open=True, in_key=False),
    _float("isp_s", "mission", "s", None, 0, 1000, "Specific impulse of the mission burns: "
           "the gross mass m_entry · exp(dv_mission_mps / (g₀ I_sp)) of every sized run "
           "(`gross_mass_kg`, `propellant_mass_kg`), required by `objective = "
           "\"gross_mass\"` (null: no gross mass).", lo_open=True, optional=True,
           key_when_unset=False, label="I_sp (s)", short_label="I_sp (s)", symbol="I_sp"),
    Param("nlp_solver", "solver", "choice", "", None,
          '"ipopt" or "fatrop" (a fixed value, not an axis); "ipopt" is stored as null',
          "NLP solver: `ipopt` (unset, the general sparse interior-point solver) or "
          "`fatrop` (the structure-exploiting FATROP on the stage-wise form of the same "
          "NLP; a point FATROP fails on is solved by IPOPT and the row's message says so; "
          "docs/model.md, the solver section). Not part of the key: both solve the same "
          "problem.", choices=("ipopt", "fatrop"), optional=True, in_key=False,
          key_when_unset=False, unset_value="ipopt"),
)}
PARAMS.update({p.name: p for name in OPTIMIZABLE for p in _optimize_bounds(PARAMS[name])})
PARAMS["optimize_multistart"] = Param(
    "optimize_multistart", OPTIMIZE_SECTION, "int", "", None, "an integer in [1, 16]",
    "Start designs of the co-design solve (`[optimize] multistart`): the box centre, then "
    "Halton points over the box; the best optimum is kept (null: no [optimize]).",
    lo=1, hi=16, key_when_unset=False)


def _sigma(name, unit, default, what) -> Param:
    lo, hi = SIGMA_RANGES[name]
    return _float(name, "dispersions", unit, default, lo, hi, f"Standard deviation of "
                  f"{what} (0: not dispersed).")


#: The Monte Carlo settings (``[dispersions]`` and ``[guidance]``), in canonical order.
#: A study with ``[dispersions]`` flies ``n`` dispersed copies of every solved design
#: under the guidance law; these values key the samples (``samples.mc_key``), never a job.
MC_PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("n", "dispersions", "int", "", 200, "an integer in [1, 100000]", "Number of "
          "dispersed flights (samples) of every solved design.", lo=1, hi=100000),
    Param("seed", "dispersions", "int", "", 1, f"an integer in [0, {2**31 - 1}]", "Seed of "
          "the draws: sample i of a design is drawn from (seed, i) only, so raising `n` "
          "keeps the first samples.", lo=0, hi=2**31 - 1),
    _sigma("density_bias_sigma", "", 0.15, "the log of the density factor over the whole "
           "flight (log-normal)"),
    _sigma("density_perturbation_sigma", "", 0.10, "the altitude-correlated density "
           "perturbation δ(h) (ρ × factor × exp δ)"),
    _float("density_correlation_km", "dispersions", "km", 8.0, *CORRELATION_RANGE_KM,
           "Correlation length in altitude of the density perturbation."),
    _sigma("entry_fpa_sigma_deg", "deg", 0.05, "the entry flight-path-angle error"),
    _sigma("entry_speed_sigma_mps", "m/s", 5.0, "the entry speed error"),
    _sigma("lift_sigma", "", 0.05, "the relative lift-coefficient error (C_L × (1 + e))"),
    _sigma("drag_sigma", "", 0.05, "the relative drag-coefficient error (C_D × (1 + e))"),
    Param("kind", "guidance", "choice", "", "replan", f"one of {list(GUIDANCE_KINDS)}",
          "Guidance law: `replan` (the optimal-control problem re-solved from the "
          "estimated state every `replan_s`) or `open_loop` (the nominal controls flown "
          "as they are).", choices=GUIDANCE_KINDS),
    _float("replan_s", "guidance", "s", 20.0, 0, 600, "Time between re-plans of `replan` "
           "guidance.", lo_open=True),
    Param("estimate_density", "guidance", "bool", "", False, "true or false", "Whether "
          "`replan` guidance estimates the density factor from the flown drag and "
          "re-plans with it."),
)}


def default(name: str) -> Any:
    """The registry default of parameter ``name`` (KeyError if unknown)."""
    return PARAMS[name].default


#: Job parameters (solver inputs) in canonical order; a band fills two.
JOB_PARAMS: tuple[str, ...] = tuple(c for p in PARAMS.values() for c in p.columns)
#: The parameter a job parameter (column) belongs to.
PARAM_OF: dict[str, Param] = {c: p for p in PARAMS.values() for c in p.columns}
#: Job parameters the key is computed from.
KEY_PARAMS: tuple[str, ...] = tuple(c for c in JOB_PARAMS if PARAM_OF[c].in_key)


def job_params(values: dict[str, Any]) -> dict[str, Any]:
    """Solver parameters (canonical order) from study-level values (a band as a pair)."""
    out = {}
    for name, p in PARAMS.items():
        v = values.get(name, p.default)
        if p.kind == "band":
            lo_col, hi_col = p.columns
            out[lo_col], out[hi_col] = (None, None) if v is None else v
        else:
            out[name] = v
    return out


def key_params(params: dict[str, Any]) -> dict[str, Any]:
    """The part of a job's parameters its key is computed from."""
    out = {}
    for c in KEY_PARAMS:
        v = params.get(c)
        if v is None and not PARAM_OF[c].key_when_unset:
            continue
        out[c] = v
    return out
