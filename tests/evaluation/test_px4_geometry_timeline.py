"""tools/px4_geometry_timeline.py: what PX4's folded mix does on an open frame (the model's matrices)."""

from __future__ import annotations

from pathlib import Path

import pytest

from squeeze_onboard.evaluation.runners import load_tool_module

timeline = load_tool_module("tools/px4_geometry_timeline.py")


def test_a_folded_mix_on_an_open_frame_turns_yaw_and_thrust_into_pitch() -> None:
    m = timeline.coupling(30.0)
    folded_on_open, open_on_folded = m["px4_folded_on_open_frame"], m["px4_open_on_folded_frame"]
    # rows and columns: thrust, roll, pitch, yaw
    assert folded_on_open[2][3] == pytest.approx(3.383, abs=0.01)  # a yaw demand: 3.4 times as much pitch
    assert folded_on_open[2][0] == pytest.approx(0.035, abs=0.002)  # thrust: N m of pitch per newton
    assert folded_on_open[1][1] == pytest.approx(2.0, abs=0.01)  # roll twice what was asked
    assert open_on_folded[2][3] == pytest.approx(-3.383, abs=0.01)  # the other way round: the other sign
    assert timeline.coupling(90.0)["px4_folded_on_open_frame"][2][3] == pytest.approx(0.0, abs=1e-9)


def test_a_folder_without_a_px4_log_is_refused_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert timeline.main([str(tmp_path)]) == 2
    assert "no PX4 ULog" in capsys.readouterr().err
