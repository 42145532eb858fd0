"""The evaluation suite (issue 5): jobs, engines, metrics, summaries and the generated docs/RESULTS.md.

Public API:

* :mod:`.metrics`: pure functions over ground-truth arrays (``evaluate_flight``, ``height_loss_m``,
  ``contact_episodes``, ...); the app's demo summary may call them directly;
* :class:`FlightJob` / :class:`FlightRecord`: the job spec and its result; ``run_jobs`` runs many on the
  local process pool or a Dask scheduler, resumably (``ResultStore``);
* ``load_ground_truth_csv``: the simulator's CSV as a ``FlightTrace``;
* ``cli_main(argv)``: the ``evaluate`` command line (tools/evaluate.py, ``squeeze-onboard evaluate``).
"""

from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord
from squeeze_onboard.evaluation.metrics import FlightMetrics, MetricParams, ObstacleSpan, evaluate_flight


def cli_main(argv: "list[str] | None" = None) -> int:
    """The ``evaluate`` command line; imported lazily so ``import squeeze_onboard.evaluation`` stays light."""
    from squeeze_onboard.evaluation.cli import cli_main as _main

    return _main(argv)


__all__ = [
    "FlightJob",
    "FlightMetrics",
    "FlightRecord",
    "MetricParams",
    "ObstacleSpan",
    "cli_main",
    "evaluate_flight",
]
