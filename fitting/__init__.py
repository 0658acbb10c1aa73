"""Force law, exact solution, depth prediction, fits and materials scaling.

Pure physics and statistics on numpy/scipy, in CGS units (cm, s, g, dyn).
The public names are listed in ``__all__``; code lives in private modules.
"""

G_CM_S2 = 980.0
"""Gravitational acceleration used by default everywhere [cm/s^2] (the paper's value)."""

from ._depth import final_depth, speed_at_depth  # noqa: E402
from ._errors import ImpactNotFound, NoRealDepth  # noqa: E402
from ._fit import fit_trial, fit_trials  # noqa: E402
from ._impact import Impact, locate_impact  # noqa: E402
from ._materials import (  # noqa: E402
    MEDIA,
    PROJECTILES,
    Medium,
    Projectile,
    empirical_depth,
    predict_depth,
    predict_drag,
)
from ._results import DragFit, JointDragFit  # noqa: E402
from ._scaling import ScalingFit, scaling_exponents, scaling_record  # noqa: E402
from ._trajectory import impact_trajectory, time_to_stop  # noqa: E402

__all__ = [
    "G_CM_S2",
    "final_depth",
    "speed_at_depth",
    "impact_trajectory",
    "time_to_stop",
    "fit_trial",
    "fit_trials",
    "DragFit",
    "JointDragFit",
    "Impact",
    "locate_impact",
    "NoRealDepth",
    "ImpactNotFound",
    "Projectile",
    "Medium",
    "PROJECTILES",
    "MEDIA",
    "predict_drag",
    "empirical_depth",
    "predict_depth",
    "ScalingFit",
    "scaling_exponents",
    "scaling_record",
]
