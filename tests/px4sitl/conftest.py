"""Real PX4 SITL for the tests: found through $PX4_SITL_DIR only; the tests skip without it."""

from __future__ import annotations

import os

import pytest

from squeeze_onboard.px4sitl.launcher import PX4_SITL_DIR_ENV, Px4Install, Px4NotFoundError, find_px4_sitl


@pytest.fixture(scope="session")
def px4_install() -> Px4Install:
    if not os.environ.get(PX4_SITL_DIR_ENV):
        pytest.skip(f"real PX4 SITL tests need {PX4_SITL_DIR_ENV} (a folder with bin/px4 and etc/): not set")
    try:
        return find_px4_sitl()
    except Px4NotFoundError as exc:
        pytest.skip(f"real PX4 SITL tests: {exc}")
