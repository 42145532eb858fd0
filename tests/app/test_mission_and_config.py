"""Missions (reference generator, files), the geometry push policy, the app config and live reload."""

from __future__ import annotations

import asyncio
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from squeeze_onboard.errors import CommandError, ConfigError
from squeeze_onboard.model import VehicleParams, mass_properties
from squeeze_onboard.runtime.app import push_params
from squeeze_onboard.runtime.config import live_update, load_app_config
from squeeze_onboard.runtime.control_step import AdmittanceSwitch
from squeeze_onboard.runtime.geometry_push import (
    GeometryPushPolicy,
    Px4ParameterTakes,
    geometry_target,
)
from squeeze_onboard.runtime.mission import MissionReference, load_mission_file
from squeeze_onboard.runtime.params import (
    PREFLIGHT_OWN_PX4_PARAMS,
    GeometryUpdateParams,
    MissionSegment,
    MissionSpec,
)
from squeeze_onboard.runtime.preflight import expected_params

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "squeeze.yaml"
MISSIONS = ROOT / "config" / "missions"


@pytest.mark.parametrize("name", ["gap", "passageway", "open"])
def test_shipped_missions_load_and_fly_north(name: str) -> None:
    spec = load_mission_file(MISSIONS / f"{name}.yaml")
    ref = MissionReference(spec)
    ref.start(0.0, np.array([0.0, 0.0, 0.0]), 0.0)
    pos = np.array([0.0, 0.0, -0.8])
    ref.begin_legs(0.0, pos)
    for k in range(1, 301):  # 2.5 s at 120 Hz, the vehicle on its reference: past the speed-up ramp
        r = ref.update(k / 120.0, pos)
        pos = np.asarray(r.position_ned_m)
    assert r.phase == "leg" and r.heading_rad == pytest.approx(0.0)  # the paper's flights go north
    assert r.velocity_ned_m_s[0] == pytest.approx(spec.segments[0].speed_m_s)


def test_reference_moves_at_the_leg_speed_then_waits_for_the_vehicle() -> None:
    spec = MissionSpec(
        start_enu_m=(0.0, 0.0, 1.0),
        takeoff_speed_m_s=0.5,
        segments=(MissionSegment(to_enu_m=(1.0, 0.0, 1.0), speed_m_s=0.25),),
        hover_s=1.0,
    )
    dt = 0.01
    ref = MissionReference(spec)
    ref.start(0.0, np.array([0.0, 0.0, 0.0]), 0.3)
    t, pos = 0.0, np.zeros(3)
    r = ref.update(t, pos)
    while r.position_ned_m[2] > -1.0 + 1e-9:  # climb, the vehicle 0.2 m short of the reference
        t += dt
        r = ref.update(t, pos)
        pos = np.array([0.0, 0.0, min(r.position_ned_m[2] + 0.2, 0.0)])
        assert r.phase == "takeoff" and r.heading_rad == 0.3
    r = ref.update(t + 1.0, pos)  # the ramp is at the start point but the vehicle is not: wait
    assert r.phase == "takeoff" and r.position_ned_m == pytest.approx((0.0, 0.0, -1.0))
    t += 1.1
    r = ref.update(t, np.array([0.0, 0.0, -1.0]))  # arrived: first leg, east (NED yaw +90 deg)
    assert r.phase == "leg" and r.heading_rad == pytest.approx(math.pi / 2)
    pos = np.array([0.0, 0.0, -1.0])
    speeds = []
    while r.phase == "leg":
        t += dt
        r = ref.update(t, pos)
        pos = np.asarray(r.position_ned_m)
        speeds.append(r.velocity_ned_m_s[1])
    assert max(speeds) == pytest.approx(0.25)
    assert r.phase == "hover" and r.position_ned_m == pytest.approx((0.0, 1.0, -1.0))
    assert ref.update(t + 1.1, pos).phase == "done"


