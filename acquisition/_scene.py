"""The synthetic camera's scene: a projectile dropped into a granular medium.

Time is measured from contact (t = 0 when the projectile reaches the surface
z = 0). The projectile is held at rest at z = h until release at
t = -v0/g, falls freely (z = -v0 t - g t^2/2), hits with v0 = sqrt(2 g h),
penetrates along the exact solution of the force law
m a = -m g + m v^2/d1 + k|z| (+ f0) from `fitting.impact_trajectory`, and
rests at the final depth.

With ``shallow=True`` the drag acts on the immersed part of the projectile
until it is immersed to half its diameter (`fitting.shallow_impact_trajectory`:
m a = -m g + phi(|z|) (m v^2/d1 + k|z|) (+ f0), phi the immersed fraction of
the projected area, which needs the projectile's diameter and shape); deeper
it is the constant-coefficient law. Off by default, so existing recordings
replay unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import fitting


@dataclass(frozen=True)
class DropScene:
    """True trajectory of one drop, in CGS units (z up, z = 0 at the surface).

    Parameters
    ----------
    free_fall_cm : float, cm
        Free-fall height h above the surface (>= 0).
    mass_g : float, g
    k : float, g/s^2
        Frictional drag coefficient.
    d1 : float, cm
        Inertial drag length (inf: no inertial drag).
    f0 : float, dyn
        Constant stopping force.
    g : float, cm/s^2
    shallow : bool
        Drag on the immersed part while less than half the diameter is in
        the medium (module docstring); default False (constant coefficients
        from contact).
    diameter_cm : float, cm, optional
        Projectile diameter Dp; required when ``shallow``.
    shape : {"sphere", "cylinder", "flat"}
        Projectile shape for ``shallow`` (cylinder: axis horizontal, as the
        paper's; "flat": a flat face first, full area from contact).
    """

    free_fall_cm: float
    mass_g: float
    k: float
    d1: float
    f0: float = 0.0
    g: float = fitting.G_CM_S2
    shallow: bool = False
    diameter_cm: float | None = None
    shape: str = "sphere"
    t_stop_s: float = field(init=False)
    final_depth_cm: float = field(init=False)

    def __post_init__(self):
        if not (np.isfinite(self.free_fall_cm) and self.free_fall_cm >= 0):
            raise ValueError(f"`free_fall_cm` must be >= 0, got {self.free_fall_cm}")
        for name in ("mass_g", "k", "d1", "g"):
            value = getattr(self, name)
            if not value > 0 or np.isnan(value) or (name != "d1" and not np.isfinite(value)):
                raise ValueError(f"`{name}` must be > 0, got {value}")
        if not (np.isfinite(self.f0) and self.f0 >= 0):
            raise ValueError(f"`f0` must be >= 0, got {self.f0}")
        if self.v0_cm_s == 0 and self.f0 >= self.mass_g * self.g:
            raise ValueError("the projectile never moves: `f0` >= m g at zero impact speed")
        if not isinstance(self.shallow, (bool, np.bool_)):
            raise TypeError(f"`shallow` must be True or False, got {self.shallow!r}")
        if self.shallow:
            if self.diameter_cm is None or not (np.isfinite(self.diameter_cm) and self.diameter_cm > 0):
                raise ValueError(f"`diameter_cm` must be a finite number > 0 when `shallow` is on, "
                                 f"got {self.diameter_cm!r}")
            if self.shape not in fitting.SHALLOW_SHAPES:
                raise ValueError(f"`shape` must be one of {list(fitting.SHALLOW_SHAPES)}, "
                                 f"got {self.shape!r}")
            impact = fitting.shallow_impact(self.v0_cm_s, **self._law())
            object.__setattr__(self, "t_stop_s", float(impact.t_stop_s))
            object.__setattr__(self, "final_depth_cm", float(impact.final_depth_cm))
            return
        object.__setattr__(self, "t_stop_s", self._find_stop())
        depth = fitting.final_depth(self.v0_cm_s, m=self.mass_g, k=self.k, d1=self.d1,
                                    g=self.g, f0=self.f0)
        object.__setattr__(self, "final_depth_cm", float(depth))

    def _law(self) -> dict:
        """Keyword arguments of the shallow law (mass, drag, gravity, size, shape)."""
        return dict(m=self.mass_g, k=self.k, d1=self.d1, g=self.g, f0=self.f0,
                    diameter_cm=float(self.diameter_cm), shape=self.shape)

    @property
    def v0_cm_s(self) -> float:
        """Impact speed sqrt(2 g h) [cm/s]."""
        return float(np.sqrt(2.0 * self.g * self.free_fall_cm))

    @property
    def t_release_s(self) -> float:
        """Release time relative to contact (<= 0) [s]."""
        return -self.v0_cm_s / self.g

    def _penetration(self, t_s: np.ndarray):
        if self.shallow:
            depth, speed = fitting.shallow_impact_trajectory(t_s, self.v0_cm_s, **self._law())
            return np.asarray(depth, dtype=float), np.asarray(speed, dtype=float)
        depth, speed = fitting.impact_trajectory(
            t_s, self.v0_cm_s, m=self.mass_g, k=self.k, d1=self.d1, g=self.g, f0=self.f0
        )
        return np.asarray(depth, dtype=float), np.asarray(speed, dtype=float)

    def _find_stop(self) -> float:
        """First time after contact with zero speed [s] (two nested grids).

        Each grid is one call of `fitting.impact_trajectory`, so the cost is
        a few solutions whatever the method behind it.
        """
        tolerance = 1e-9 * max(self.v0_cm_s, 1.0)
        hi = 2.0 * np.pi * np.sqrt(self.mass_g / self.k)
        for _ in range(40):
            grid = np.linspace(0.0, hi, 2049)
            stopped = (self._penetration(grid)[1] <= tolerance) & (grid > 0)
            if stopped.any():
                break
            hi *= 2.0
        else:  # pragma: no cover - predict_drag always gives k > 0
            raise ValueError("the projectile does not stop (k too small)")
        for _ in range(2):
            first = int(np.argmax(stopped))
            lo, hi = grid[first - 1], grid[first]
            grid = np.linspace(lo, hi, 257)
            stopped = (self._penetration(grid)[1] <= tolerance) & (grid > 0)
            stopped[-1] = True
        return float(grid[int(np.argmax(stopped))])

    def state(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Position z [cm] (up positive, 0 at the surface) and velocity [cm/s] at t_s.

        Parameters
        ----------
        t_s : array_like of float, s
            Times since contact (negative before it).
        """
        t = np.asarray(t_s, dtype=np.float64)
        z = np.empty_like(t)
        v = np.empty_like(t)
        v0 = self.v0_cm_s
        held = t < self.t_release_s
        falling = ~held & (t < 0)
        after = t >= 0
        z[held] = self.free_fall_cm
        v[held] = 0.0
        tf = t[falling]
        z[falling] = -v0 * tf - 0.5 * self.g * tf * tf
        v[falling] = -v0 - self.g * tf
        resting = t >= self.t_stop_s
        z[resting] = -self.final_depth_cm
        v[resting] = 0.0
        moving = after & ~resting
        if np.any(moving):
            depth, speed = self._penetration(t[moving])
            z[moving] = -depth
            v[moving] = -speed
        return z, v

    def to_dict(self) -> dict:
        """The true parameters (JSON-safe); with ``shallow`` also shallow, diameter_cm, shape."""
        return {
            "free_fall_cm": float(self.free_fall_cm),
            "v0_cm_s": self.v0_cm_s,
            "mass_g": float(self.mass_g),
            "m": float(self.mass_g),
            "k": float(self.k),
            "d1": float(self.d1),
            "f0": float(self.f0),
            "g": float(self.g),
            "final_depth_cm": self.final_depth_cm,
            "total_drop_cm": float(self.free_fall_cm + self.final_depth_cm),
            "penetration_time_s": self.t_stop_s,
            **({"shallow": True, "diameter_cm": float(self.diameter_cm), "shape": self.shape}
               if self.shallow else {}),
        }
