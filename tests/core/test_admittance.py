"""Yaw admittance, eq. (admittance): exact ZOH discretisation, critical damping, wrap-around, config."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.control import AdmittanceParams, ConfigWarning, ControlParams, YawAdmittance
from squeeze_onboard.settings.loader import build_dataclass, live_field_names

PAPER = AdmittanceParams()  # (M, D, K) = (0.01, 0.2, 1.0): critically damped, wn = 10 rad/s
WN = math.sqrt(PAPER.k_psi / PAPER.m_psi_s2)


def _paper() -> YawAdmittance:
    return YawAdmittance(PAPER.m_psi_s2, PAPER.d_psi_s, PAPER.k_psi)


@pytest.mark.parametrize("dt_s", [0.001, 0.004, 0.0083, 0.02, 0.05])
def test_step_response_is_the_critically_damped_curve(dt_s: float) -> None:
    """psi_d(t) = step (1 - (1 + wn t) e^(-wn t)) at every sample, for every dt up to 50 ms; no overshoot."""
    step = 0.5
    adm = _paper()
    adm.reset(0.0)
    worst = 0.0
    for k in range(1, int(2.0 / dt_s)):
        out = adm.update(step, dt_s)
        t = k * dt_s
        expected = step * (1.0 - (1.0 + WN * t) * math.exp(-WN * t))
        worst = max(worst, abs(out - expected))
        assert out <= step + 1e-12  # no overshoot
    assert worst <= 0.01 * step
    # The discretisation is exact, not merely within 1 %.
    assert worst < 1e-9


def test_ode_residual_is_zero_along_the_trajectory() -> None:
    """M psi_d'' + D psi_d' + K psi_d - K psi, with derivatives by central differences of the output."""
    dt = 1e-4
    adm = _paper()
    adm.reset(0.2)
    t = np.arange(0.0, 1.0, dt)
    psi = 0.2 + 0.3 * np.sin(3.0 * t) + 0.1 * (t > 0.4)
    out = np.array([adm.update(float(p), dt) for p in psi])
    rate = np.gradient(out, dt)
    acc = np.gradient(rate, dt)
    # out[k] is psi_d at t[k] + dt, driven by psi[k] held over the step.
    residual = PAPER.m_psi_s2 * acc + PAPER.d_psi_s * rate + PAPER.k_psi * out - PAPER.k_psi * psi
    smooth = (np.abs(t - 0.4) > 0.01) & (t > 0.01) & (t < 0.99)
    assert np.abs(residual[smooth]).max() < 2e-3 * 0.3  # second differences: O(dt) of the input scale
    # The filter's own rate state is the derivative of its output.
    adm.reset(0.0)
    outs, rates = [], []
    for _ in range(101):
        outs.append(adm.update(1.0, dt))
        rates.append(adm.psi_d_rate_rad_s)
    assert rates[-2] == pytest.approx((outs[-1] - outs[-3]) / (2 * dt), rel=1e-5)


def test_large_dt_is_stable_and_exact() -> None:
    coarse, fine = _paper(), _paper()
    coarse.reset(0.0)
    fine.reset(0.0)
    rng = np.random.default_rng(0)
    for _ in range(400):  # 20 s of a random piecewise-constant yaw, at 50 ms and at 1 ms
        target = float(rng.uniform(-1.0, 1.0))
        a = coarse.update(target, 0.05)
        for _ in range(50):
            b = fine.update(target, 0.001)
        assert a == pytest.approx(b, abs=1e-9)
    assert abs(a) <= 1.0 + 1e-9


def test_k_not_one_still_settles_on_the_measured_yaw() -> None:
    adm = YawAdmittance(0.04, 0.4, 1.0 * 4)  # critically damped, K = 4
    adm.reset(0.0)
    for _ in range(2000):
        out = adm.update(0.7, 0.004)
    assert out == pytest.approx(0.7, abs=1e-9)


def test_reset_is_bumpless() -> None:
    adm = _paper()
    adm.reset(2.5)
    assert adm.psi_d_rad == pytest.approx(2.5)
    for _ in range(100):
        assert adm.update(2.5, 0.01) == pytest.approx(2.5, abs=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(0.5, 6.0))
