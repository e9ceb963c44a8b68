"""The invariants of the bounded terminal and crash penalties (tfenv.cost), by hypothesis."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tfenv.cost import CostModel, crash_penalty, terminal_penalty

cost_models = st.builds(
    CostModel,
    phi=st.floats(0.0, 1.0),
    length_scale_ft=st.floats(0.5, 1000.0),
    terminal_weight=st.floats(0.1, 100.0),
    terminal_quadratic_tolerances=st.floats(0.5, 10.0),
    terminal_penalty_max=st.floats(10.0, 1e4),
    crash_penalty=st.floats(1.0, 1e3),
    crash_penalty_per_distance=st.floats(0.0, 1e3),
    crash_reference_speed_fps=st.floats(100.0, 1000.0),
    crash_reference_deviation=st.floats(0.0, 5.0),
)
# Misses in units of the tolerance (Mach 0.01, 1 deg, 10 ft by default), up to the envelope.
misses = st.floats(-300.0, 300.0)


def _penalty(model: CostModel, m: float, g: float, a: float) -> float:
    """terminal_penalty of misses given in tolerances."""
    return terminal_penalty(model.arrays(), m * model.terminal_tolerance_mach,
                            math.radians(g * model.terminal_tolerance_gamma_deg),
                            a * model.terminal_tolerance_altitude_ft)


@settings(max_examples=300, deadline=None)
@given(cost_models, misses, misses, misses)
def test_terminal_penalty_is_zero_exactly_inside_the_box_and_bounded(model, m, g, a):
    p = _penalty(model, m, g, a)
    inside = abs(m) <= 1 and abs(g) <= 1 and abs(a) <= 1
    assert p >= 0.0
    assert p <= model.terminal_penalty_max
    if inside:
        assert p == 0.0
    elif max(abs(m), abs(g), abs(a)) > 1 + 1e-6:
        assert p > 0.0  # arriving within tolerance beats the same flight arriving outside it


@settings(max_examples=300, deadline=None)
@given(cost_models, misses, misses, misses, st.floats(0.0, 50.0), st.integers(0, 2))
def test_terminal_penalty_grows_with_each_miss(model, m, g, a, more, which):
    errors = [m, g, a]
    bigger = list(errors)
    bigger[which] = math.copysign(abs(errors[which]) + more, errors[which])
    assert _penalty(model, *bigger) >= _penalty(model, *errors)


@settings(max_examples=200, deadline=None)
@given(cost_models, st.floats(1e-4, 0.1), st.integers(0, 2))
def test_terminal_penalty_is_c1_at_the_box(model, eps, which):
    """Just outside the box it is ~ w e^2: its slope starts at zero (no kink at the faces)."""
    errors = [0.0, 0.0, 0.0]
    errors[which] = 1.0 + eps
    p = _penalty(model, *errors)
    assert p <= model.terminal_weight * eps * eps * (1 + 1e-9) + 1e-12
    assert p >= 0.5 * model.terminal_weight * eps * eps * min(1.0, 1.0 / (1 + eps))


@settings(max_examples=300, deadline=None)
@given(cost_models, st.floats(1e4, 1e6), st.floats(0.0, 1.0), misses, misses, misses,
       st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_crashing_never_beats_a_reference_arrival(model, xf, fraction, m, g, a, speed, rms):
    """A crash at x costs more than any arrival from x that takes no longer than
    (Xf - x) / v_ref with an rms deviation <= R ell (its J to go), plus its terminal penalty."""
    cp = model.arrays()
    x = fraction * xf
    time_to_go = (xf - x) / model.crash_reference_speed_fps * speed  # no slower than v_ref
    deviation = rms * model.crash_reference_deviation  # in ell
    cost_to_go = time_to_go * (model.phi + (1 - model.phi) * deviation**2)
    arrival = cost_to_go + _penalty(model, m, g, a)
    crash = crash_penalty(cp, x, xf)
    assert crash > arrival
    assert crash - arrival >= model.crash_penalty * (1 - 1e-12)


@settings(max_examples=200, deadline=None)
@given(cost_models, st.floats(1e4, 1e6), st.floats(-1.0, 2.0))
def test_crash_penalty_is_bounded_by_its_documented_range(model, xf, fraction):
    lo, hi = model.crash_penalty_range(xf)
    p = crash_penalty(model.arrays(), fraction * xf, xf)
    assert lo * (1 - 1e-12) <= p <= hi * (1 + 1e-12)
    assert lo == pytest.approx(model.crash_penalty + model.terminal_penalty_max)
    r2 = model.crash_reference_deviation**2
    assert hi == pytest.approx(lo + model.crash_penalty_per_distance
                               + xf / model.crash_reference_speed_fps * (model.phi + (1 - model.phi) * r2))


def test_default_spread_on_paper_1_is_modest():
    lo, hi = CostModel().crash_penalty_range(66_520.0)
    assert (lo, round(hi, 1)) == (1100.0, 1845.8)
    assert _penalty(CostModel(), 300.0, 60.0, 600.0) <= 1000.0  # saturates (float tanh -> 1)
    assert _penalty(CostModel(), 0.0, 0.0, 10.0) < _penalty(CostModel(), 0.0, 0.0, 20.0) < 1000.0


@pytest.mark.parametrize("name, bad", [("terminal_penalty_max", 0.0), ("crash_penalty", 0.0),
                                       ("terminal_penalty_max", math.inf), ("terminal_weight", 1e300),
                                       ("crash_reference_speed_fps", math.nan),
                                       ("terminal_quadratic_tolerances", -1.0)])
def test_bad_penalty_settings_raise(name, bad):
    with pytest.raises(ValueError, match=name):
        CostModel(**{name: bad})
