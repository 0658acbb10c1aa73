"""Materials catalogue (paper Tables I and II) and the drag scaling laws.

Projectile densities are *effective*: projectile plus rod mass divided by the
projectile volume (Table I). Table I gives only ranges for the steel spheres
(7.96-159 g/cm^3 over Dp = 5.08 ... 0.3175 cm) and the aluminium cylinders
(2.89-4.26 g/cm^3). We assign each size ``rho_p = rho_solid + m_rod / V``
with one rod of fixed mass per family and ``(rho_solid, m_rod)`` calibrated
so the largest projectile gets the low end and the smallest the high end of
the published range exactly:

* steel spheres: rho_solid = 7.9231 g/cm^3, m_rod = 2.5318 g, giving
  7.96 (5.08 cm), 8.218 (2.54), 10.28 (1.27), 26.81 (0.635), 159.0 (0.3175);
* aluminium cylinders (volume pi Dp^2 Lp / 4): rho_solid = 2.7655 g/cm^3,
  m_rod = 2.4044 g, giving 2.89 (1.27 x 15.24 cm) ... 4.26 (0.635 x 5.08 cm).

Both calibrations land on plausible solid densities (steel 7.9, aluminium
2.7-2.8) and similar rod masses, which supports the assignment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._constants import G_CM_S2
from ._checks import check_positive
from ._depth import final_depth
from ._errors import NoRealDepth

__all__ = [
    "Projectile",
    "Medium",
    "PROJECTILES",
    "MEDIA",
    "predict_drag",
    "empirical_depth",
    "predict_depth",
    "EMPIRICAL_DEPTH_PREFACTOR",
    "D1_PREFACTOR",
    "K_PREFACTOR",
]

D1_PREFACTOR = 0.25
"""Eq. 9: d1 / Dp' = (0.25 / mu) (rho_p / rho_g)."""
K_PREFACTOR = 12.0
"""Eq. 10: k Dp' / (m g) = 12 mu (rho_g / rho_p)^(1/2)."""
EMPIRICAL_DEPTH_PREFACTOR = 0.14
"""Eq. 12: d = 0.14 mu^-1 (rho_p / rho_g)^(1/2) Dp'^(2/3) H^(1/3) (the paper's empirical prefactor)."""
DEPTH_PREFACTOR = EMPIRICAL_DEPTH_PREFACTOR
"""Former name of :data:`EMPIRICAL_DEPTH_PREFACTOR` (kept for existing callers)."""


@dataclass(frozen=True)
class Projectile:
    """A projectile of Table I.

    Attributes
    ----------
    name : str
        Human-readable name.
    shape : {"sphere", "cylinder"}
        Cylinders fall lengthwise, axis horizontal.
    density_g_cm3 : float
        Effective density: projectile plus rod mass over projectile volume.
    diameter_cm : float
        Sphere or cylinder diameter Dp.
    length_cm : float or None
        Cylinder length Lp (None for spheres).
    """

    name: str
    shape: str
    density_g_cm3: float
    diameter_cm: float
    length_cm: float | None = None

    def __post_init__(self):
        if self.shape not in ("sphere", "cylinder"):
            raise ValueError(f"`shape` must be 'sphere' or 'cylinder', got {self.shape!r}")
        for field in ("density_g_cm3", "diameter_cm"):
            value = getattr(self, field)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"`{field}` must be a finite number > 0, got {value!r}")
        if self.shape == "cylinder":
            if not (isinstance(self.length_cm, (int, float)) and math.isfinite(self.length_cm)
                    and self.length_cm > 0):
                raise ValueError(f"`length_cm` must be a finite number > 0 for a cylinder, "
                                 f"got {self.length_cm!r}")
        elif self.length_cm is not None:
            raise ValueError(f"`length_cm` must be None for a sphere, got {self.length_cm!r}")
        # the derived volume and mass must be normal floats: a diameter of 1e-320 gives a
        # volume of 0 (and k = 0), one of 1e300 overflows (OverflowError in Python floats)
        try:
            volume = self.volume_cm3
            mass = self.density_g_cm3 * volume
        except OverflowError:
            volume = mass = math.inf
        tiny = np.finfo(float).tiny
        if not (tiny <= volume < math.inf):
            raise ValueError(
                f"`diameter_cm` must give a projectile volume in [{tiny:.3g}, inf) cm^3, got "
                f"diameter {self.diameter_cm!r} cm (volume {volume:.6g} cm^3)")
        if not (tiny <= mass < math.inf):
            raise ValueError(
                f"`density_g_cm3` x volume must give a mass in [{tiny:.3g}, inf) g, got "
                f"{self.density_g_cm3!r} g/cm^3 x {volume:.6g} cm^3 = {mass:.6g} g")

    @property
    def volume_cm3(self) -> float:
        """Projectile volume [cm^3]."""
        if self.shape == "sphere":
            return math.pi * self.diameter_cm * self.diameter_cm * self.diameter_cm / 6.0
        return math.pi * self.diameter_cm * self.diameter_cm * self.length_cm / 4.0

    @property
    def mass_g(self) -> float:
        """Total mass including rod [g] (density times volume)."""
        return self.density_g_cm3 * self.volume_cm3

    @property
    def effective_diameter_cm(self) -> float:
        """Dp': Dp for spheres, (3 pi / 8) Dp for horizontal cylinders [cm]."""
        factor = 1.0 if self.shape == "sphere" else 3.0 * math.pi / 8.0
        return factor * self.diameter_cm

    def to_dict(self) -> dict:
        """Plain JSON-safe dict (with derived mass_g and effective_diameter_cm)."""
        return {
            "name": self.name, "shape": self.shape, "density_g_cm3": self.density_g_cm3,
            "diameter_cm": self.diameter_cm, "length_cm": self.length_cm,
            "mass_g": self.mass_g, "effective_diameter_cm": self.effective_diameter_cm,
        }