def test_a_bad_mission_file_is_refused_with_the_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema_version: 1\nsegments:\n  - to_enu_m: [0, 1]\n")
    with pytest.raises(ConfigError, match=r"segments\[0\]\.to_enu_m: expected a list of 3 values"):
        load_mission_file(bad)
    bad.write_text("schema_version: 1\nadmittance: sometimes\nsegments: [{to_enu_m: [0, 1, 1]}]\n")
    with pytest.raises(ConfigError, match="admittance: must be one of"):
        load_mission_file(bad)


@pytest.mark.parametrize(
    "line",
    [
        "retry_on_rebound: true",
        "stalled_contact_s: 3.0",
        "stalled_yaw_deviation_deg: 10",
        "opening_yaw_deviation_deg: 5",
        "opening_depth_m: 0.25",
        "opening_stall_s: 1.5",
        "contact_push_accel_m_s2: 1.2",
        "contact_push_growth_m_s3: 0.3",
        "contact_push_max_m_s2: 3.0",
    ],
)
def test_a_mission_setting_a_removed_key_is_refused_with_the_key(tmp_path: Path, line: str) -> None:
    """The mechanisms these keys switched on were flown, not adopted and removed (docs/APP.md): an old
    mission file that still sets one is refused, naming it, never flown without it silently."""
    key = line.split(":")[0]
    old = tmp_path / "old.yaml"
    old.write_text(f"schema_version: 1\n{line}\nsegments: [{{to_enu_m: [0, 1, 1]}}]\n")
    with pytest.raises(ConfigError, match=rf"old\.yaml\.{key}: unknown key"):
        load_mission_file(old)


def test_contact_policy_engages_on_fold_and_holds() -> None:
    spec = MissionSpec(
        admittance="contact",
        contact_fold_rad=math.radians(8),
        contact_hold_s=1.0,
        segments=(MissionSegment(to_enu_m=(0.0, 1.0, 1.0)),),
    )
    ref = MissionReference(spec)
    ref.begin_legs(0.0, np.zeros(3))
    r = ref.update(0.1, np.zeros(3))
    sw = AdmittanceSwitch(spec)
    half = math.pi / 2
    assert not sw.engaged(0.1, r, (half, half), half)
    assert sw.engaged(0.2, r, (half - math.radians(20), half), half)
    assert sw.engaged(1.1, r, (half, half), half)
    assert not sw.engaged(1.3, r, (half, half), half)


def _beta(deg: float, deg2: float | None = None) -> tuple[float, float]:
    return (math.radians(deg), math.radians(deg if deg2 is None else deg2))


def test_geometry_push_sends_rotor_positions_from_the_moving_cg_and_respects_the_deadband() -> None:
    v = VehicleParams()
    nominal = mass_properties(v, math.pi / 2, math.pi / 2)
    folded = mass_properties(v, math.radians(40), math.radians(40))
    params = GeometryUpdateParams(min_period_s=0.2)
    policy = GeometryPushPolicy(params, v)
    assert policy.target(_beta(90.0)).rate_k == pytest.approx((1.0, 1.0, 1.0))
    assert policy.due(_beta(90.0), 0.0) == {}  # not yet held for settle_s
    first = policy.due(_beta(90.0), 0.2)
    assert len(first) == 11
    policy.sent(first, set(first), 0.2)
    assert policy.due(_beta(90.0), 1.0) == {}  # nothing changed
    assert policy.due(_beta(40.0), 1.1) == {}  # rate limit (and the fold has not held for settle_s)
    due = policy.due(_beta(40.0), 1.25)
    # Arms 2 and 4 moved; the CG moved, so every rotor's position relative to it changed too.
    assert due["CA_ROTOR1_PX"] == pytest.approx(folded.rotor_positions_cg_m[1, 0])
    assert "MC_YAWRATE_K" in due
    ratio = folded.inertia_kg_m2[2, 2] / nominal.inertia_kg_m2[2, 2]
    assert due["MC_YAWRATE_K"] == pytest.approx(ratio)


