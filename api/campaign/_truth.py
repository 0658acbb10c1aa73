"""What the demo's synthetic scenes are made of: drawn drag truths and the shape-effect region.

**Truth (issue 15.2).** Each projectile/medium pair's k and d1 are drawn by
``fitting.scattered_drag`` (lognormal about the scaling laws Eqs. 9-10,
log-standard deviations ``fitting.K_SCATTER`` = 0.10 and
``fitting.D1_SCATTER`` = 0.15, seeded by the campaign seed and the pair, so
a pair's truth does not depend on which other pairs are drawn); mass and
sizes are the catalogue's (Table I). The exponents recovered from such a
campaign are then a measurement, not a restatement of the laws.

**Shallow penetration (issue 15.1).** The paper (Sec. III, Fig. 2) finds a
single pair of k, d1 for all impact speeds "roughly for d > Dp/2 and
rho_p > 2 rho_g"; for lighter projectiles and shallower stops k and d1
depend on impact speed, which it attributes to the projectile's shape while
it is not yet immersed. ``fitting.shallow_impact_trajectory`` models that
effect (drag on the immersed part until Dp/2). The demo switches it on
*in the paper's region only* (:func:`shape_effect_reason`): applied to
every scene, the immersed-area model also bends the dense projectiles'
v(z) beyond what the paper saw. Measured with ``impactlab demo --shallow
all`` (seed 0): 8 of the 9 dense groups come out not constant (p from 0.03
down to 6e-9), their joint k move by +0.2 to +6 % (4-6 standard errors), and
no constant group is left to fit the exponents with, where the paper's
circles say the steel and tungsten-carbide balls have constant k and d1.
With the default ("region") the four light groups are not constant
(p <= 0.002) and the dense ones constant. So the region sets the physics of
each scene and the consistency test has to find it: groups with a scene in
the region are expected "not constant", the others "constant" (which should
fail only at the test's nominal 5 %: 0 of 9 at seed 0 once the contact's
error was honest, 3 of 9 before; see
``tests/api/campaign/test_demo_verdicts.py``). ``shallow="all"`` or ``"none"`` switch it on or
off everywhere instead (``impactlab demo --shallow``).
"""

from __future__ import annotations

import math

import fitting

SHALLOW_MODES = ("region", "all", "none")
"""Where the demo's scenes have shallow-penetration physics (module docstring)."""

SHAPE_EFFECT_DENSITY_RATIO = 2.0
"""rho_p / rho_g below which the paper's k, d1 depend on impact speed (Sec. III)."""

SHAPE_EFFECT_DEPTH_FRACTION = 0.5
"""d / Dp below which the paper's k, d1 depend on impact speed (Sec. III)."""


def drawn_truth(projectile: str, medium: str, *, seed: int) -> fitting.DragTruth:
    """The pair's true k [g/s^2] and d1 [cm]: ``fitting.scattered_drag`` with the default scatter."""
    return fitting.scattered_drag(projectile, medium, seed=seed)


def shape_effect_reason(projectile: str, medium: str, *, free_fall_cm: float,
                        k: float, d1: float) -> str | None:
    """Why a drop lies in the paper's shape-effect region, or None if it does not.

    Parameters
    ----------
    projectile, medium : str
        Catalogue slugs.
    free_fall_cm : float, cm
        Drop height (impact speed sqrt(2 g h)).
    k : float, g/s^2
    d1 : float, cm
        The scene's drag parameters (its final depth d is the
        constant-coefficient one, Eq. 3).

    Returns
    -------
    str or None
        ``"rho_p < 2 rho_g"`` or ``"d < Dp/2"`` (the first that holds), None
        outside the region.
    """
    proj = fitting.PROJECTILES[projectile]
    med = fitting.MEDIA[medium]
    if proj.density_g_cm3 < SHAPE_EFFECT_DENSITY_RATIO * med.density_g_cm3:
        return "rho_p < 2 rho_g"
    v0 = math.sqrt(2.0 * fitting.G_CM_S2 * float(free_fall_cm))
    depth = float(fitting.final_depth(v0, m=proj.mass_g, k=k, d1=d1))
    if depth < SHAPE_EFFECT_DEPTH_FRACTION * proj.diameter_cm:
        return "d < Dp/2"
    return None


def scene_is_shallow(mode: str, reason: str | None) -> bool:
    """Whether a scene gets shallow physics under ``mode`` (one of :data:`SHALLOW_MODES`)."""
    if mode not in SHALLOW_MODES:
        raise ValueError(f"`shallow` must be one of {list(SHALLOW_MODES)}, got {mode!r}")
    return mode == "all" or (mode == "region" and reason is not None)
