"""config/squeeze.yaml: the core's sections carry the paper's values and are validated strictly."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from squeeze_onboard.control import ControlParams
from squeeze_onboard.errors import ConfigError
from squeeze_onboard.estimation import EstimationParams
from squeeze_onboard.model import VehicleParams
from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

CONFIG = Path(__file__).resolve().parents[2] / "config" / "squeeze.yaml"
APP_MARKER = "# --- app sections below (runtime/params.py, drivers/params.py) ---"


def _load() -> dict:
    return load_yaml_mapping(CONFIG)


def test_core_sections_load_and_equal_the_dataclass_defaults() -> None:
    data = _load()
    assert data["schema_version"] == 1
    assert build_dataclass(VehicleParams, data["vehicle"], "vehicle") == VehicleParams()
    assert build_dataclass(ControlParams, data["control"], "control") == ControlParams()
    assert build_dataclass(EstimationParams, data["estimation"], "estimation") == EstimationParams()


def test_core_sections_come_first_and_the_app_marker_follows_them() -> None:
    lines = CONFIG.read_text(encoding="utf-8").splitlines()
    assert APP_MARKER in lines
    marker = lines.index(APP_MARKER)
    top = [ln.split(":")[0] for ln in lines[:marker] if ln and not ln.startswith((" ", "#"))]
    assert top == ["schema_version", "vehicle", "control", "estimation"]


def test_paper_values_are_the_defaults() -> None:
    v = VehicleParams()
    assert (v.center_mass_kg, v.arm_mass_kg, v.center_diameter_m, v.arm_length_m, v.arm_height_m) == (
        0.710, 0.095, 0.10, 0.125, -0.03)
    assert (v.spring_stiffness_nm_rad, v.full_width_m, v.folded_width_m) == (0.21, 0.41, 0.28)
    a = ControlParams().admittance
    assert (a.m_psi_s2, a.d_psi_s, a.k_psi) == (0.01, 0.2, 1.0)
    assert ControlParams().attitude.k_omega_d == 0.0  # the paper drops it in flight
    assert ControlParams().mode == "px4"


@pytest.mark.parametrize(
    ("section", "patch", "message"),
    [
        ("control", {"admittance": {"k_psi": "stiff"}}, r"control\.admittance\.k_psi: expected a number"),
        ("control", {"attitude": {"k_r_1_s2": [1.0, 2.0]}}, r"control\.attitude\.k_r_1_s2: expected a list"),
        ("control", {"attitude": {"k_omega_1_s": [1.0, -2.0, 3.0]}}, r"control\.attitude\.k_omega_1_s: must"),
        ("control", {"mode": "manual"}, r"control\.mode: must be one of"),
        ("control", {"position": {"max_tilt_deg": 95.0}}, r"control\.position\.max_tilt_deg: must be <= 80"),
        ("control", {"positon": {}}, r"control\.positon: unknown key"),
        ("estimation", {"mocap": {"gate_sigma": 0.0}}, r"estimation\.mocap\.gate_sigma: must be > 0"),
        ("estimation", {"arm_angles": {"rest_rate_rad_s": 0.1}}, r"arm_angles\.rest_rate_rad_s: unknown"),
        ("estimation", {"mocap": {"max_rejections": 2.5}}, r"estimation\.mocap\.max_rejections: expected an"),
    ],
)
def test_bad_values_name_their_key(section: str, patch: dict, message: str) -> None:
    cls = {"control": ControlParams, "estimation": EstimationParams}[section]
    with pytest.raises(ConfigError, match=message):
        build_dataclass(cls, patch, section)


def test_degree_keys_convert_at_the_edge() -> None:
    c = build_dataclass(ControlParams, {"position": {"max_tilt_deg": 30.0}}, "control")
    assert c.position.max_tilt_rad == pytest.approx(math.radians(30.0))
    e = build_dataclass(EstimationParams, {"arm_angles": {"rest_rate_deg_s": 4.0}}, "estimation")
    assert e.arm_angles.rest_rate_rad_s == pytest.approx(math.radians(4.0))
