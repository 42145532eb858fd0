"""CI subset of the fault matrix (tools/fault_matrix.py --quick): app + squeeze-sim as two processes, a
mocap loss, a MAVLink link loss and a SIGKILL with a restart, each mid-flight in the passageway; zero
crashes, zero re-arms, landed and disarmed (docs/SAFETY.md, "Fault matrix")."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
QUICK_TIMEOUT_S = 240.0  # 3 flights, 2 at once: about 100 s

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_the_quick_fault_matrix_passes(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "fault_matrix.py"), "--quick", "--json", "--out",
         str(tmp_path)],
        capture_output=True, text=True, timeout=QUICK_TIMEOUT_S, cwd=ROOT,
    )
    rows = json.loads(result.stdout)
    assert len(rows) == 3
    failed = {r["row"]: (r["why"], r["app_log_tail"]) for r in rows if not r["passed"]}
    assert not failed, failed
    assert result.returncode == 0, result.stderr[-2000:]
    assert all(r["arm_count"] == 1 and not r["crashed"] for r in rows)