class _EchoingAutopilot:
    """A link whose autopilot applies each PARAM_SET on arrival and echoes it a little later."""

    def __init__(self, refuse: str = "") -> None:
        self.events: list[tuple[str, str]] = []
        self.refuse = refuse

    async def set_param(self, name: str, value: float, param_type: int) -> None:
        self.events.append(("applied", name))
        await asyncio.sleep(0.002)  # the echo's round trip
        if name == self.refuse:
            raise CommandError(f"parameter {name}: no PARAM_VALUE echo within 0.0 s")
        self.events.append(("echoed", name))


def _batch() -> dict[str, float]:
    v = VehicleParams()
    nominal = mass_properties(v, math.pi / 2, math.pi / 2)
    folded = mass_properties(v, math.radians(30), math.radians(33))
    return geometry_target(folded, nominal, GeometryUpdateParams()).as_params()


def test_a_geometry_burst_reaches_the_autopilot_whole_before_any_echo_is_awaited() -> None:
    batch = _batch()
    burst = _EchoingAutopilot()
    assert asyncio.run(push_params(burst, batch, burst=True)) == set(batch)
    kinds = [kind for kind, _ in burst.events]
    # The autopilot held a part-old, part-new geometry only while the sets were on the wire.
    assert kinds == ["applied"] * len(batch) + ["echoed"] * len(batch)
    one_by_one = _EchoingAutopilot()
    assert asyncio.run(push_params(one_by_one, batch, burst=False)) == set(batch)
    # One at a time: each set waits for the previous echo, so the half-updated geometry lasts the batch.
    assert [kind for kind, _ in one_by_one.events] == ["applied", "echoed"] * len(batch)


def test_a_refused_parameter_is_left_out_of_the_batch_and_the_rest_still_goes() -> None:
    batch = _batch()
    for burst in (True, False):
        autopilot = _EchoingAutopilot(refuse="CA_ROTOR1_PY")
        done = asyncio.run(push_params(autopilot, batch, burst=burst))
        assert done == set(batch) - {"CA_ROTOR1_PY"}
        assert {name for kind, name in autopilot.events if kind == "applied"} == set(batch)


def test_the_shipped_config_loads_and_a_bad_value_names_its_key() -> None:
    cfg = load_app_config(CONFIG)
    assert cfg.link.app_component_id == 196 and cfg.offboard.rate_hz == 120.0
    with pytest.raises(ConfigError, match=r"failsafe\.mocap_timeout_s: must be >= 0\.005 s"):
        load_app_config(CONFIG, ["failsafe.mocap_timeout_s=0"])
    with pytest.raises(ConfigError, match=r"link\.urll: unknown key"):
        load_app_config(CONFIG, ["link.urll=udpin://0.0.0.0:1"])
    # the contact altitude assist was flown, not adopted and removed: its section is refused by name
    with pytest.raises(ConfigError, match=r"control\.contact_assist: unknown key"):
        load_app_config(CONFIG, ["control.contact_assist.enabled=true"])
    with pytest.raises(ConfigError, match="schema_version must be 1"):
        load_app_config(CONFIG, ["schema_version=2"])


NAME_RULE = "a PX4 parameter name is upper case letters, digits and _, at most 16 characters"


@pytest.mark.parametrize(
    ("entry", "why"),
    [
        ("MC_RR_INT_LIM", "expected NAME=value"),
        ("mc_rr_int_lim=0.1", NAME_RULE),
        ("MC_RR_INT_LIM_TOO_LONG=0.1", NAME_RULE),
        ("MC_RR_INT_LIM=low", "value is not a number"),
        ("MC_RR_INT_LIM=inf", "value must be finite"),
    ],
)
def test_a_bad_px4_tuning_entry_is_refused_naming_the_entry(entry: str, why: str) -> None:
    with pytest.raises(ConfigError, match=rf"preflight: px4_tuning: '{entry}': {why}"):
        load_app_config(CONFIG, [f"preflight.px4_tuning=[{entry}]"])


