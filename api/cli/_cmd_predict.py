"""``impactlab predict``: final depth (and v(depth), trajectory) from the force law.

Either from force-law parameters (``--m --k --d1 --v0 [--f0]``) or from
materials and drop height (``--projectile --medium --drop-height``) through
the paper's scaling laws, Eqs. (9)-(10).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import fitting

from ._format import dumps, format_number, format_table
from ._options import fail

HELP = "Predict penetration depth, v(depth) and trajectory from k, d1 or from materials."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    params = parser.add_argument_group("from force-law parameters")
    params.add_argument("--m", type=float, help="projectile mass [g]")
    params.add_argument("--k", type=float, help="friction coefficient k [g/s^2]")
    params.add_argument("--d1", type=float, help="inertial drag length d1 [cm] (inf allowed)")
    params.add_argument("--v0", type=float, help="impact speed (>= 0) [cm/s]")
    params.add_argument("--f0", type=float, default=0.0, help="constant stopping force [dyn]")
    materials = parser.add_argument_group("from materials (scaling laws)")
    materials.add_argument("--projectile", help="projectile slug (see `impactlab predict --list`)")
    materials.add_argument("--medium", help="granular medium slug")
    materials.add_argument(
        "--drop-height", type=float, help="free-fall height above the surface [cm]"
    )
    parser.add_argument("--g", type=float, default=None, help="gravity [cm/s^2] (980)")
    parser.add_argument(
        "--profile", type=int, default=0, metavar="N",
        help="also print speed at N depths from the surface to the final depth",
    )
    parser.add_argument(
        "--trajectory", type=int, default=0, metavar="N",
        help="also print depth and speed at N times from contact to rest",
    )
    parser.add_argument("--list", action="store_true", help="list projectile and medium slugs")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def predict(args: argparse.Namespace) -> dict:
    """The prediction as a JSON-safe-able dict; raises ValueError on bad input."""

    g = fitting.G_CM_S2 if args.g is None else float(args.g)
    by_params = [args.m, args.k, args.d1, args.v0]
    by_materials = [args.projectile, args.medium, args.drop_height]
    if any(value is not None for value in by_materials):
        if any(value is not None for value in by_params):
            raise ValueError("give either --m/--k/--d1/--v0 or --projectile/--medium/--drop-height, not both")
        if any(value is None for value in by_materials):
            raise ValueError("--projectile, --medium and --drop-height go together")
        if args.projectile not in fitting.PROJECTILES:
            raise ValueError(
                f"unknown --projectile {args.projectile!r}; one of {sorted(fitting.PROJECTILES)}"
            )
        if args.medium not in fitting.MEDIA:
            raise ValueError(f"unknown --medium {args.medium!r}; one of {sorted(fitting.MEDIA)}")
        if not args.drop_height >= 0:
            raise ValueError(f"`--drop-height` must be >= 0, got {args.drop_height}")
        projectile = fitting.PROJECTILES[args.projectile]
        medium = fitting.MEDIA[args.medium]
        k, d1 = fitting.predict_drag(projectile, medium, g=g)
        m = float(projectile.mass_g)
        v0 = math.sqrt(2.0 * g * float(args.drop_height))
        f0 = 0.0
        inputs = {
            "projectile": args.projectile,
            "medium": args.medium,
            "free_fall_cm": float(args.drop_height),
            "mass_g": m,
            "effective_diameter_cm": float(projectile.effective_diameter_cm),
            "density_g_cm3": float(projectile.density_g_cm3),
            "medium_density_g_cm3": float(medium.density_g_cm3),
            "mu": float(medium.mu),
        }
        empirical = float(
            fitting.empirical_depth(
                projectile, medium, float(args.drop_height)
                + float(fitting.predict_depth(projectile, medium, free_fall_cm=args.drop_height, g=g))
            )
        )
    elif all(value is not None for value in by_params):
        m, k, d1, v0, f0 = (float(args.m), float(args.k), float(args.d1), float(args.v0), float(args.f0))
        inputs = {"mass_g": m}
        empirical = None
    else:
        raise ValueError(
            "give --m, --k, --d1 and --v0 (force-law parameters) or --projectile, "
            "--medium and --drop-height (scaling laws)"
        )
    if args.profile < 0 or args.trajectory < 0:
        raise ValueError("`--profile` and `--trajectory` must be >= 0")
    params = {"m": m, "k": k, "d1": d1, "f0": f0}
    depth_cm = float(fitting.final_depth(v0, g=g, **params))
    result = {
        "inputs": inputs,
        "g_cm_s2": g,
        "m_g": m,
        "k": float(k),
        "d1": float(d1),
        "f0": f0,
        "v0_cm_s": v0,
        "depth_cm": depth_cm,
    }
    if empirical is not None:
        result["empirical_depth_cm"] = empirical
    if args.profile:
        if not math.isfinite(depth_cm):
            raise ValueError("the projectile never stops (infinite depth): no --profile")
        depths = np.linspace(0.0, depth_cm, args.profile)
        speeds = fitting.speed_at_depth(depths, v0, g=g, **params)
        result["profile"] = [
            {"depth_cm": float(d), "speed_cm_s": float(s)} for d, s in zip(depths, speeds)
        ]
    if args.trajectory:
        if not math.isfinite(depth_cm):
            raise ValueError("the projectile never stops (infinite depth): no --trajectory")
        t_end = float(fitting.time_to_stop(v0, g=g, **params))
        times = np.linspace(0.0, t_end, args.trajectory)
        depths, speeds = fitting.impact_trajectory(times, v0, g=g, **params)
        result["trajectory"] = [
            {"t_s": float(t), "depth_cm": float(d), "speed_cm_s": float(s)}
            for t, d, s in zip(times, depths, speeds)
        ]
    return result


def _list_materials() -> str:

    projectiles = [
        {
            "projectile": slug,
            "shape": p.shape,
            "rho_p [g/cm3]": f"{p.density_g_cm3:.3g}",
            "Dp [cm]": f"{p.diameter_cm:.4g}",
            "m [g]": f"{p.mass_g:.4g}",
        }
        for slug, p in sorted(fitting.PROJECTILES.items())
    ]
    media = [
        {"medium": slug, "rho_g [g/cm3]": f"{m.density_g_cm3:.3g}", "mu": f"{m.mu:.3f}"}
        for slug, m in sorted(fitting.MEDIA.items())
    ]
    return (
        format_table(projectiles, list(projectiles[0]) if projectiles else ["projectile"])
        + "\n\n"
        + format_table(media, list(media[0]) if media else ["medium"])
    )


def run(args: argparse.Namespace) -> int:

    if args.list:
        print(_list_materials())
        return 0
    try:
        result = predict(args)
    except ValueError as error:
        return fail("predict", str(error))
    if args.json:
        print(dumps(result))
        return 0
    lines = []
    if "projectile" in result["inputs"]:
        inp = result["inputs"]
        lines.append(
            f"{inp['projectile']} into {inp['medium']} from {format_number(inp['free_fall_cm'])} cm"
            f" (scaling laws, Eqs. 9-10)"
        )
    lines.append(
        f"m = {format_number(result['m_g'])} g, k = {format_number(result['k'])} g/s^2, "
        f"d1 = {format_number(result['d1'])} cm, f0 = {format_number(result['f0'])} dyn, "
        f"v0 = {format_number(result['v0_cm_s'])} cm/s"
    )
    lines.append(f"final depth d = {format_number(result['depth_cm'], 6)} cm (Eq. 3)")
    if "empirical_depth_cm" in result:
        lines.append(
            f"empirical d = 0.14/mu (rho_p/rho_g)^1/2 Dp'^2/3 H^1/3 = "
            f"{format_number(result['empirical_depth_cm'], 4)} cm (Eq. 12)"
        )
    print("\n".join(lines))
    if "profile" in result:
        print()
        print(format_table(
            [{"depth [cm]": format_number(r["depth_cm"], 6), "speed [cm/s]": format_number(r["speed_cm_s"], 6)}
             for r in result["profile"]],
            ["depth [cm]", "speed [cm/s]"],
        ))
    if "trajectory" in result:
        print()
        print(format_table(
            [{"t [s]": format_number(r["t_s"], 6), "depth [cm]": format_number(r["depth_cm"], 6),
              "speed [cm/s]": format_number(r["speed_cm_s"], 6)} for r in result["trajectory"]],
            ["t [s]", "depth [cm]", "speed [cm/s]"],
        ))
    return 0
