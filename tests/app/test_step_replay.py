"""The control step's outputs do not change while it is made cheaper (tests/app/step_replay.py).

The recorded input sequence runs through the app in each control mode; every step's output, flight-log
row and MAVLink bytes must equal, bit for bit, what the code produced when ``data/step_replay.json``
was recorded.
"""

from __future__ import annotations

import json
import os

import pytest

from tests.app import step_replay


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(step_replay.GOLDEN.read_text())


@pytest.mark.parametrize("mode", step_replay.MODES)
def test_replay_is_bit_identical_to_the_recording(mode: str, golden: dict) -> None:
    records = step_replay.replay(mode)
    expected = golden[mode]
    assert len(records) == expected["steps"], "the replay ran a different number of steps"
    for i, record in enumerate(records):
        if step_replay.digest(record) != expected["digests"][i]:
            full = expected["full"].get(str(i))
            detail = f"\nnow:      {record}\nrecorded: {full}" if full is not None else ""
            pytest.fail(
                f"{mode}: step {i} differs from the recording (recorded with OPENBLAS_CORETYPE=Haswell, "
                f"which tools/run-tests sets; here {os.environ.get('OPENBLAS_CORETYPE')!r}){detail}"
            )