def test_a_px4_tuning_parameter_given_twice_is_refused() -> None:
    with pytest.raises(ConfigError, match="preflight: px4_tuning: MC_RR_INT_LIM given more than once"):
        load_app_config(CONFIG, ["preflight.px4_tuning=[MC_RR_INT_LIM=0.1, MC_RR_INT_LIM=0.2]"])
    with pytest.raises(ConfigError, match="px4_tuning: EKF2_EV_CTRL comes from preflight's own keys"):
        load_app_config(CONFIG, ["preflight.px4_tuning=[EKF2_EV_CTRL=0]"])
    cfg = load_app_config(CONFIG, ["preflight.px4_tuning=[MC_RR_INT_LIM=0.1, MC_PR_INT_LIM=0.1]"])
    assert cfg.preflight.px4_tuning == ("MC_RR_INT_LIM=0.1", "MC_PR_INT_LIM=0.1")
    names = [p.name for p in expected_params(cfg)]
    assert names == [*PREFLIGHT_OWN_PX4_PARAMS, "MC_RR_INT_LIM", "MC_PR_INT_LIM"]


def test_live_update_takes_only_live_keys() -> None:
    old = load_app_config(CONFIG)
    new = load_app_config(
        CONFIG,
        [
            "control.admittance.d_psi_s=0.4",
            "control.admittance.m_psi_s2=0.04",
            "link.url=udpin://0.0.0.0:9999",
        ],
    )
    merged, applied, ignored = live_update(old, new)
    assert merged.control.admittance.d_psi_s == 0.4 and merged.control.admittance.m_psi_s2 == 0.04
    assert merged.link.url == old.link.url
    assert sorted(applied) == ["control.admittance.d_psi_s", "control.admittance.m_psi_s2"]
    assert ignored == ["link.url"]


def test_check_config_cli_accepts_the_shipped_file_and_refuses_a_bad_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from squeeze_onboard.cli import main

    assert main(["check-config", str(CONFIG)]) == 0
    assert "OK" in capsys.readouterr().out
    bad = tmp_path / "squeeze.yaml"
    shutil.copy(CONFIG, bad)
    (tmp_path / "missions").mkdir()
    shutil.copy(MISSIONS / "passageway.yaml", tmp_path / "missions")
    bad.write_text(
        bad.read_text().replace("  rate_hz: 120  # [Hz] control step", "  rate_hz: 5000  # [Hz] control step")
    )
    assert main(["check-config", str(bad)]) == 2
    assert "offboard.rate_hz: must be <= 500" in capsys.readouterr().err
    assert main(["check-config", str(CONFIG), "--set", "control.mode=fast"]) == 2
    assert "control.mode: must be one of" in capsys.readouterr().err


def test_evaluate_hands_every_argument_to_the_evaluation_suite(capsys: pytest.CaptureFixture[str]) -> None:
    from squeeze_onboard.cli import main

    assert main(["evaluate", "--list", "--mode", "quick"]) == 0
    assert "paper_flights/gap" in capsys.readouterr().out


def test_a_parameter_refused_in_the_first_batch_is_sent_again_until_echoed() -> None:
    params = GeometryUpdateParams(min_period_s=0.2)
    policy = GeometryPushPolicy(params, VehicleParams())
    policy.due(_beta(90.0), 0.0)
    first = policy.due(_beta(90.0), 0.2)
    policy.sent(first, set(first) - {"CA_ROTOR2_PY"}, 0.2)  # one set failed (no echo)
    assert policy.due(_beta(90.0), 0.5) == {"CA_ROTOR2_PY": first["CA_ROTOR2_PY"]}
    policy.sent(first, {"CA_ROTOR2_PY"}, 0.5)
    assert policy.due(_beta(90.0), 0.8) == {}
    assert policy.confirmed == first


