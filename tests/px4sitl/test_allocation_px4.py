"""Real PX4's control allocation against the mock's, cycle by cycle (squeeze_onboard/px4sitl/ulog_replay.py).

Real PX4 SITL hovers our physics with its allocator logged at full rate; a client streams a folding
geometry (CA_ROTOR*_PX/PY at 20 Hz, as the app does when the arms fold) and then the unfolded one. PX4's
own log is then replayed through the mock's ControlAllocationModule: with PX4's parameter_update
subscription (a change reaches the allocator at most once a second) the mock must put out what PX4 put
out; a mock that takes every change on the next cycle must not (else the stream tested nothing).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from squeeze_onboard.model.geometry import mass_properties
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.px4sitl.launcher import Px4Install
from squeeze_onboard.px4sitl.ulog_replay import HIGH_RATE_LOG_PROFILE, load_allocator_log, replay
from tests.px4sitl.offboard_client import MAV_CMD_NAV_LAND, hover_in_offboard, px4_on_our_physics

pytest.importorskip("pyulog", reason="the ULog replay needs pyulog (pip install -e '.[px4]')")

STREAM_HZ = 20.0
STREAM_S = 2.0
FOLD_END_DEG = 70.0  # folding from 90 deg: mild enough that the unfolded frame hovers on it
# PX4 takes a change between two PARAM_SETs of one step when its allocator's cycle falls between them
# (in lockstep they carry the same time, so the log cannot order them): that take flies half old, half
# new until the next, a second later, about 5 % of this log's cycles (one fresh-check run: 5.4 %, p99
# 0.011; most runs: none). The mock following PX4's subscription must be off in fewer than 10 % of the
# cycles and in less than half as many as a mock taking each change on the next cycle, which is off in
# 12-14 %.
AS_PX4_MAX_FRACTION_OFF = 0.10
NEXT_CYCLE_MIN_FRACTION_OFF = 0.05


def _geometry(v: VehicleParams, beta_rad: float) -> dict[str, float]:
    rel = mass_properties(v, beta_rad, beta_rad).rotor_positions_cg_m
    out: dict[str, float] = {}
    for i, r in enumerate(rel):
        out[f"CA_ROTOR{i}_PX"], out[f"CA_ROTOR{i}_PY"] = float(r[0]), float(r[1])
    return out


@pytest.mark.integration
@pytest.mark.slow
def test_the_mock_allocates_what_real_px4_allocated_while_a_geometry_streams(
    px4_install: Px4Install, tmp_path: Path
) -> None:
    v = VehicleParams()
    params = {"SDLOG_PROFILE": HIGH_RATE_LOG_PROFILE}
    with px4_on_our_physics(px4_install, log_dir=tmp_path, px4_params=params) as (runner, client, errors):
        hover = hover_in_offboard(runner, client, hover_s=3.0)
        steps = round(STREAM_S * STREAM_HZ)
        for k in range(steps + 1):
            beta = math.radians(90.0 + (FOLD_END_DEG - 90.0) * k / steps)
            for name, value in _geometry(v, beta).items():
                client.send_param(name, value)
            client.run_for(1.0 / STREAM_HZ, hover)
        client.run_for(1.5, hover)
        for name, value in _geometry(v, math.pi / 2).items():
            client.send_param(name, value)
        client.run_for(1.5, hover)
        assert not errors, errors
        assert not runner.state.crashed
        client.command(MAV_CMD_NAV_LAND)
        client.wait(lambda: not client.armed(), 40.0, None, "landed and auto-disarmed")
    logs = sorted(tmp_path.glob("px4/log/*/*.ulg"))
    assert logs, f"PX4 wrote no ULog under {tmp_path / 'px4' / 'log'}"
    log = load_allocator_log(logs[-1])
    changes = {t for t, _, _ in log.geometry_changes}
    assert len(changes) >= steps, f"only {len(changes)} geometry changes logged"
    as_px4 = replay(log)
    next_cycle = replay(log, interval_s=0.0)
    assert as_px4.samples > 1000
    assert as_px4.fraction_above < AS_PX4_MAX_FRACTION_OFF, as_px4
    assert next_cycle.fraction_above > NEXT_CYCLE_MIN_FRACTION_OFF, next_cycle
    assert as_px4.fraction_above < next_cycle.fraction_above / 2, (as_px4, next_cycle)
    print(f"as PX4: {as_px4}\nnext cycle: {next_cycle}")
