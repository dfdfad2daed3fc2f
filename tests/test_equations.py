"""Algebraic relations: overflow safety, analytic values, the resting force."""
import math

import pytest

from muscle_fmu.model import equations as eq
from muscle_fmu.model.params import resolve

P = resolve()


@pytest.mark.parametrize("z", [-1e308, -800.0, -1.0, 0.0, 1.0, 800.0, 1e308])
def test_sigmoid_is_finite_and_in_unit_interval(z):
    s = eq.sigmoid(z)
    assert 0.0 <= s <= 1.0 and math.isfinite(s)
    if abs(z) < 50:
        assert s == pytest.approx(1.0 / (1.0 + math.exp(-z)), rel=1e-15)


def test_f_ce_finite_for_any_calcium():
    for ca in (-1e6, -1.0, 0.0, P["Ca_th"], 1.0, 1e6):
        assert math.isfinite(eq.f_ce(ca, P))
    assert eq.f_ce(1e6, P) == pytest.approx(P["f_max"], rel=1e-12)


def test_resting_force_is_published_minus_16_5_mN():
    # eq. (8)-(9) at Ca = 0 written out by hand: f_max (1 - e^{a Ca_th}) / (1 + e^{s Ca_th})
    a, s, cth = 13.6, 100.0, 0.0303
    expected = 0.704 * (1 - math.exp(a * cth)) / (1 + math.exp(s * cth))
    assert eq.f_ce(0.0, P) == pytest.approx(expected, rel=1e-13)
    assert expected == pytest.approx(-0.0165463, abs=1e-7)


def test_k_rec_is_minus_ln_alpha():
    assert eq.k_rec(P) == pytest.approx(72.1988, rel=1e-5)
    # eq. (7): alpha**dt is the per-step decay of the continuous recovery
    assert P["alpha"] ** 1e-5 == pytest.approx(math.exp(-eq.k_rec(P) * 1e-5), rel=1e-14)


def test_current_at_onset_and_after_pulse():
    v, w, tau = 6.6, 4e-4, 692.0 * 1.23e-7
    assert eq.current(0.0, v, P) == pytest.approx(v / 692 + v / 558, rel=1e-14)
    assert eq.current(0.0, v, P) == pytest.approx(21.366e-3, abs=1e-6)
    q_end = 1.23e-7 * v * (1 - math.exp(-w / tau))
    assert eq.current(q_end, 0.0, P) == pytest.approx(-9.451e-3, abs=1e-6)


def test_viscosity_root_satisfies_its_equation():
    p = resolve({"a_mc2": 10.0})
    for fce, net, g in [(0.5, 0.2, 0.0), (0.5, -0.2, 1e-3), (-0.01, 0.05, -2e-3), (0.7, 1e-9, 0.0)]:
        beta = 0.99
        vce = eq.ce_velocity(net, fce, g, beta, p)
        u = beta * vce + g
        c = p["a_mc1"] * fce * math.exp(-p["a_mc2"] * abs(u)) + p["c_0"]
        assert c * vce == pytest.approx(net, rel=1e-12, abs=1e-15)


def test_the_viscosity_floor_enters_eq_13():
    """a_mc3 f_ce beside c_0 (docs/model.md, section 8): the solved rate satisfies
    c = a_mc1 f_ce e^{-a_mc2 |u|} + a_mc3 f_ce + c_0 written out here; at an imposed length the
    explicit c is the same sum; the floor lifts a viscosity the load spring's check refuses
    without it (a_mc1 f_ce e^-2 = 4.7 N.s/m against c_0 = 2.37 + a_mc3 f_ce = 5.37)."""
    p = resolve({"a_mc2": 10.0, "a_mc3": 0.3})
    for fce, net, g in [(0.5, 0.2, 0.0), (0.5, -0.2, 1e-3), (-0.01, 0.05, -2e-3), (10.0, 0.1, 0.0)]:
        beta = 0.99
        vce = eq.ce_velocity(net, fce, g, beta, p)
        u = beta * vce + g
        c = 3.49 * fce * math.exp(-10.0 * abs(u)) + 0.3 * fce + 2.37
        assert c * vce == pytest.approx(net, rel=1e-12, abs=1e-15)
    imposed = resolve({"a_mc2": 10.0, "a_mc3": 0.3, "mechanics": 1.0})
    assert eq.imposed_viscosity(4.0, 0.05, imposed) == pytest.approx(
        3.49 * 4.0 * math.exp(-0.5) + 0.3 * 4.0 + 2.37, rel=1e-15)
    with pytest.raises(eq.ModelError, match="a_mc3"):
        resolve({"a_mc3": -1.0})


def test_non_monotonic_viscosity_is_refused():
    p = resolve({"a_mc2": 10.0})
    with pytest.raises(eq.ModelError, match="c_0"):
        eq.ce_velocity(0.1, 10.0, 0.0, 1.0, p)   # a_mc1*f_ce*e^-2 = 4.7 > c_0


@pytest.mark.parametrize("ca", [-100.0, -1.0, -1e-3, 0.0, 0.03, 0.0303, 0.1, 1.0])
def test_df_ce_dCa_is_the_derivative_of_f_ce(ca):
    h = 1e-6 * max(1.0, abs(ca))
    numeric = (eq.f_ce(ca + h, P) - eq.f_ce(ca - h, P)) / (2 * h)
    assert eq.df_ce_dCa(ca, P) == pytest.approx(numeric, rel=1e-6, abs=1e-9)   # abs: rounding of the difference


def test_f_ce_stays_finite_when_a_c2_exceeds_s_Ca():
    p = {**resolve(), "a_c2": 200.0}    # a set the parameter checks refuse; the formulas must still not overflow
    for ca in (-1e3, -10.0, 0.0):
        assert math.isfinite(eq.f_ce(ca, p)) and math.isfinite(eq.df_ce_dCa(ca, p))