def test_a_fold_in_motion_is_not_pushed_a_fold_that_holds_is_once_px4_takes_it() -> None:
    params = GeometryUpdateParams(min_period_s=0.05, settle_s=0.1, px4_param_interval_s=1.0)
    samples = [(0.05 * k, 90.0, 90.0) for k in range(5)]
    for k in range(40):  # 2 s: the arms fold 90 -> 40 deg in 0.25 s at 5 s, then hold
        deg = max(40.0, 90.0 - 200.0 * 0.05 * k)
        samples.append((5.0 + 0.05 * k, deg, deg))
    sent = _push_through(GeometryPushPolicy(params, VehicleParams()), samples)
    times = [t for t, _ in sent]
    assert len(times) == 2 and 5.35 <= times[1] <= 5.4, times  # held still from 5.25 s: once


def test_px4_takes_two_changes_after_a_quiet_interval_then_one_an_interval() -> None:
    takes = Px4ParameterTakes(1.0)
    assert takes.takes_now(0.0) == 2
    takes.took(0.0)
    assert takes.takes_now(0.0) == 1
    takes.took(0.05)
    assert takes.takes_now(0.5) == 0 and takes.takes_now(1.0) == 1
    takes.took(1.0)
    assert takes.takes_now(1.9) == 0 and takes.takes_now(2.0) == 1 and takes.takes_now(4.0) == 2


def test_no_push_while_px4_would_not_take_it_and_a_correction_leaves_a_take_in_hand() -> None:
    params = GeometryUpdateParams(min_period_s=0.05, settle_s=0.0, px4_param_interval_s=1.0)
    policy = GeometryPushPolicy(params, VehicleParams())
    for t, deg in ((0.0, 90.0), (0.05, 80.0)):  # open, then a fold: after a quiet interval two at once
        due = policy.due(_beta(deg), t)
        assert due
        policy.sent(due, set(due), t)
    assert policy.due(_beta(70.0), 0.1) == {}  # PX4 takes nothing now
    assert policy.due(_beta(70.0), 1.0) == {}  # a correction: PX4's one take is the opening's
    assert policy.due(_beta(70.0), 2.0) != {}  # two in hand


Batches = list[tuple[float, dict[str, float]]]


def _push_through(policy: GeometryPushPolicy, folds: list[tuple[float, float, float]]) -> Batches:
    """Fly the policy over (time, arm 1, arm 2 [deg]) samples; every batch echoed at once."""
    sent: Batches = []
    for t, b1, b2 in folds:
        due = policy.due(_beta(b1, b2), t)
        if due:
            policy.sent(due, set(due), t)
            sent.append((round(t, 3), due))
    return sent


def test_a_fold_after_an_opening_goes_out_at_the_next_take() -> None:
    """Tuning draw 77 (mock): the frame met the entrance, backed off and went in again; a fold that had
    to wait for two takes in hand reached PX4 2 s late, the frame tipped over. A fold of the open
    geometry PX4 holds spends any take."""
    params = GeometryUpdateParams(min_period_s=0.05, settle_s=0.1, px4_param_interval_s=1.0)
    policy = GeometryPushPolicy(params, VehicleParams())
    sent = _push_through(policy, [(0.05 * k, 90.0, 90.0) for k in range(4)])  # open
    sent += _push_through(policy, [(5.0 + 0.05 * k, 40.0, 40.0) for k in range(6)])  # fold, ~5.1 s
    sent += _push_through(policy, [(5.5, 90.0, 90.0)])  # opening: PX4's second take at once
    sent += _push_through(policy, [(5.6 + 0.05 * k, 45.0, 45.0) for k in range(20)])  # in again
    times = [t for t, _ in sent]
    assert len(times) == 4 and 5.1 <= times[1] <= 5.15 and times[2] == 5.5, times
    # PX4's next take (the fold's + 1 s), not two in hand (the fold's + 2 s)
    assert times[1] + 1.0 <= times[3] <= times[1] + 1.05, times


