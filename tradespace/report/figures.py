"""The report's figures of the reference design: ΔV and savings against Δi,
trajectories, heating, loads and controls of the plotted cases, and the re-solved
sensitivity of the paper's points. Drawn from stored results only (runs rows, trajectory
nodes, ``sensitivity.csv``); every figure is saved as PNG and PDF by
:func:`tradespace.report.style.save`. The figures against the swept axes are in
:mod:`tradespace.report.effects`."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..model.aero import ALPHA_BOUNDS_RAD, side_arm_indices
from ..model.constants import DEG, INTERFACE_ALT_M
from .data import StudyData
from .limits import NODE_LIMIT_OF, draw_limits, limit_values
from .paper import PAPER_POINTS, paper_point_for
from .pareto import DV
from .style import CASE_COLORS, COLORS, FULL_WIDTH_IN, PAPER_MARKER, case_color, plt

DI_LABEL = "inclination change Δi (deg)"
TIME_LABEL = "time since entry interface (s)"
#: lowest savings shown; a mission budget far below it is marked, not drawn to scale
SAVINGS_FLOOR = -40.0


def _circular_speed(rows: pd.DataFrame, dv_col: str) -> float:
    """V of the circular orbit a stored pure plane change 2V sin(Δi/2) was computed at."""
    s = 2.0 * np.sin(np.radians(rows.delta_i_deg) / 2.0)
    v = rows[dv_col] / s
    return float(np.nanmedian(v[s > 0]))


def _paper_rows(data: StudyData) -> list[tuple[pd.Series, object]]:
    """The paper's points to draw: only for a study that asks (``[report] compare``)."""
    if data.study.report.get("compare") != "paper":
        return []
    return [(r, p) for _, r in data.reference.iterrows()
            if (p := paper_point_for(r)) is not None]


def _line(style: str, sweep: bool) -> str:
    """A sweep is drawn as lines; a few separate points (e.g. case 2) as markers only."""
    return style if sweep else "none"


def _plane_change_curves(ax, r: pd.DataFrame, xmax: float) -> None:
    """The pure propulsive plane change 2V sin(Δi/2) at 130 km and at the parking
    altitude [km/s], from 0 to ``xmax`` [deg]."""
    xs = np.linspace(0.0, xmax, 200)
    parking = float(r.parking_alt_km.iloc[0])
    sin = 2.0 * np.sin(np.radians(xs) / 2.0)
    ax.plot(xs, _circular_speed(r, "dv_plane_change_mps") * sin / 1e3,
            color=COLORS["pc_interface"], lw=1.4, label="pure plane change at 130 km")
    ax.plot(xs, _circular_speed(r, "dv_plane_change_parking_mps") * sin / 1e3,
            color=COLORS["pc_parking"], lw=1.4, ls="-.",
            label=f"pure plane change at {parking:g} km (parking orbit)")


