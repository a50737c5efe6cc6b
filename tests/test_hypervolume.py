"""The exact hypervolume of tradespace.pipeline.refine with a reference point whose
coordinates differ (the refinement rule's own point is symmetric, (1.1, 1.1), so a
mix-up of the two coordinates shows only here). Areas computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from tradespace.pipeline import refine as R

pytestmark = pytest.mark.closed_form


def test_two_point_staircase_under_an_asymmetric_reference():
    # (1, 3) and (2, 2) under (5, 4): the strip [1, 2) × [3, 4) has area 1·1, the
    # strip [2, 5) × [2, 4) area 3·2: 7 in all.
    Y = np.array([[1.0, 3.0], [2.0, 2.0]])
    assert R.hypervolume_2d(Y, (5.0, 4.0)) == pytest.approx(7.0, abs=1e-12)
    assert R.hypervolume(Y, np.array([5.0, 4.0])) == pytest.approx(7.0, abs=1e-12)
    # swapped reference (4, 5): [1, 2) × [3, 5) = 2, [2, 4) × [2, 5) = 6: 8
    assert R.hypervolume_2d(Y, (4.0, 5.0)) == pytest.approx(8.0, abs=1e-12)


def test_one_point_is_its_box():
    # (0.5, 0.25) under (2, 10): (2 − 0.5)·(10 − 0.25) = 1.5·9.75 = 14.625
    assert R.hypervolume_2d(np.array([[0.5, 0.25]]), (2.0, 10.0)) == pytest.approx(14.625)
