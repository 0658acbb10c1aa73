"""Time budgets for the package's solvers: a deadline that the ODE integrations honour.

Every iterative routine is bounded by a count (Newton steps, right-hand-side
evaluations, horizon growth), which makes the answers reproducible; a count
does not bound the time, and the ODE's evaluations cost from 1 us (DOP853)
to tens of us (Radau, with its linear algebra). A service that must answer
within a time sets one with :func:`time_budget`: inside it, an integration
that passes the deadline raises :class:`SolverBudgetExceeded` naming the
budget. The deadline belongs to the thread that set it (requests computed
in worker threads each have their own).
"""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager

from ._errors import SolverBudgetExceeded

__all__ = ["time_budget"]

_local = threading.local()


@contextmanager
def time_budget(seconds: float):
    """Within the block, the solvers of this thread raise past ``seconds`` of wall time.

    Parameters
    ----------
    seconds : float
        The budget, > 0 (a nested budget cannot extend the one around it).

    Raises
    ------
    ValueError
        If `seconds` is not a positive number.

    Examples
    --------
    >>> from fitting import time_to_stop
    >>> with time_budget(5.0):
    ...     t_stop = time_to_stop(300.0, m=66.9, k=1e5, d1=5.0)
    """
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not seconds > 0:
        raise ValueError(f"`seconds` must be a positive number, got {seconds!r}")
    outer = getattr(_local, "budget", None)  # (deadline, seconds) around this block
    budget = (time.monotonic() + float(seconds), float(seconds))
    _local.budget = budget if outer is None or budget[0] < outer[0] else outer
    try:
        yield
    finally:
        _local.budget = outer


def check_time_budget(where: str) -> None:
    """Raise SolverBudgetExceeded when this thread's :func:`time_budget` has run out."""
    budget = getattr(_local, "budget", None)
    if budget is not None and time.monotonic() > budget[0]:
        raise SolverBudgetExceeded(
            f"{where} ran past its time budget of {budget[1]:g} s (fitting.time_budget):"
            " ask for less extreme parameters")