def _dv_panel(ax, data: StudyData, r: pd.DataFrame, sweep: bool) -> None:
    """ΔV [km/s] against Δi: the plane changes, the range over the designs, the
    reference design's total and its parts, the mission budget and the paper's points."""
    x = r.delta_i_deg.to_numpy()
    xmax = float(np.nanmax(x)) * 1.04
    parking = float(r.parking_alt_km.iloc[0])
    msz = 4.0 if sweep else 7.0
    _plane_change_curves(ax, r, xmax)
    if data.has_designs:
        band = data.ok.groupby("case").agg(lo=(DV, "min"), hi=(DV, "max"),
                                           di=("delta_i_deg", "mean"), n=(DV, "size"))
        ax.fill_between(band.di, band.lo / 1e3, band.hi / 1e3, color="#999999", alpha=0.25,
                        lw=0, label=f"skip-entry total, range over {len(data.designs)} designs")
    ax.plot(x, r.dv_total_mps / 1e3, marker="o", ls=_line("-", sweep), color=COLORS["total"],
            lw=2.0, ms=msz + 0.5, label="skip entry: total (de-orbit + re-circ.)", zorder=5)
    ax.plot(x, r.dv_deorbit_mps / 1e3, marker="s", ls=_line("--", sweep),
            color=COLORS["deorbit"], ms=msz, label="skip entry: de-orbit part")
    ax.plot(x, r.dv_recirc_mps / 1e3, marker="^", ls=_line("--", sweep),
            color=COLORS["recirc"], ms=msz, label="skip entry: re-circularisation part")
    if r.dv_mission_mps.notna().any():
        ax.plot(x, r.dv_mission_mps / 1e3, marker="d", ls=_line(":", sweep),
                color=COLORS["mission"], ms=msz,
                label=f"skip entry: mission budget ({parking:g} km → skip → {parking:g} km)")
    pr = [(row, p) for row, p in _paper_rows(data) if p.dv_total_mps is not None]
    if pr:
        ax.scatter([row.delta_i_deg for row, _ in pr], [p.dv_total_mps / 1e3 for _, p in pr],
                   label="skip-entry total, Brown & Chou (paper)", **PAPER_MARKER)
    ax.set_ylabel("ΔV (km/s)")
    ax.set_ylim(bottom=0)
    ax.set_xlim(0, xmax)
    ax.legend(loc="upper left")
    title = f"ΔV vs Δi — {data.study.name}"
    if data.has_designs:
        title += f" (lines: {data.design_label(data.reference_design, short=True)})"
    ax.set_title(title)


def _savings_panel(ax, data: StudyData, r: pd.DataFrame, sweep: bool) -> None:
    """The savings [%] against both plane changes and of the mission budget (below
    :data:`SAVINGS_FLOOR` marked, not drawn to scale), and the paper's savings."""
    x = r.delta_i_deg.to_numpy()
    parking = float(r.parking_alt_km.iloc[0])
    msz = 4.0 if sweep else 7.0
    ax.plot(x, r.savings_pct, marker="o", ls=_line("-", sweep), color=COLORS["pc_interface"],
            ms=msz, label="vs pure plane change at 130 km")
    ax.plot(x, r.savings_parking_pct, marker="s", ls=_line("-.", sweep),
            color=COLORS["pc_parking"], ms=msz, label=f"vs pure plane change at {parking:g} km")
    low = False
    if r.savings_mission_pct.notna().any():
        sm = r.savings_mission_pct.to_numpy()
        off = sm < SAVINGS_FLOOR
        low = bool(off.any())
        ax.plot(x, np.where(off, np.nan, sm), marker="d", ls=_line(":", sweep),
                color=COLORS["mission"], ms=msz,
                label=f"mission budget vs plane change at {parking:g} km")
        if low:
            ax.plot(x[off], np.full(off.sum(), SAVINGS_FLOOR), "v", color=COLORS["mission"],
                    ms=5, label=f"mission budget: below {SAVINGS_FLOOR:g} % (off scale)")
    pts = [(row.delta_i_deg, p.savings_pct if p.case == 1 else p.savings_from_dv_pct)
           for row, p in _paper_rows(data)]
    if pts:
        ax.scatter(*zip(*pts, strict=True), label="Brown & Chou (paper)", **PAPER_MARKER)
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_ylabel("ΔV saving (%)")
    ax.set_xlabel(DI_LABEL)
    if low:
        ax.set_ylim(bottom=SAVINGS_FLOOR - 4)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=2)


def fig_dv(data: StudyData):
    """The paper's Fig. 2 analogue: ΔV against Δi (above) and the savings (below) of the
    reference design."""
    r = data.reference
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.6, 8.2), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 2]})
    sweep = len(r) >= 4
    _dv_panel(ax, data, r, sweep)
    _savings_panel(ax2, data, r, sweep)
    return fig


def _traj(data: StudyData):
    """(label, colour, runs row, nodes) of every plotted case that has a trajectory."""
    out = []
    for i, (_, row) in enumerate(data.case_rows().iterrows()):
        t = data.trajectories.get(row.key)
        if t is None or t.empty:
            continue
        out.append((data.case_label(row.case), case_color(i), row, t))
    return out


