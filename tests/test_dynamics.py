"""A grain's cycles and the layer rules, checked against the closed-form angles."""

import math

import numpy as np
import pytest

from granflow import critical_angles, theta_ero, theta_sed
from granflow.cli import main
from granflow.dynamics import ERODING, STATIONARY, STOPPED, grain_cycles, layer_evolution


def test_grain_at_the_fixed_point_stays_there():
    tr = grain_cycles(25.0, 5.0)
    assert not tr.stopped
    np.testing.assert_allclose(tr.energies, tr.limit, rtol=1e-12)
    assert tr.limit == pytest.approx(tr.alpha * tr.gain / (1 - tr.alpha), rel=1e-14)


def test_fate_near_the_fixed_point_matches_theta_sed_on_a_grid():
    for r in (1.0, 2.0, 3.5, 5.0, 10.0, 40.0):
        sed = theta_sed(r)
        for offset in (-1.0, -0.2, -0.02, 0.02, 0.2, 1.0):
            theta = sed + offset
            tr = grain_cycles(theta, r, 0.0, max_cycles=1)
            start = 0.999 * tr.limit if tr.limit > 0 else 0.0  # just below the fixed point
            tr = grain_cycles(theta, r, start, max_cycles=500)
            assert tr.stopped == (offset < 0), (r, offset)


def test_convergence_ratio_is_alpha():
    tr = grain_cycles(24.0, 3.0, 2.0, max_cycles=30, rtol=0.0)
    deviations = tr.energies - tr.limit
    np.testing.assert_allclose(deviations[1:] / deviations[:-1], tr.alpha, rtol=1e-9)


def test_grain_below_theta_sed_from_above_the_barrier_stops_after_some_cycles():
    tr = grain_cycles(theta_sed(5.0) - 0.3, 5.0, 2.0)
    assert tr.stopped and tr.stop_cycle > 3 and tr.energies[-1] < tr.barrier


def test_grain_that_cannot_carry_any_energy_stops_at_once():
    tr = grain_cycles(40.0, 0.3, 5.0)  # N_flu < a
    assert tr.alpha < 0 and math.isnan(tr.limit)
    # it clears the tiny barrier once, the cascade leaves it nothing, and it stops at the next cycle
    assert tr.stopped and tr.stop_cycle == 1 and tr.energies[1] == 0.0


def test_array_input_gives_one_trajectory_each():
    trs = grain_cycles([21.0, 25.0, 30.0], 5.0)
    assert [t.theta for t in trs] == [21.0, 25.0, 30.0]
    trs = grain_cycles(25.0, [2.0, 5.0])
    assert len(trs) == 2


def test_sedimentation_front_stops_the_whole_plane_layer():
    # Paper: on the glued plane, just below theta_sed(R0) the layer does not thin by one layer only; the
    # front runs up through it and everything stops, so the stop angle is theta_sed(R0).
    for r0 in (2, 5, 10, 20):
        h = layer_evolution(theta_sed(r0) - 1e-6, r0, erodible=False)
        assert h.state == STOPPED and list(h.thicknesses) == list(range(r0, -1, -1))
        assert layer_evolution(theta_sed(r0) + 1e-6, r0, erodible=False).state == STATIONARY


def test_plane_never_grows_and_heap_erodes_to_the_limit():
    for theta in np.linspace(15.0, 60.0, 19):
        for r0 in (1, 3, 8):
            h = layer_evolution(theta, r0, erodible=False)
            assert np.all(np.diff(h.thicknesses) <= 0)
    h = layer_evolution(theta_ero(5.0) + 0.5, 5, erodible=True, max_thickness=40)
    assert h.state == ERODING and h.final_thickness == 40 and np.all(np.diff(h.thicknesses) == 1)


def test_layer_rules_end_in_bounded_steps_in_every_regime():
    for theta in np.linspace(10.0, 60.0, 26):
        for r0 in (0, 1, 4, 15):
            h = layer_evolution(theta, r0, max_thickness=60)
            assert len(h.thicknesses) <= 61
            sed, ero = critical_angles(float(h.final_thickness))
            if h.state == STATIONARY:
                assert sed <= theta <= ero
            elif h.state == STOPPED:
                assert h.final_thickness == 0


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: layer_evolution(25.0, -1), r"initial_thickness = -1 must be >= 0"),
        (lambda: layer_evolution(25.0, 2.5), r"initial_thickness = 2.5 must be a whole number"),
        (lambda: layer_evolution(25.0, 3, max_thickness=0), r"max_thickness = 0 must be > 0"),
        (lambda: layer_evolution(25.0, 30, max_thickness=10), r"exceeds max_thickness"),
        (lambda: layer_evolution(95.0, 3), r"theta = 95"),
        (lambda: grain_cycles(25.0, -2.0), r"thickness R = -2"),
        (lambda: grain_cycles(25.0, 2.0, -1.0), r"initial_energy = -1.0 must be finite and >= 0"),
        (lambda: grain_cycles(25.0, 2.0, max_cycles=0), r"max_cycles = 0 must be an integer >= 1"),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_cli_grain_and_layer(capsys):
    assert main(["layer", "--theta", "30", "--R0", "5", "--max-thickness", "12", "--format", "json"]) == 0
    out = capsys.readouterr().out
    assert '"state": "eroding"' in out and '"final_R": 12' in out
    assert main(["layer", "--theta", "30", "--R0", "5", "--substrate", "glued"]) == 0
    assert "stationary at R = 5" in capsys.readouterr().err
    assert main(["grain", "--theta", "20.5", "--R", "5", "--energy", "1.0", "--format", "csv"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("cycle,energy") and "stopped at cycle" in captured.err
    assert main(["layer", "--theta", "25", "--R0", "2.5"]) == 2
    assert "not a whole number" in capsys.readouterr().err
