"""The demo campaign and the paper's figures: which drops the demo records,
the analysis of a store (per-trial and joint fits per projectile and medium,
the scaling exponents) and Figs. 1-5.

May import ``api.core``, ``api.store``, ``api.pipeline`` and ``api.jobs``;
knows nothing of HTTP or argument parsing.
"""

from ._analysis import (PAPER_EXPONENTS, SCALING_LABELS, CampaignAnalysis, GroupResult,
                        TrialResult, analyse_store, scaling_fits)
from ._demo import QUICK_HEIGHTS_CM, campaign_specs, run_campaign, trial_meta_from_recording, within
from ._figures import FIGURES, figure_png, write_figures

__all__ = [
    "FIGURES", "PAPER_EXPONENTS", "QUICK_HEIGHTS_CM", "SCALING_LABELS", "CampaignAnalysis",
    "GroupResult", "TrialResult", "analyse_store", "campaign_specs", "figure_png",
    "run_campaign", "scaling_fits", "trial_meta_from_recording", "within", "write_figures",
]
