"""One rule for bad input in the array API: NaN in -> NaN out; values that are not numbers are refused by name."""

import math

import numpy as np
import pytest

from granflow import (
    ModelParameters,
    Regime,
    barrier_energy,
    critical_angle,
    critical_angles,
    kinetic_gain,
    n_flu,
    regime,
    theta_sed,
)
from granflow.dynamics import MAX_LAYERS, grain_cycles, layer_evolution

NAN = float("nan")


def test_regime_nan_in_nan_out():
    # before: regime(nan, 5) said stationary and regime(25, nan) sedimentation
    assert math.isnan(regime(NAN, 5.0)) and math.isnan(regime(25.0, NAN))
    codes = regime([20.0, NAN, 30.0, 22.0], [5.0, 5.0, NAN, 5.0])
    assert codes.dtype == float
    assert codes[0] == Regime.SEDIMENTATION and codes[3] == Regime.STATIONARY
    assert np.isnan(codes[1]) and np.isnan(codes[2])
    assert regime(25.0, 5.0) is Regime.STATIONARY


def test_grain_cycles_nan_in_nan_out_and_refuses_what_has_no_meaning():
    tr = grain_cycles(NAN, 5.0)
    assert np.isnan(tr.energies).all() and math.isnan(tr.limit) and not tr.stopped
    # before: initial_energy = NaN silently meant "start at the fixed point"
    tr = grain_cycles(25.0, 5.0, NAN)
    assert np.isnan(tr.energies).all() and math.isnan(tr.barrier)
    trs = grain_cycles([25.0, 25.0], 5.0, [1.0, NAN])
    assert not np.isnan(trs[0].energies).any() and np.isnan(trs[1].energies).all()
    # before: R = 0 gave alpha = -inf and "still moving"
    with pytest.raises(ValueError, match=r"thickness R = 0 is outside its allowed range \(0, inf\)"):
        grain_cycles(25.0, 0.0)
    with pytest.raises(ValueError, match=r"thickness R = inf is outside"):
        grain_cycles(25.0, math.inf)
    with pytest.raises(ValueError, match=r"initial_energy = inf must be finite"):
        grain_cycles(25.0, 5.0, math.inf)


def test_layer_evolution_refuses_nan_and_sizes_beyond_its_limit():
    with pytest.raises(ValueError, match="theta = nan"):
        layer_evolution(NAN, 5)
    with pytest.raises(ValueError, match=f"max_thickness = {MAX_LAYERS + 1} exceeds MAX_LAYERS"):
        layer_evolution(30.0, 5, max_thickness=MAX_LAYERS + 1)
    with pytest.raises(ValueError, match="whole number"):
        layer_evolution(30.0, NAN)


def test_layer_evolution_is_linear_in_the_steps():
    # the old membership test on a list made 1e5 steps take about a minute; counted, not timed:
    # the history has one entry per step and every entry is a new thickness
    h = layer_evolution(30.0, 5, max_thickness=200_000)
    assert h.state == "eroding" and h.final_thickness == 200_000
    assert len(h.thicknesses) == 200_000 - 5 + 1 and np.all(np.diff(h.thicknesses) == 1)


@pytest.mark.parametrize("bad", [None, True, "5", b"5", [1.0, None], ["1", "2"], np.array([True, False])])
def test_thickness_that_is_not_a_number_is_refused_by_name(bad):
    # before: None -> NaN, True -> 1, "5" -> 5 silently
    for call in (critical_angles, theta_sed, lambda r: critical_angle("erosion", r),
                 lambda r: n_flu(r, ModelParameters())):
        with pytest.raises(TypeError, match="thickness R"):
            call(bad)


@pytest.mark.parametrize("bad", [None, True, "25"])
def test_angles_that_are_not_numbers_are_refused_by_name(bad):
    with pytest.raises(TypeError, match="theta"):
        regime(bad, 5.0)
    with pytest.raises(TypeError, match="theta"):
        kinetic_gain(bad, 5.0)
    with pytest.raises(TypeError, match="thickness"):
        barrier_energy(25.0, bad)


def test_model_parameters_refuse_overflowing_cooperative_lengths():
    # before: OverflowError from xi ** (1 / D), a traceback at the command line
    with pytest.raises(ValueError, match=r"xi = 1e\+308 and D = 0.94 give a cooperative length"):
        ModelParameters(xi=1e308)
    with pytest.raises(ValueError, match=r"xi = 4.7 and D = 0.001"):
        ModelParameters(D=1e-3)
    with pytest.raises(ValueError, match="xi must be a real number"):
        ModelParameters(xi="5")


def test_a_custom_ansatz_of_the_wrong_shape_is_refused():
    def scalar_only(r, xi, D):
        return xi * 0.5  # ignores R: would broadcast silently to every thickness

    def extra_axis(r, xi, D):
        return np.stack([np.asarray(r, float), np.asarray(r, float)])

    def text(r, xi, D):
        return np.full(np.shape(r), "many")

    with pytest.raises(ValueError, match=r"ansatz scalar_only returned shape \(\) for thicknesses of shape \(3,\)"):
        critical_angles([1.0, 2.0, 3.0], ModelParameters(ansatz=scalar_only))
    with pytest.raises(ValueError, match=r"ansatz extra_axis returned shape \(2, 2\)"):
        theta_sed([1.0, 2.0], ModelParameters(ansatz=extra_axis))
    with pytest.raises(ValueError, match="N_flu must be real"):
        theta_sed([1.0, 2.0], ModelParameters(ansatz=text))
    # a well-formed custom ansatz still works, scalar and array alike
    ok = ModelParameters(ansatz=lambda r, xi, D: xi * np.tanh(np.asarray(r, float) / xi ** (1 / D)))
    assert isinstance(theta_sed(2.0, ok), float) and theta_sed([1.0, 2.0], ok).shape == (2,)
