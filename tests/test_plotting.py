"""Figures read back: each plot function's artists hold the model's numbers and say what they show."""

import io
import math

import numpy as np
import pytest

from granflow import ModelParameters, critical_angles, measurements, plotting, theta_sed
from granflow.dynamics import layer_evolution
from granflow.fitting import fit


def grains(n=200, top=10.0, fastest=0.3, seed=1):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, top, n) * 1e-3
    return {"x": rng.uniform(0.0, 20.0, n) * 1e-3, "y": rng.uniform(0.0, 5.0, n) * 1e-3, "z": z,
            "vx": fastest * z / z.max(), "vy": np.zeros(n), "vz": np.zeros(n)}


def test_snapshot_colour_bar_gets_an_arrow_only_when_grains_are_faster_than_its_top():
    cols = grains(fastest=0.3)
    assert plotting.plot_grain_snapshot(cols, vmax=0.25).collections[0].colorbar.extend == "max"
    assert plotting.plot_grain_snapshot(cols, vmax=0.5).collections[0].colorbar.extend == "neither"
    assert plotting.plot_grain_snapshot(cols).collections[0].colorbar.extend == "neither"


def test_snapshot_figure_fits_the_grains_and_keeps_its_labels_on_the_canvas():
    for top in (5.0, 40.0):
        cols = grains(top=top)
        fig, ax, cax = plotting.snapshot_figure(cols)
        plotting.plot_grain_snapshot(cols, ax=ax, cax=cax)
        fig.savefig(io.BytesIO(), format="png", dpi=150)
        box, bar = ax.get_position(), cax.get_position()
        # equal aspect with no box left over: the axes keep the place given (1 % for rounding)
        placed = ax.get_position(original=True)
        assert box.width == pytest.approx(placed.width, rel=0.02) and box.height == pytest.approx(placed.height, rel=0.02)
        # the canvas outside the axes is the labels' room (default margins: 0.75 + 1.2 in, 0.6 + 0.35 in)
        width, height = fig.get_size_inches()
        assert box.width * width == pytest.approx(width - 1.95, rel=0.02)
        assert box.height * height == pytest.approx(height - 0.95, rel=0.02)
        # every label and tick stays on the canvas
        tight = fig.get_tightbbox()
        assert tight.x0 >= 0 and tight.y0 >= 0 and tight.x1 <= fig.get_figwidth() and tight.y1 <= fig.get_figheight()


def test_phase_diagram_labels_the_r_equals_one_guide():
    ax = plotting.plot_phase_diagram()
    guide = [line for line in ax.get_lines() if list(line.get_xdata()) == [1.0, 1.0]]
    assert len(guide) == 1 and guide[0].get_label() == plotting.R_ONE_LABEL
    assert plotting.R_ONE_LABEL in [t.get_text() for t in ax.get_legend().get_texts()]


def test_fit_curves_are_the_fit_s_critical_angles_and_mark_a_bound():
    p = ModelParameters()
    r = np.array([1.5, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0])
    data = measurements.make(theta_sed(r, p) + 0.01 * np.sin(r), r, "stop", 0.1)
    res = fit(data, ("xi", "D"), p)
    grid = np.linspace(0.5, 30.0, 50)
    sed_line, ero_line = plotting.plot_fit_curves(res, grid)
    sed, ero = critical_angles(grid, res.params)
    np.testing.assert_array_equal(sed_line.get_ydata(), sed)
    np.testing.assert_array_equal(ero_line.get_ydata(), ero)
    assert "at its bound" not in sed_line.get_label() and sed_line.get_label() != ero_line.get_label()
    bounded = type(res)(**{**res.__dict__, "at_bound": ("D",)})
    assert plotting.fit_label(bounded, "sed").endswith(f"D={res.values['D']:.2f} (at its bound)")


