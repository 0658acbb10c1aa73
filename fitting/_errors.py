"""Domain errors of the fitting package (ValueError subclasses, and one RuntimeError)."""

from __future__ import annotations

__all__ = ["NoRealDepth", "ImpactNotFound", "SolverBudgetExceeded"]


class NoRealDepth(ValueError):
    """The requested penetration depth has no real, physical solution.

    Raised for a Lambert-W argument below the branch point -1/e, and by
    :func:`fitting.predict_depth` when the total drop distance ``H`` is
    shorter than the depth the projectile reaches when released at rest on
    the surface (no free-fall height ``h >= 0`` gives ``h + d(h) = H``).
    """


class ImpactNotFound(ValueError):
    """A track holds no recognisable impact (no contact or no deceleration)."""


class SolverBudgetExceeded(RuntimeError):
    """A numerical routine reached its iteration or evaluation budget without an answer.

    Every iterative routine of the package is bounded (Newton steps, ODE
    right-hand-side evaluations, horizon growth); past its budget it raises
    this instead of running on. The message names the routine, the budget and
    the arguments that made it expensive.
    """
