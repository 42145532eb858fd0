"""Fixtures of the evaluation tests (helpers live in eval_synthetic.py)."""

from __future__ import annotations

import pytest
from eval_synthetic import Synthetic, make_flight


@pytest.fixture
def synthetic() -> Synthetic:
    return make_flight()
