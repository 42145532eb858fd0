"""The evaluation suite (issue 5): jobs, engines, metrics, summaries and the generated docs/RESULTS.md.

Public API:

* :mod:`.metrics`: pure functions over ground-truth arrays (``evaluate_flight``, ``height_loss_m``,
  ``contact_episodes``, ...);
* ``score_flight(truth_csv, world, flight_log=...)``: all of them for one flown mission, from the
  simulator's ground-truth CSV (the call for the demo's summary);
* :class:`FlightJob` / :class:`FlightRecord`: the job spec and its result; ``executor.run_jobs`` runs
  many on the local process pool or a Dask scheduler, resumably (``store.ResultStore``);
* ``traces.load_ground_truth_csv``: the simulator's CSV as a ``FlightTrace``;
* ``cli_main(argv)``: the ``evaluate`` command line (tools/evaluate.py, ``squeeze-onboard evaluate``).
"""

from squeeze_onboard.evaluation.cli import cli_main
from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord
from squeeze_onboard.evaluation.metrics import FlightMetrics, MetricParams, ObstacleSpan, evaluate_flight
from squeeze_onboard.evaluation.runners import score_flight

__all__ = [
    "FlightJob",
    "FlightMetrics",
    "FlightRecord",
    "MetricParams",
    "ObstacleSpan",
    "cli_main",
    "evaluate_flight",
    "score_flight",
]
