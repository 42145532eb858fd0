"""The conformance suite: every scenario against the mock (always) and real PX4 SITL (when
$PX4_SITL_DIR names a build), each asserted against what real PX4 showed (scenarios.EXPECTED)."""

from __future__ import annotations

import pytest

from tests.conformance.harness import open_backend, px4_available
from tests.conformance.scenarios import EXPECTED, KNOWN_DIFFERENCES, SCENARIOS, Scenario

BACKENDS = ("mock", "px4")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("scenario", SCENARIOS, ids=[s.name for s in SCENARIOS])
def test_scenario(backend: str, scenario: Scenario) -> None:
    if backend == "px4" and not px4_available():
        pytest.skip("real PX4 SITL: set PX4_SITL_DIR to a PX4 SITL build (bin/px4 and etc/) to run it")
    h = open_backend(backend, scenario.params)
    try:
        observed = scenario.run(h)
    finally:
        h.close()
    expected = dict(EXPECTED[scenario.name])
    if backend == "mock":
        expected.update({k: v for k, (v, _why) in KNOWN_DIFFERENCES.get(scenario.name, {}).items()})
    assert observed == expected
