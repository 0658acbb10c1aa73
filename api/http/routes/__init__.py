"""One router module per resource of ``/api/v1``, listed in the order of the docs."""

from . import figures, predictions, recording, results, system, trials

ROUTERS = (system.router, trials.router, recording.router, results.router,
           predictions.router, figures.router)

__all__ = ["ROUTERS"]