def test_yaw_crossing_pi_never_jumps_or_spins(start: float, rate: float) -> None:
    """A yaw ramp through +-pi: psi_d follows continuously, lags by the critical-damping lag, never spins."""
    adm = _paper()
    adm.reset(start)
    dt = 0.004
    psi = start
    prev = adm.psi_d_rad
    # Ramp lag of a critically damped 2nd-order system is 2 zeta / wn * rate; the held (ZOH) input sample
    # itself lags the ramp by dt / 2 on average.
    lag = rate * (2.0 / WN - dt / 2.0)
    for _ in range(int(4.0 / dt)):
        psi += rate * dt
        out = adm.update(math.remainder(psi, 2 * math.pi), dt)
        assert -math.pi <= out < math.pi
        step = math.remainder(out - prev, 2 * math.pi)
        assert -1e-9 <= step <= rate * dt + 1e-9  # monotone, never faster than the input
        prev = out
    assert math.remainder(psi - out, 2 * math.pi) == pytest.approx(lag, rel=1e-3)


def test_yaw_dithering_across_pi_stays_at_pi() -> None:
    adm = _paper()
    adm.reset(math.pi - 0.01)
    for k in range(2000):
        out = adm.update(math.pi - 0.01 if k % 2 else -math.pi + 0.01, 0.004)
        assert abs(math.remainder(out - math.pi, 2 * math.pi)) < 0.02


def test_many_turns_keep_numbers_small() -> None:
    adm = _paper()
    adm.reset(0.0)
    psi = 0.0
    for _ in range(50000):  # 100 turns at 2 rad/s
        psi += 2.0 * 0.0125
        adm.update(math.remainder(psi, 2 * math.pi), 0.0125)
    assert abs(adm._psi_in) <= math.pi + 1e-9  # the re-basing is the property under test


def test_bad_input_is_rejected_without_corrupting_state() -> None:
    adm = _paper()
    adm.reset(0.3)
    adm.update(0.5, 0.01)
    before = (adm.psi_d_rad, adm.psi_d_rate_rad_s)
    for bad in ((math.nan, 0.01), (0.5, -0.01), (0.5, math.inf)):
        with pytest.raises(ValueError):
            adm.update(*bad)
    with pytest.raises(ValueError):
        adm.set_gains(0.0, 0.2, 1.0)
    with pytest.raises(ValueError):
        adm.set_gains(0.01, math.nan, 1.0)
    assert (adm.psi_d_rad, adm.psi_d_rate_rad_s) == before
    assert adm.gains == (PAPER.m_psi_s2, PAPER.d_psi_s, PAPER.k_psi)
    assert adm.update(0.5, 0.0) == before[0]  # dt = 0 holds


def test_set_gains_keeps_the_set_point() -> None:
    adm = _paper()
    adm.reset(1.0)
    adm.update(1.2, 0.02)
    held = adm.psi_d_rad
    adm.set_gains(0.04, 0.4, 1.0)
    assert adm.psi_d_rad == held
    for _ in range(3000):
        out = adm.update(1.2, 0.004)
    assert out == pytest.approx(1.2, abs=1e-9)


def test_not_critically_damped_config_warns() -> None:
    with pytest.warns(ConfigWarning, match="critically damped"):
        build_dataclass(ControlParams, {"admittance": {"d_psi_s": 0.3}}, "control")
    with pytest.warns(ConfigWarning):
        ControlParams(admittance=AdmittanceParams(0.01, 0.19, 1.0))  # 10 % off
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ControlParams()
        ControlParams(admittance=AdmittanceParams(0.01, 0.2 * 1.004, 1.0))  # 0.8 % off D^2: within 1 %


def test_admittance_gains_are_live_and_validated() -> None:
    assert live_field_names(AdmittanceParams) == {"m_psi_s2", "d_psi_s", "k_psi"}
    with pytest.raises(ValueError, match=r"control\.admittance\.m_psi_s2"):
        build_dataclass(ControlParams, {"admittance": {"m_psi_s2": 0.0}}, "control")