def _no_trajectories(fig, ax):
    ax.text(0.5, 0.5, "no stored trajectories for these runs", ha="center", va="center",
            transform=ax.transAxes)
    return fig


def fig_trajectories(data: StudyData):
    cases = _traj(data)
    fig, axs = plt.subplots(2, 2, figsize=(FULL_WIDTH_IN, 7.2))
    (a_alt, a_gt), (a_v, a_fpa) = axs
    if not cases:
        return _no_trajectories(fig, a_alt)
    band = None
    for label, c, row, t in cases:
        a_alt.plot(t.t_s, t.alt_km, color=c, label=label)
        a_gt.plot(t.lon_deg, t.lat_deg, color=c, label=label)
        a_gt.plot(t.lon_deg.iloc[0], t.lat_deg.iloc[0], "o", color=c, ms=5)
        a_gt.plot(t.lon_deg.iloc[-1], t.lat_deg.iloc[-1], "s", color=c, ms=5)
        a_v.plot(t.t_s, t.speed_mps / 1e3, color=c, label=label)
        a_fpa.plot(t.t_s, t.fpa_deg, color=c, label=label)
        lo, hi = row.get("mid_alt_min_km"), row.get("mid_alt_max_km")
        if lo is not None and not (isinstance(lo, float) and math.isnan(lo)):
            band = (lo, hi)
            mid = len(t) // 2
            a_alt.plot(t.t_s.iloc[mid], t.alt_km.iloc[mid], "D", color=c, ms=5)
    h_if = INTERFACE_ALT_M / 1e3
    a_alt.axhline(h_if, color="gray", ls=":", lw=1.0, label=f"entry/exit interface {h_if:g} km")
    if band is not None:
        a_alt.axhspan(*band, color="gray", alpha=0.18, lw=0,
                      label=f"midpoint band {band[0]:g}–{band[1]:g} km (◆ middle node)")
    a_alt.set_ylabel("altitude (km)")
    a_alt.set_xlabel(TIME_LABEL)
    a_alt.set_title("altitude")
    handles, labels = a_alt.get_legend_handles_labels()  # below: the panels are full
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 3))
    a_gt.set_xlabel("longitude (deg)")
    a_gt.set_ylabel("latitude (deg)")
    a_gt.set_title("ground track (● entry, ■ exit)")
    a_v.set_ylabel("Earth-relative speed (km/s)")
    a_v.set_xlabel(TIME_LABEL)
    a_v.set_title("speed")
    a_fpa.axhline(0.0, color="black", lw=0.7)
    a_fpa.set_ylabel("flight-path angle γ (deg)")
    a_fpa.set_xlabel(TIME_LABEL)
    a_fpa.set_title("flight-path angle")
    fig.suptitle(f"Skip trajectories — {data.study.name}"
                 + (f" ({data.design_label(data.reference_design, short=True)})"
                    if data.has_designs else ""))
    return fig


def fig_heating(data: StudyData):
    cases = _traj(data)
    fig, ax = plt.subplots(figsize=(7.6, 4.6))
    if not cases:
        return _no_trajectories(fig, ax)
    for label, c, row, t in cases:
        ax.plot(t.t_s, t.heat_rate_w_cm2, color=c,
                label=f"{label}: peak {row.peak_heat_rate_w_cm2:.1f} W/cm², "
                      f"heat load {row.heat_load_kj_cm2:.1f} kJ/cm²")
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("stagnation-point heat rate $\\dot q$ (W/cm²)")
    rn = float(cases[0][2].nose_radius_m)
    ax.set_title(f"Sutton–Graves convective heating, r_n = {rn:g} m — {data.study.name}")
    rows = pd.DataFrame([row for _, _, row, _ in cases])
    draw_limits(ax, rows, "heat_rate_w_cm2", node_column=True)
    top = _top(cases, rows, "heat_rate_w_cm2")
    ax.set_ylim(0, 1.12 * top + 0.06 * top * len(cases))  # head-room for the legend
    ax.legend(loc="upper right")
    return fig