def test_velocity_profile_tangent_and_rule_label():
    depth = np.arange(0.25, 12.0, 0.5)
    velocity = 0.2 * np.exp(-depth / 2.0)
    crossover = {"thickness": 2.25, "steepest": 0.25, "steepest_velocity": 0.18, "inflection": math.nan}
    ax = plotting.plot_velocity_profile(depth, velocity, crossover)
    tangent = next(line for line in ax.get_lines() if line.get_gid() == "crossover tangent")
    assert list(tangent.get_xdata()) == [0.18, 0.0] and list(tangent.get_ydata()) == [0.25, 2.25]
    assert "no inflection point" in ax.get_title()
    assert not any("inflection" in line.get_label() for line in ax.get_lines())
    # with an inflection point at the steepest point, the rule says so and the point is drawn
    ax = plotting.plot_velocity_profile(depth, velocity, {**crossover, "steepest": 3.0, "inflection": 3.1})
    assert ax.get_title() == "tangent at the steepest point, the inflection point (depth 3.00 d)"
    assert "inflection point" in [line.get_label() for line in ax.get_lines()]
    assert plotting.crossover_rule({"steepest": 1.0, "inflection": 4.0}) == \
        "tangent at the steepest point (depth 1.00 d); inflection point at 4.00 d"


def test_layer_history_end_markers_are_drawn_and_explained():
    p = ModelParameters()
    stopped = layer_evolution(theta_sed(6.0, p) - 0.1, 6, p, erodible=False)
    assert stopped.state == "stopped"
    ax = plotting.plot_layer_histories([stopped, layer_evolution(25.0, 4, p)])
    ends = [line for line in ax.get_lines() if line.get_gid() == "layer end: stopped"]
    assert len(ends) == 1 and list(ends[0].get_xdata()) == [0.0] and not ends[0].get_clip_on()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["layer ends stopped", "layer ends stationary"]
    arrow = ax.texts[0]
    assert arrow.arrow_patch.shrinkB > 0 and ends[0].get_zorder() > arrow.get_zorder()


def test_box_length_study_scales_to_usable_points_and_names_the_one_it_clips():
    def point(length, theta, surface, usable, geometry="wedge"):
        return {"geometry": geometry, "length": length, "theta": theta, "theta_err": 0.5, "surface": surface,
                "surface_err": 0.1, "n_seeds": 2, "usable": usable}

    points = [point(30.0, 38.6, 24.5, False, "box"), point(60.0, 25.0, 24.0, True), point(120.0, 23.0, 22.5, True)]
    ax = plotting.plot_box_length_study(points)
    low, high = ax.get_ylim()
    # Usable span 22.4 (22.5 - 0.1) to 25.5 (25.0 + 0.5): padded by 0.1 of it plus 0.5 deg.
    assert (low, high) == pytest.approx((22.4 - 0.81, 25.5 + 0.81))
    notes = [t.get_text() for t in ax.texts]
    assert "↑ L = 30 d: theta 38.6°" in notes and not any("surface 24.5" in n for n in notes)  # 24.5 lies inside


def test_box_length_study_draws_the_finite_size_fits_and_dots_their_extrapolation():
    points = [{"geometry": "wedge", "length": L, "theta": 20.5 + 300.0 / L, "theta_err": 0.3, "surface": 21.5 + 120.0 / L,
               "surface_err": 0.1, "n_seeds": 2, "usable": True} for L in (60.0, 120.0, 240.0)]
    points.append(points[-1] | {"length": 360.0, "usable": False})
    points.append(points[0] | {"geometry": "box", "length": 480.0})  # another geometry's box: not the fit's
    fits = [{"key": "theta", "geometry": "wedge", "lengths": (60.0, 120.0, 240.0), "theta_inf": 20.5,
             "theta_inf_err": 0.4, "A": 300.0},
            {"key": "surface", "geometry": "wedge", "lengths": (60.0, 120.0, 240.0), "theta_inf": 21.5,
             "theta_inf_err": 0.1, "A": 120.0}]
    ax = plotting.plot_box_length_study(points, fits=fits)
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    dotted = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
    assert len(dashed) == len(dotted) == 2
    assert (dashed[0].get_xdata()[0], dashed[0].get_xdata()[-1]) == (60.0, 240.0)
    x, y = dotted[0].get_xdata(), dotted[0].get_ydata()
    assert (x[0], x[-1]) == (240.0, 360.0) and y[-1] == pytest.approx(20.5 + 300.0 / 360.0)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "reduced heap, interface fit θ_∞ + A/L: θ_∞ = 20.5 ± 0.4°" in labels
    assert "reduced heap, surface fit θ_∞ + A/L: θ_∞ = 21.5 ± 0.1°" in labels
