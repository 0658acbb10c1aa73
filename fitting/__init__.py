"""Force law, exact solution, depth prediction, fits and materials scaling.

Pure physics and statistics on numpy/scipy, in CGS units (cm, s, g, dyn).
The public names are listed in ``__all__``; code lives in private modules.
"""

from ._budget import time_budget
from ._constants import CONSISTENCY_LEVEL, G_CM_S2
from ._depth import final_depth, speed_at_depth
from ._errors import ImpactNotFound, NoRealDepth, SolverBudgetExceeded
from ._fit import fit_trial, fit_trials
from ._impact import Impact, locate_impact
from ._materials import (
    D1_PREFACTOR,
    EMPIRICAL_DEPTH_PREFACTOR,
    K_PREFACTOR,
    MEDIA,
    PROJECTILES,
    Medium,
    Projectile,
    empirical_depth,
    predict_depth,
    predict_drag,
)
from ._results import DragFit, JointDragFit, json_safe
from ._shallow import SHAPES as SHALLOW_SHAPES
from ._shallow import ShallowImpact, immersed_fraction, shallow_impact, shallow_impact_trajectory
from ._segment_noise import ContactNoise, SegmentNoise, segment_noise
from ._track_noise import TrackNoise
from ._scatter import D1_SCATTER, K_SCATTER, DragTruth, scattered_drag
from ._scaling import ScalingFit, scaling_exponents, scaling_record
from ._trajectory import impact_trajectory, stop_trajectory, time_to_stop

__all__ = [
    "json_safe",
    "G_CM_S2",
    "CONSISTENCY_LEVEL",
    "EMPIRICAL_DEPTH_PREFACTOR",
    "D1_PREFACTOR",
    "K_PREFACTOR",
    "final_depth",
    "speed_at_depth",
    "impact_trajectory",
    "time_to_stop",
    "stop_trajectory",
    "immersed_fraction",
    "shallow_impact",
    "shallow_impact_trajectory",
    "ShallowImpact",
    "SHALLOW_SHAPES",
    "fit_trial",
    "fit_trials",
    "segment_noise",
    "SegmentNoise",
    "ContactNoise",
    "TrackNoise",
    "DragFit",
    "JointDragFit",
    "Impact",
    "locate_impact",
    "NoRealDepth",
    "ImpactNotFound",
    "SolverBudgetExceeded",
    "time_budget",
    "Projectile",
    "Medium",
    "PROJECTILES",
    "MEDIA",
    "predict_drag",
    "empirical_depth",
    "predict_depth",
    "DragTruth",
    "scattered_drag",
    "K_SCATTER",
    "D1_SCATTER",
    "ScalingFit",
    "scaling_exponents",
    "scaling_record",
]
