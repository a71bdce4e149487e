"""Work-precision, cost-growth and stability benchmark of the chain's solvers, with peers.

Run ``python -m fingertip_model.benchmark`` (or ``fingertip-bench``); ``--quick`` is the
reduced run the test uses. The report lands in docs/benchmarks/ (README.md, results.json,
PNG plots). Peers (MuJoCo, Siconos) are benchmark dependencies only: a missing one is
skipped and the report says why; ``--install`` installs it first (pip, apt-get).
"""

from fingertip_model.benchmark.measures import Errors, compare, stick_slip_events

__all__ = ["Errors", "compare", "stick_slip_events"]
