"""The contact altitude assist (control/contact_assist.py): acts only while folded, only on an error,
bounded, and fades out after the contact instead of dropping."""

from __future__ import annotations

import itertools
import math

import pytest

from squeeze_onboard.control.contact_assist import ContactAssist, ContactAssistParams

DT = 1.0 / 250.0
FOLDED = math.radians(50.0)


def test_disabled_assist_adds_nothing_whatever_the_error() -> None:
    assist = ContactAssist(ContactAssistParams(enabled=False))
    assert all(assist.update(FOLDED, 0.3, DT) == 0.0 for _ in range(500))


def test_unfolded_arms_add_nothing_even_when_the_vehicle_sags() -> None:
    assist = ContactAssist(ContactAssistParams(enabled=True))
    assert all(assist.update(math.radians(3.0), 0.3, DT) == 0.0 for _ in range(500))


def test_no_error_no_correction_while_folded() -> None:
    assist = ContactAssist(ContactAssistParams(enabled=True))
    assert all(assist.update(FOLDED, 0.0, DT) == 0.0 for _ in range(500))


def test_a_sag_while_folded_gets_a_pi_lift_that_is_bounded() -> None:
    p = ContactAssistParams(enabled=True, p_1_s2=8.0, i_1_s3=6.0, max_accel_m_s2=3.0)
    assist = ContactAssist(p)
    first = assist.update(FOLDED, 0.1, DT)
    assert first == pytest.approx(8.0 * 0.1 + 6.0 * 0.1 * DT)
    outputs = [assist.update(FOLDED, 0.1, DT) for _ in range(1000)]  # 4 s of a 0.1 m sag
    assert all(b >= a for a, b in itertools.pairwise(outputs))  # the integral keeps lifting
    assert max(outputs) == pytest.approx(3.0)  # ... up to the bound, never beyond
    # Anti-windup: once the sag is gone the integral alone is within the bound, so it unwinds at once.
    assert assist.update(FOLDED, -0.1, DT) < 3.0


def test_above_the_set_point_it_pushes_down_symmetrically() -> None:
    assist = ContactAssist(ContactAssistParams(enabled=True, i_1_s3=0.0))
    assert assist.update(FOLDED, -0.05, DT) == pytest.approx(-8.0 * 0.05)


def test_after_the_contact_the_correction_fades_with_the_release_time_constant() -> None:
    p = ContactAssistParams(enabled=True, release_s=0.5)
    assist = ContactAssist(p)
    for _ in range(250):
        held = assist.update(FOLDED, 0.1, DT)
    steps = round(0.5 / DT)
    faded = [assist.update(0.0, 0.1, DT) for _ in range(steps)]
    assert faded[0] == pytest.approx(held * math.exp(-DT / 0.5))
    assert faded[-1] == pytest.approx(held / math.e, rel=1e-6)  # one time constant later
    assist.reset()
    assert assist.output_m_s2 == 0.0