@dataclass(frozen=True)
class Medium:
    """A granular medium of Table II.

    Attributes
    ----------
    name : str
    density_g_cm3 : float
        Bulk (packing) density rho_g.
    repose_angle_deg : float
        Drainage angle of repose theta_r.
    grain_size_mm : tuple of float
        (smallest, largest) grain diameter; for rice (short, long) axis.
    """

    name: str
    density_g_cm3: float
    repose_angle_deg: float
    grain_size_mm: tuple[float, float]

    def __post_init__(self):
        if not (isinstance(self.density_g_cm3, (int, float)) and math.isfinite(self.density_g_cm3)
                and self.density_g_cm3 > 0):
            raise ValueError(f"`density_g_cm3` must be a finite number > 0, got {self.density_g_cm3!r}")
        if not (isinstance(self.repose_angle_deg, (int, float)) and 0 < self.repose_angle_deg < 90):
            raise ValueError(f"`repose_angle_deg` must be in (0, 90), got {self.repose_angle_deg!r}")
        if not self.mu > 0:  # an angle of 1e-320 degrees underflows to mu = 0
            raise ValueError(f"`repose_angle_deg` must give mu = tan(theta_r) > 0, got "
                             f"{self.repose_angle_deg!r} (mu underflows to 0)")

    @property
    def mu(self) -> float:
        """Internal friction coefficient tan(theta_r)."""
        return math.tan(math.radians(self.repose_angle_deg))

    def to_dict(self) -> dict:
        """Plain JSON-safe dict (with derived mu)."""
        return {
            "name": self.name, "density_g_cm3": self.density_g_cm3,
            "repose_angle_deg": self.repose_angle_deg,
            "grain_size_mm": list(self.grain_size_mm), "mu": self.mu,
        }


def _rod_calibration(volume_large: float, volume_small: float, rho_low: float, rho_high: float):
    """(rho_solid, m_rod) with rho_solid + m_rod / V hitting both range ends."""
    rod = (rho_high - rho_low) / (1.0 / volume_small - 1.0 / volume_large)
    return rho_low - rod / volume_large, rod


_STEEL_DIAMETERS = (5.08, 2.54, 1.27, 0.635, 0.3175)
_CYL_DIAMETERS = (1.27, 0.635)
_CYL_LENGTHS = (5.08, 10.16, 15.24)


def _sphere_volume(d):
    return math.pi * d**3 / 6.0


def _cylinder_volume(d, length):
    return math.pi * d**2 * length / 4.0


STEEL_SOLID_G_CM3, STEEL_ROD_G = _rod_calibration(
    _sphere_volume(5.08), _sphere_volume(0.3175), 7.96, 159.0)
ALUMINUM_SOLID_G_CM3, ALUMINUM_ROD_G = _rod_calibration(
    _cylinder_volume(1.27, 15.24), _cylinder_volume(0.635, 5.08), 2.89, 4.26)


def _slug_size(value: float) -> str:
    return f"{value:g}".replace(".", "p")


