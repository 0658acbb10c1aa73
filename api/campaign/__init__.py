"""The demo campaign and the paper's figures: which drops the demo records,
the analysis of a store (per-trial and joint fits per projectile and medium,
the scaling exponents) and Figs. 1-5.

May import ``api.core``, ``api.store``, ``api.pipeline`` and ``api.jobs``;
knows nothing of HTTP or argument parsing.
"""

from ._analysis import (COVERAGE, PAPER_EXPONENTS, SCALING_LABELS, CampaignAnalysis, GroupResult,
                        TrialResult, analyse_store, scaling_fits, truth_exponents)
from ._demo import (QUICK_HEIGHTS_CM, TrialSpec, campaign_specs, run_campaign,
                    trial_meta_from_recording, within)
from ._figure_cache import (cached_figure, cached_figures, figure_cache_path, figure_state,
                            selection_summary, write_store_figures)
from ._figures import (FIGURES, FORMATS, figure_bytes, figure_png, medium_color, render_figure,
                       write_figures)
from api.pipeline import cut_segment as stored_segment
from ._truth import SHALLOW_MODES, drawn_truth, scene_is_shallow, shape_effect_reason

__all__ = [
    "COVERAGE", "FIGURES", "PAPER_EXPONENTS", "QUICK_HEIGHTS_CM", "SCALING_LABELS", "SHALLOW_MODES",
    "CampaignAnalysis", "GroupResult", "TrialResult", "TrialSpec", "analyse_store",
    "campaign_specs", "drawn_truth", "figure_png", "run_campaign", "scaling_fits",
    "scene_is_shallow", "shape_effect_reason", "stored_segment", "trial_meta_from_recording",
    "truth_exponents", "within", "write_figures", "FORMATS", "cached_figure", "cached_figures",
    "figure_bytes", "figure_cache_path", "selection_summary", "figure_state", "medium_color", "render_figure",
    "write_store_figures",
]
