"""``compare`` of two sized studies: the entry mass is compared (B − A equal to a
pandas computation), a percentage is differenced in points and never divided by itself,
and the overlay has one panel per result, its lines coloured by the swept design axis
(one colour per level of it, not one per pair), read back from the figure."""

from __future__ import annotations

import matplotlib.colors as mcolors
import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import compare as C
from tradespace.store import Store
from tradespace.study import loads_study

pytestmark = pytest.mark.end_to_end

TEMPLATE = """name = "{name}"
[vehicle]
mass_model = "sized"
payload_mass_kg = {payload}
[solver]
n_intervals = 10
[grid]
arm_length_m = [3.5, 4.5, 5.5]
nose_radius_m = [0.3, 0.5]
delta_i_target_deg = [5.0, 10.0]
"""


def sized_solve(params, warm=None, *, cache=None):
    """The stand-in with an entry mass of payload / (0.3 − 0.02 (L − 3.5))."""
    out = closed_form_solve(params, warm, cache=cache)
    out.run["entry_mass_kg"] = params["payload_mass_kg"] / (
        0.3 - 0.02 * (params["arm_length_m"] - 3.5))
    return out


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    root = tmp_path_factory.mktemp("sized_compare")
    st = {}
    for tag, payload in (("a", 300.0), ("b", 330.0)):
        st[tag] = loads_study(TEMPLATE.format(name=f"sized_{tag}", payload=payload),
                              f"{tag}.toml")
        run_study(st[tag], Store(root / tag), executor="serial", solver=sized_solve)
    res = C.compare_studies(st["a"], st["b"], root / "a", root / "b", root / "out")
    runs = {t: pd.read_parquet(root / t / f"sized_{t}" / "runs") for t in "ab"}
    on = ["arm_length_m", "nose_radius_m", "delta_i_target_deg"]
    both = runs["a"].merge(runs["b"], on=on, suffixes=("_a", "_b"))
    return root, res, both


def test_entry_mass_compared_and_percentages_in_points(compared):
    root, res, both = compared
    diff = pd.read_csv(root / "out" / "tables" / "differences.csv")
    mass = diff[diff.quantity == "entry_mass_kg"].set_index("key_a")
    assert len(mass) == len(both) == 12
    want = (both.entry_mass_kg_b - both.entry_mass_kg_a).set_axis(both.key_a)
    pd.testing.assert_series_equal(mass["diff"].sort_index(), want.sort_index(),
                                   check_names=False)
    # the payload is 10 % larger: so is every entry mass
    assert (mass.diff_pct.round(9) == 10.0).all()
    summ = pd.read_csv(root / "out" / "tables" / "summary.csv").set_index("quantity")
    assert summ.loc["entry_mass_kg", "median_diff"] == pytest.approx(want.median())
    sav = diff[diff.quantity == "savings_parking_pct"]
    assert sav.diff_pct.isna().all()              # never (B − A)/A of a percentage
    d = both.savings_parking_pct_b - both.savings_parking_pct_a
    assert sorted(sav["diff"]) == pytest.approx(sorted(d))       # B − A in points


def _rgb(c):
    return tuple(round(v, 4) for v in mcolors.to_rgb(c))


def test_overlay_one_panel_per_result_coloured_by_the_design_axis(compared):
    root, res, both = compared
    c = C._compare(res_study(compared, "a"), res_study(compared, "b"),
                   Store(root / "a"), Store(root / "b"))
    assert C.colour_axis(c.pairs, c.m, "delta_i_target_deg") == "arm_length_m"
    fig = C.fig_overlay(c.ra, c.rb, c.pairs, c.m, "A", "B")
    shown = [ax for ax in fig.axes if ax.get_visible()]
    results = C.compared_results(c.ra, c.rb)
    assert [ax.get_title() for ax in shown] == [lab for _, lab, _ in results]
    assert shown[0].get_ylabel() == ""           # the label is the title, not the y axis
    ax = shown[0]
    # 3 arm lengths × 2 nose radii × (A, B) lines; one colour per arm length
    assert len(ax.lines) == 12
    by_colour: dict = {}
    for line in ax.lines:      # ΔV at Δi = 5° (the first x) of each line, by colour
        by_colour.setdefault(_rgb(line.get_color()), set()).add(round(line.get_ydata()[0], 6))
    # the stand-in's ΔV depends on L only here: each colour is one arm length, A and B
    five = both[both.delta_i_target_deg == 5.0]
    want = five.groupby("arm_length_m").dv_total_mps_a.agg(lambda v: {round(x, 6) for x in v})
    assert sorted(map(sorted, by_colour.values())) == sorted(map(sorted, want))
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["A: A", "B: B", "L = 3.5", "L = 4.5", "L = 5.5"]
    import matplotlib.pyplot as plt

    plt.close(fig)


def res_study(compared, tag):
    root, res, _ = compared
    return loads_study((TEMPLATE.format(name=f"sized_{tag}",
                                        payload=300.0 if tag == "a" else 330.0)),
                       f"{tag}.toml")


def test_no_entry_mass_without_a_sized_study():
    a = pd.DataFrame({"mass_model": [None, None]})
    assert C.compared_results(a, a) == C.KEY_RESULTS
    assert C.compared_results(a, pd.DataFrame({"mass_model": ["sized"]}))[-1] == C.ENTRY_MASS
