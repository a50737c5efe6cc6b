"""The paper's published values (Brown & Chou; ``docs/validation.md`` §D) and
which stored runs they compare with."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..model.constants import PARKING_ALT_M
from ..study.parameters import default

#: Table 3 columns of the runs table, in the paper's order.
TABLE3_COLUMNS = ("peak_dynamic_pressure_kpa", "peak_load_factor_g", "peak_heat_rate_w_cm2", "heat_load_kj_cm2", "duration_s")

#: The paper's Table 2 vehicle (the design its results are for): the registry's reference
#: vehicle, which is the default of every study (docs/model.md §2).
PAPER_VEHICLE = {n: default(n) for n in ("n_arms", "arm_length_m", "nose_radius_m", "mass_kg")}
#: The parking orbit the paper's pure plane change is quoted at [km].
PAPER_PARKING_ALT_KM = PARKING_ALT_M / 1e3


@dataclass(frozen=True)
class PaperPoint:
    """One Δi of the paper's results."""

    delta_i_deg: float
    case: int                      # 1: max-L/D constrained sweep; 2: midpoint band 50–60 km
    table3: dict[str, float]
    savings_pct: float | None = None          # as stated in the text
    dv_total_mps: float | None = None         # case 2 only
    dv_plane_change_parking_mps: float | None = None  # case 2 only (500 km)
    notes: dict[str, str] = field(default_factory=dict)

    @property
    def savings_from_dv_pct(self) -> float | None:
        """Savings implied by the paper's own ΔV numbers (case 2)."""
        if self.dv_total_mps is None or self.dv_plane_change_parking_mps is None:
            return None
        return 100.0 * (1.0 - self.dv_total_mps / self.dv_plane_change_parking_mps)


def _t3(*values) -> dict[str, float]:
    return dict(zip(TABLE3_COLUMNS, values, strict=True))


PAPER_POINTS: tuple[PaperPoint, ...] = (
    PaperPoint(5.0, 1, _t3(0.685, 0.157, 54.76, 20.77, 802.0), savings_pct=24.0),
    PaperPoint(10.0, 1, _t3(2.292, 0.524, 101.76, 22.31, 590.7), savings_pct=36.0),
    PaperPoint(15.0, 1, _t3(5.291, 1.210, 150.97, 20.87, 441.9), savings_pct=37.0),
    PaperPoint(18.0, 1, _t3(7.143, 1.633, 176.30, 21.28, 409.21), savings_pct=38.0),
    PaperPoint(28.5, 2, _t3(15.771, 2.737, 236.57, 31.30, 380.77), savings_pct=40.0,
               dv_total_mps=2236.0, dv_plane_change_parking_mps=3730.0,
               notes={"delta_i": "the text gives both 28.4° and 28.5° for this transfer"}),
    PaperPoint(47.1, 2, _t3(33.306, 5.751, 335.51, 33.30, 304.56), savings_pct=40.0,
               dv_total_mps=3540.0, dv_plane_change_parking_mps=6080.0),
)

PAPER_SOURCE = ("Brown & Chou, shape-morphing aeroshell for skip-entry plane change: §IV text "
                "(savings, case-2 ΔV) and Table 3 (`docs/validation.md` §D)")


def _close(a, b, tol=1e-6) -> bool:
    try:
        return math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=tol)
    except (TypeError, ValueError):
        return False


def is_paper_vehicle(row) -> bool:
    return all(_close(row.get(k), v, 1e-9) for k, v in PAPER_VEHICLE.items())


def paper_point_for(row) -> PaperPoint | None:
    """The paper's point a runs row compares with: same Δi target, the Table 2 vehicle,
    and the same case (a midpoint altitude band for case 2, none for case 1)."""
    if not is_paper_vehicle(row):
        return None
    di = row.get("delta_i_target_deg")
    lo = row.get("mid_alt_min_km")
    banded = lo is not None and not (isinstance(lo, float) and math.isnan(lo))
    for p in PAPER_POINTS:
        if _close(di, p.delta_i_deg) and banded == (p.case == 2):
            return p
    return None