def test_the_arms_opening_at_an_exit_get_the_open_geometry_at_once_from_the_take_kept_in_hand() -> None:
    """Real PX4 SITL's passageway seed 2: folded at 15.4 s, a 2 mm refinement took PX4's take at 16.15 s,
    the arms sprang open at 16.8-17.0 s and the open geometry waited for settling and a take until 18.2 s;
    PX4 pitched the open frame to 37 deg with the folded mix. Now the fold goes out once it holds, the
    refinement waits until PX4 has two takes in hand, and the opening goes out as it begins."""
    params = GeometryUpdateParams(min_period_s=0.05, settle_s=0.1, px4_param_interval_s=1.0)
    policy = GeometryPushPolicy(params, VehicleParams())
    samples = [(10.0 + 0.05 * k, 90.0, 90.0) for k in range(20)]  # hover, open: pushed once
    samples += [(15.2 + 0.05 * k, 90.0 - 300.0 * 0.05 * k, 90.0 - 300.0 * 0.05 * k) for k in range(5)]
    samples += [(15.45 + 0.05 * k, 32.0 - (3.0 if k > 12 else 0.0), 31.0) for k in range(27)]  # held, drifts
    samples += [(16.8, 85.0, 35.0), (16.85, 90.0, 60.0), (16.9, 90.0, 87.0), (16.95, 90.0, 90.0)]
    sent = _push_through(policy, samples)
    times = [t for t, _ in sent]
    # open at hover; the fold once held (15.45 + settle_s); the 3 deg drift of 16.1 s only once two takes
    # are in hand (2 s after the fold's: one is left); then the opening, once both arms are nearer their
    # stops than PX4's fold (16.9 s: one arm open and one folded at 16.8 s is not an opening)
    assert len(times) == 4 and times[0] < 11.0 and 15.55 <= times[1] <= 15.6, times
    assert times[1] + 1.0 <= times[2] <= times[1] + 1.05, times
    t_open, batch = sent[3]
    assert t_open == 16.9, times  # no settling: PX4 takes it at once
    open_values = policy.target(_beta(90.0)).as_params()
    assert batch == {n: open_values[n] for n in batch}  # the stops' geometry, not the half-open one
    assert policy.confirmed == pytest.approx(open_values)


def test_arms_that_open_part_of_the_way_or_one_arm_only_are_a_fold() -> None:
    params = GeometryUpdateParams(min_period_s=0.05, settle_s=0.1, px4_param_interval_s=1.0)
    policy = GeometryPushPolicy(params, VehicleParams())
    sent = _push_through(policy, [(0.05 * k, 40.0, 40.0) for k in range(6)])
    assert len(sent) == 1
    assert _push_through(policy, [(0.3 + 0.05 * k, 55.0, 55.0) for k in range(10)]) == []  # nearer 40 than 90
    # tuning draw 6 (mock): one arm open, the other held folded by the wall for 0.5 s; pushed as the open
    # geometry it rolled the frame over. It is a correction like any other: with two takes in hand.
    late = _push_through(policy, [(0.8 + 0.05 * k, 41.0, 90.0) for k in range(40)])
    assert len(late) == 1 and 1.05 <= late[0][0] <= 1.15, late  # settled at 0.9 s, two takes in hand at 1.1 s
    assert late[0][1] == pytest.approx({n: v for n, v in policy.target(_beta(41.0, 90.0)).as_params().items()
                                        if n in late[0][1]})
    assert _push_through(policy, [(3.0, 80.0, 90.0)])  # both nearer their stops: the opening


def test_an_arm_folding_while_the_other_opens_is_no_opening() -> None:
    params = GeometryUpdateParams(min_period_s=0.05, settle_s=0.1, px4_param_interval_s=1.0)
    policy = GeometryPushPolicy(params, VehicleParams())
    assert len(_push_through(policy, [(0.05 * k, 90.0, 30.0) for k in range(6)])) == 1  # one arm folded
    # the folded arm opens while the open one folds (a frame turning in a passage): still a fold
    assert _push_through(policy, [(0.4, 60.0, 85.0)]) == []
    assert _push_through(policy, [(0.45, 85.0, 85.0)])  # both near their stops: the opening at once