def _top(cases, rows: pd.DataFrame, col: str) -> float:
    """The largest value of trajectory column ``col`` over the cases, or of the limit
    on it drawn for their runs (so the limit line is in view)."""
    top = max(float(np.nanmax(t[col])) for _, _, _, t in cases)
    spec = NODE_LIMIT_OF.get(col)
    return max([top, *(limit_values(rows, spec) if spec else [])])


def fig_loads(data: StudyData):
    cases = _traj(data)
    fig, (aq, an) = plt.subplots(1, 2, figsize=(FULL_WIDTH_IN, 4.0))
    if not cases:
        return _no_trajectories(fig, aq)
    for label, c, row, t in cases:
        aq.plot(t.t_s, t.dynamic_pressure_kpa, color=c, label=f"{label} (max {row.peak_dynamic_pressure_kpa:.2f} kPa)")
        an.plot(t.t_s, t.load_factor_g, color=c, label=f"{label} (max {row.peak_load_factor_g:.2f} g)")
    aq.set_ylabel("dynamic pressure ½ρV² (kPa)")
    an.set_ylabel("load factor n = |L, D, Y| / (m g₀) (g)")
    rows = pd.DataFrame([row for _, _, row, _ in cases])
    for a, title, col in ((aq, "dynamic pressure", "dynamic_pressure_kpa"), (an, "load factor", "load_factor_g")):
        draw_limits(a, rows, col, node_column=True)
        top = _top(cases, rows, col)
        a.set_xlabel(TIME_LABEL)
        a.set_ylim(0, 1.12 * top + 0.06 * top * len(cases))
        a.set_title(title)
        a.legend(loc="upper right")
    fig.suptitle(f"Loads — {data.study.name}")
    return fig


def _steps(t: np.ndarray, v: np.ndarray):
    """Piecewise-constant controls: the value at node k holds on [t_k, t_k+1)."""
    v = np.asarray(v, dtype=float)
    vv = v.copy()
    if len(vv) >= 2 and np.isnan(vv[-1]):
        vv[-1] = vv[-2]
    return t, vv


_ARM_STYLES = ("-", "--", ":", "-.")


def _control_limits(row) -> tuple[tuple[float, float], tuple[float, float]]:
    """(α, σ) bounds of the solve that produced ``row`` [deg]: the control box of problem
    (28), narrowed to the bands around α ≈ 9°, σ ≈ 90° in max-L/D mode."""
    from ..ocp.skip import ControlBands, SkipBoxes

    a_lo, a_hi = (b / DEG for b in ALPHA_BOUNDS_RAD)
    s_lo, s_hi = SkipBoxes().bank_deg
    if row.get("mode") == "max_ld":
        cb = ControlBands()
        da = row.get("alpha_band_deg", cb.alpha_deg)
        ds = row.get("bank_band_deg", cb.bank_deg)
        a_lo, a_hi = max(a_lo, cb.alpha_center_deg - da), min(a_hi, cb.alpha_center_deg + da)
        s_lo, s_hi = max(s_lo, cb.bank_center_deg - ds), min(s_hi, cb.bank_center_deg + ds)
    return (a_lo, a_hi), (s_lo, s_hi)