def _build_projectiles() -> dict[str, Projectile]:
    table = {
        "hollow_pp_ball": Projectile("Hollow PP ball", "sphere", 0.51, 2.54),
        "wood_ball": Projectile("Wood ball", "sphere", 0.95, 2.54),
        "delrin_ball": Projectile("Delrin ball", "sphere", 1.65, 2.54),
        "ptfe_ball": Projectile("PTFE ball", "sphere", 2.46, 2.54),
        "tungsten_carbide_ball": Projectile("Tungsten carbide ball", "sphere", 15.3, 2.54),
    }
    for d in _STEEL_DIAMETERS:
        rho = STEEL_SOLID_G_CM3 + STEEL_ROD_G / _sphere_volume(d)
        table[f"steel_ball_{_slug_size(d)}cm"] = Projectile(f"Steel ball {d:g} cm", "sphere", rho, d)
    for d in _CYL_DIAMETERS:
        for length in _CYL_LENGTHS:
            rho = ALUMINUM_SOLID_G_CM3 + ALUMINUM_ROD_G / _cylinder_volume(d, length)
            slug = f"aluminum_cylinder_{_slug_size(d)}x{_slug_size(length)}cm"
            table[slug] = Projectile(f"Aluminum cylinder {d:g} x {length:g} cm", "cylinder", rho, d, length)
    return table


PROJECTILES: dict[str, Projectile] = _build_projectiles()
"""Table I projectiles by slug, e.g. "steel_ball_2p54cm", "aluminum_cylinder_1p27x5p08cm"."""

MEDIA: dict[str, Medium] = {
    "glass_beads": Medium("Glass beads", 1.45, 24.0, (0.25, 0.35)),
    "rice": Medium("Rice", 0.77, 35.0, (2.0, 8.0)),
    "beach_sand": Medium("Beach sand", 1.51, 36.0, (0.2, 0.8)),
    "sugar": Medium("Sugar", 0.89, 40.0, (0.4, 0.7)),
}
"""Table II granular media by slug."""


def _resolve(value, table: dict, kind, name: str):
    if isinstance(value, kind):
        return value
    if isinstance(value, str):
        try:
            return table[value]
        except KeyError:
            raise ValueError(f"`{name}` must be one of {sorted(table)}, got {value!r}") from None
    raise TypeError(f"`{name}` must be a {kind.__name__} or a catalogue slug, got {type(value).__name__}")


def predict_drag(projectile, medium, *, g=G_CM_S2):
    """Drag parameters (k, d1) from the scaling laws (paper Eqs. 9-10).

    Parameters
    ----------
    projectile : Projectile or str
        A projectile or a key of ``PROJECTILES``.
    medium : Medium or str
        A medium or a key of ``MEDIA``.
    g : float, cm/s^2

    Returns
    -------
    k : float, g/s^2
        ``12 mu (rho_g/rho_p)^(1/2) m g / Dp'``.
    d1 : float, cm
        ``(0.25/mu) (rho_p/rho_g) Dp'``.

    Examples
    --------
    >>> k, d1 = predict_drag("steel_ball_2p54cm", "glass_beads")
    >>> p, med = PROJECTILES["steel_ball_2p54cm"], MEDIA["glass_beads"]
    >>> bool(np.isclose(d1 / p.effective_diameter_cm, 0.25 / med.mu * p.density_g_cm3 / 1.45))
    True
    """
    projectile = _resolve(projectile, PROJECTILES, Projectile, "projectile")
    medium = _resolve(medium, MEDIA, Medium, "medium")
    g = float(check_positive(g, "g"))
    ratio = _density_ratio(projectile, medium)
    dp = projectile.effective_diameter_cm
    with np.errstate(over="ignore", under="ignore"):
        d1 = float(np.float64(dp) * D1_PREFACTOR / medium.mu * ratio)
        k = float(np.float64(K_PREFACTOR) * medium.mu / math.sqrt(ratio) * projectile.mass_g * g / dp)
    _check_drag(k, d1, projectile, medium)
    return k, d1


def _density_ratio(projectile: Projectile, medium: Medium) -> float:
    """rho_p / rho_g, refused when it over- or underflows (named arguments)."""
    ratio = projectile.density_g_cm3 / medium.density_g_cm3
    if not (np.finfo(float).tiny <= ratio < math.inf):
        raise ValueError(
            f"`projectile.density_g_cm3` / `medium.density_g_cm3` must be a normal float > 0, got "
            f"{projectile.density_g_cm3!r} / {medium.density_g_cm3!r} = {ratio!r}")
    return ratio


def _check_drag(k: float, d1: float, projectile: Projectile, medium: Medium) -> None:
    """The scaling laws' k and d1 must be finite and > 0 (not over- or underflowed)."""
    for name, value in (("k", k), ("d1", d1)):
        if not (0.0 < value < math.inf):
            raise ValueError(
                f"the scaling laws give {name} = {value!r} for this projectile and medium "
                f"(mu = {medium.mu!r}, rho_p/rho_g = {projectile.density_g_cm3 / medium.density_g_cm3!r}, "
                f"Dp' = {projectile.effective_diameter_cm!r} cm): `projectile` and `medium` must give "
                f"k and d1 finite and > 0")


