#!/usr/bin/env python3
"""The paper's Table "Validation of moment of inertia formulation" (table:moi) recomputed beside its numbers.

For each printed configuration: our J(beta1, beta2) (eq. moi, Table moi_calc, lumped model with the paper's
M, m, D, l, h), the paper's lumped-model columns and its SolidWorks columns. Off-diagonal entries are shown
as the paper prints them, as products of inertia P_xy = sum m x y (the tensor holds -P_xy).

Usage: tools/moi_table.py [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from squeeze_onboard.model import VehicleParams, mass_properties

KEYS = ("Jxx", "Jyy", "Jzz", "Jxy", "Jyz", "Jzx")
# (beta1, beta2) [deg] -> (lumped model, SolidWorks), in the paper's column order, kg m^2.
PAPER = {
    (90.0, 90.0): ((0.0037, 0.0037, 0.0067, 0.0, 0.0, 0.0), (0.0036, 0.0038, 0.0064, 0.0, 0.0, 0.0)),
    (45.0, 45.0): ((0.0023, 0.0050, 0.0062, 0.0, 0.0, -0.0002), (0.0028, 0.0042, 0.0060, 0.0, 0.0, -0.0002)),
    (60.0, 30.0): ((0.0022, 0.0050, 0.0062, -0.0001, 0.0002, 0.0001),
                   (0.0027, 0.0042, 0.0059, -0.0001, 0.0002, 0.0001)),
}


def ours(params: VehicleParams, beta1_deg: float, beta2_deg: float) -> tuple[float, ...]:
    J = mass_properties(params, math.radians(beta1_deg), math.radians(beta2_deg)).inertia_kg_m2
    return (float(J[0, 0]), float(J[1, 1]), float(J[2, 2]), float(-J[0, 1]), float(-J[1, 2]), float(-J[2, 0]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    params = VehicleParams()
    rows: list[dict[str, Any]] = []
    for (b1, b2), (lumped, solid) in PAPER.items():
        mine = ours(params, b1, b2)
        rows.append({
            "beta1_deg": b1,
            "beta2_deg": b2,
            "ours": dict(zip(KEYS, mine, strict=True)),
            "paper_lumped": dict(zip(KEYS, lumped, strict=True)),
            "paper_solidworks": dict(zip(KEYS, solid, strict=True)),
            "max_diag_error_vs_paper_lumped": float(np.max(np.abs(np.subtract(mine[:3], lumped[:3])))),
            "max_offdiag_error_vs_paper_lumped": float(np.max(np.abs(np.subtract(mine[3:], lumped[3:])))),
            "max_diag_error_vs_solidworks": float(np.max(np.abs(np.subtract(mine[:3], solid[:3])))),
        })
    summary = {
        "rows": rows,
        "max_diag_error_vs_paper_lumped": max(r["max_diag_error_vs_paper_lumped"] for r in rows),
        "max_offdiag_error_vs_paper_lumped": max(r["max_offdiag_error_vs_paper_lumped"] for r in rows),
        "max_diag_error_vs_solidworks": max(r["max_diag_error_vs_solidworks"] for r in rows),
        "note": "off-diagonals are products of inertia (sum m x y), as the paper prints them",
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    head = "  ".join(f"{k:>8s}" for k in KEYS)
    print(f"{'config':14s} {'source':11s} {head}")
    for r in rows:
        label = f"b=({r['beta1_deg']:.0f},{r['beta2_deg']:.0f})"
        for src in ("ours", "paper_lumped", "paper_solidworks"):
            vals = "  ".join(f"{r[src][k]:8.5f}" for k in KEYS)
            print(f"{label:14s} {src.replace('paper_', ''):11s} {vals}")
            label = ""
    print(f"max |ours - paper lumped|: diagonal {summary['max_diag_error_vs_paper_lumped']:.2e}, "
          f"products {summary['max_offdiag_error_vs_paper_lumped']:.2e} kg m^2; "
          f"diagonal vs SolidWorks {summary['max_diag_error_vs_solidworks']:.2e} kg m^2")
    return 0


if __name__ == "__main__":
    sys.exit(main())