def fig_controls(data: StudyData):
    cases = _traj(data)
    n = max(len(cases), 1)
    fig, axs = plt.subplots(3, n, figsize=(min(max(2.3 * n + 1.0, 6.5), FULL_WIDTH_IN), 8.0),
                            sharey="row",
                            squeeze=False)
    if not cases:
        return _no_trajectories(fig, axs[0, 0])
    for j, (label, _, row, t) in enumerate(cases):
        tt = t.t_s.to_numpy()
        n_arms = int(row.n_arms)
        cmap = plt.get_cmap("tab10" if n_arms <= 10 else "tab20")
        side = set(side_arm_indices(n_arms)) if n_arms >= 3 else set()
        for k in range(1, n_arms + 1):
            col = f"arm{k}_deg"
            if col in t:
                axs[0, j].step(*_steps(tt, t[col]), where="post", color=cmap(k - 1),
                               lw=1.6 - 0.08 * (k - 1), ls=_ARM_STYLES[(k - 1) % 4],
                               label=f"arm {k}" + (" (side)" if k - 1 in side else ""))
        axs[1, j].step(*_steps(tt, t.alpha_deg), where="post", color="black", lw=1.4)
        axs[2, j].step(*_steps(tt, t.bank_deg), where="post", color="black", lw=1.4)
        for ax, (lo, hi) in zip(axs[1:, j], _control_limits(row), strict=True):
            for v in (lo, hi):
                ax.axhline(v, color="gray", ls="--", lw=0.9,
                           label="bounds of the solve" if v == lo else None)
        axs[0, j].set_title(label)
        # narrow columns get a short label (the long ones would collide)
        axs[2, j].set_xlabel(TIME_LABEL if n <= 2 else "time since entry (s)" if n <= 4
                             else "time (s)")
    axs[0, 0].set_ylabel("arm deflection u_j (deg)")
    axs[1, 0].set_ylabel("angle of attack α (deg)")
    axs[2, 0].set_ylabel("bank angle σ (deg)")
    handles, labels = axs[0, 0].get_legend_handles_labels()
    hb, lb = axs[1, 0].get_legend_handles_labels()
    labels = labels + [x.replace(" of the solve", " of α, σ") for x in lb]
    fig.legend(handles + hb, labels, loc="outside lower center", ncol=min(len(labels), 5))
    fig.suptitle(f"Controls (piecewise constant per interval) — {data.study.name}"
                 + (f" ({data.design_label(data.reference_design, short=True)})"
                    if data.has_designs else ""))
    return fig


#: variants left out of the sensitivity figure (off scale; they are in its tables)
SENS_FIGURE_EXCLUDE = ("paper_literal",)


def fig_sensitivity(sens: pd.DataFrame):
    metrics = (("savings_parking_pct", "ΔV saving vs plane change at 500 km (%)"),
               ("peak_dynamic_pressure_kpa", "max-Q (kPa)"), ("peak_load_factor_g", "n_max (g)"),
               ("peak_heat_rate_w_cm2", "peak heat rate $\\dot q_{max}$ (W/cm²)"),
               ("heat_load_kj_cm2", "heat load (kJ/cm²)"), ("duration_s", "skip duration (s)"))
    fig, axs = plt.subplots(2, 3, figsize=(FULL_WIDTH_IN, 7.4))
    variants = [v for v in dict.fromkeys(sens.variant) if v not in SENS_FIGURE_EXCLUDE]
    colors = [c for c in CASE_COLORS if c != "#000000"]
    paper = {p.delta_i_deg: p for p in PAPER_POINTS}
    markers = "osd^vP<>X"
    for ax, (col, label) in zip(axs.flat, metrics, strict=True):
        for i, v in enumerate(variants):
            g = sens[sens.variant == v].sort_values("delta_i_target_deg")
            ax.plot(g.delta_i_target_deg, g[col], marker=markers[i % len(markers)],
                    color="black" if v == "baseline" else colors[(i - 1) % len(colors)],
                    lw=2.2 if v == "baseline" else 1.3, ms=4, label=v,
                    zorder=4 if v == "baseline" else 3)
        dis = sorted(set(sens.delta_i_target_deg))
        pts = []
        for di in dis:
            p = paper.get(float(di))
            if p is None:
                continue
            pv = (p.savings_pct if p.case == 1 else p.savings_from_dv_pct) \
                if col == "savings_parking_pct" else p.table3.get(col)
            if pv is not None:
                pts.append((di, pv))
        if pts:
            ax.scatter(*zip(*pts, strict=True), label="Brown & Chou (paper)", **PAPER_MARKER)
        ax.set_xlabel(DI_LABEL)
        ax.set_ylabel(label)
    handles, labels = axs.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", title="model variant",
               ncol=min(len(labels), 4))
    fig.suptitle("Which modelling choice moves the results: re-solved paper points "
                 "(sensitivity.csv)")
    return fig
