#!/usr/bin/env python3
"""Run the SQUEEZE evaluation suite: `tools/evaluate.py --mode quick|full [--json] [--write-docs]`.

Thin wrapper over squeeze_onboard.evaluation.cli_main; see docs/EVALUATION.md for every option.
"""

from __future__ import annotations

import sys
from pathlib import Path

# Run from a checkout without installing: the package sits beside tools/.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from squeeze_onboard.evaluation import cli_main

if __name__ == "__main__":
    sys.exit(cli_main(sys.argv[1:]))
