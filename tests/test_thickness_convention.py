"""One thickness convention: the model's R is counted vertically; everything measured normal is converted once."""

import math

import numpy as np
import pytest

from granflow import measurements
from granflow.units import vertical_thickness


def test_vertical_thickness_is_normal_over_cosine():
    assert vertical_thickness(10.0, 0.0) == 10.0
    assert vertical_thickness(10.0, 60.0) == pytest.approx(20.0, rel=1e-12)
    np.testing.assert_allclose(vertical_thickness([1.0, 2.0], [22.0, 25.0]),
                               [1 / math.cos(math.radians(22.0)), 2 / math.cos(math.radians(25.0))], rtol=1e-12)
    assert math.isnan(vertical_thickness(math.nan, 20.0))


def test_published_stop_law_points_are_counted_vertically():
    h = np.array([1.0, 5.0, 20.0])  # Forterre & Pouliquen's h, normal to the plane
    law = measurements.sample_stop_law(h)
    np.testing.assert_allclose(law.theta, measurements.stop_angle_law(h))
    np.testing.assert_allclose(law.R, h / np.cos(np.radians(law.theta)), rtol=1e-12)
    assert np.all(law.R > h)


def test_heap_analysis_reports_both_conventions():
    from granflow.dem import analysis

    assert analysis.vertical_thickness is vertical_thickness  # the same, one conversion