def empirical_depth(projectile, medium, total_drop_cm):
    """Empirical penetration depth (paper Eq. 12) [cm].

    ``d = 0.14 mu^-1 (rho_p/rho_g)^(1/2) Dp'^(2/3) H^(1/3)`` with ``H`` the
    total drop distance (free fall plus penetration) in cm, ``H >= 0``;
    broadcasts over ``total_drop_cm``.
    """
    projectile = _resolve(projectile, PROJECTILES, Projectile, "projectile")
    medium = _resolve(medium, MEDIA, Medium, "medium")
    height = np.asarray(total_drop_cm, dtype=float)
    if np.isnan(height).any() or (height < 0).any() or np.isinf(height).any():
        raise ValueError("`total_drop_cm` must be finite and >= 0")
    ratio = _density_ratio(projectile, medium)
    with np.errstate(over="ignore"):
        depth = (EMPIRICAL_DEPTH_PREFACTOR / medium.mu * math.sqrt(ratio)
                 * projectile.effective_diameter_cm ** (2 / 3) * np.cbrt(height))
    if not np.all(np.isfinite(depth)):
        raise ValueError(
            f"Eq. 12 overflows for mu = {medium.mu!r} and Dp' = {projectile.effective_diameter_cm!r} cm: "
            "`medium` and `projectile` must give a finite empirical depth")
    return depth[()]


def predict_depth(projectile, medium, *, free_fall_cm=None, total_drop_cm=None, g=G_CM_S2):
    """Final depth [cm] predicted from the scaling laws and the exact solution.

    Parameters
    ----------
    projectile, medium
        Catalogue entries or slugs.
    free_fall_cm : float or ndarray, optional
        Free-fall height h >= 0 above the surface: v0 = sqrt(2 g h).
    total_drop_cm : float or ndarray, optional
        Total drop H = h + d; solved for h consistently. Give exactly one.
    g : float, cm/s^2

    Returns
    -------
    depth_cm : float or ndarray

    Raises
    ------
    NoRealDepth
        When ``total_drop_cm`` is shorter than the depth reached from rest.
    ValueError
        When not exactly one height is given, or a height is negative or NaN.
    """
    if (free_fall_cm is None) == (total_drop_cm is None):
        raise ValueError("give exactly one of `free_fall_cm` and `total_drop_cm`")
    k, d1 = predict_drag(projectile, medium, g=g)
    m = _resolve(projectile, PROJECTILES, Projectile, "projectile").mass_g
    if free_fall_cm is not None:
        h = np.asarray(free_fall_cm, dtype=float)
        if np.isnan(h).any() or (h < 0).any() or np.isinf(h).any():
            raise ValueError("`free_fall_cm` must be finite and >= 0")
        return final_depth(np.sqrt(2.0 * g * h), m=m, k=k, d1=d1, g=g)
    height = np.asarray(total_drop_cm, dtype=float)
    if np.isnan(height).any() or (height < 0).any() or np.isinf(height).any():
        raise ValueError("`total_drop_cm` must be finite and >= 0")
    from_rest = float(final_depth(0.0, m=m, k=k, d1=d1, g=g))
    if (height < from_rest).any():
        raise NoRealDepth(
            f"`total_drop_cm` must be >= {from_rest:.6g} cm, the depth reached when released "
            f"at rest on the surface; got {height[height < from_rest].flat[0]:.6g}"
        )
    return _solve_total_drop(height, from_rest, m, k, d1, g)[()]


def _solve_total_drop(height: np.ndarray, from_rest: float, m, k, d1, g) -> np.ndarray:
    """Depth d with h + d(h) = H: bisection-safe Newton on h (vectorised)."""
    # d(h) is increasing and concave-ish with d'(h) < 1, so h -> H - d(h) converges;
    # Newton with a numerical slope for speed, clipped into [0, H - from_rest].
    upper = height - from_rest
    lower = np.zeros_like(height)
    for _ in range(200):
        h = 0.5 * (lower + upper)
        gap = h + final_depth(np.sqrt(2.0 * g * h), m=m, k=k, d1=d1, g=g) - height
        lower = np.where(gap < 0, h, lower)
        upper = np.where(gap < 0, upper, h)
        if np.all(upper - lower <= 4e-16 * np.maximum(upper, 1e-300)):
            break
    h = 0.5 * (lower + upper)
    return height - h
