"""``impactlab predict``: final depth (and v(depth), trajectory) from the force law.

Either from force-law parameters (``--m --k --d1 --v0 [--f0]``) or from
materials and drop height (``--projectile --medium --drop-height``) through
the paper's scaling laws, Eqs. (9)-(10).
"""

from __future__ import annotations

import argparse
import math

import fitting
from api.pipeline import predict_from_materials, predict_from_parameters

from ._format import dumps, format_number, format_table
from ._options import add_catalogue, fail, lab_catalogue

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
    parser.add_argument("--g", type=float, default=None, help=f"gravity [cm/s^2] (default {fitting.G_CM_S2:g})")
    parser.add_argument(
        "--profile", type=int, default=0, metavar="N",
        help="also print speed at N depths from the surface to the final depth",
    )
    parser.add_argument(
        "--trajectory", type=int, default=0, metavar="N",
        help="also print depth and speed at N times from contact to rest",
    )
    parser.add_argument("--list", action="store_true", help="list projectile and medium slugs")
    add_catalogue(parser)
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def predict(args: argparse.Namespace) -> dict:
    """The prediction (``api.pipeline``'s, the HTTP API's JSON); ValueError on bad input."""
    g = fitting.G_CM_S2 if args.g is None else float(args.g)
    by_params = {"--m": args.m, "--k": args.k, "--d1": args.d1, "--v0": args.v0}
    by_materials = {"--projectile": args.projectile, "--medium": args.medium,
                    "--drop-height": args.drop_height}
    if args.profile < 0 or args.trajectory < 0:
        raise ValueError("`--profile` and `--trajectory` must be >= 0")
    samples = {"n_points": int(args.trajectory), "n_depths": int(args.profile), "g_cm_s2": g}
    if any(value is not None for value in by_materials.values()):
        if any(value is not None for value in by_params.values()):
            raise ValueError("give either --m/--k/--d1/--v0 or --projectile/--medium/--drop-height,"
                             " not both")
        missing = [flag for flag, value in by_materials.items() if value is None]
        if missing:
            raise ValueError(f"--projectile, --medium and --drop-height go together; missing "
                             f"{', '.join(missing)}")
        catalogue = lab_catalogue(args)
        if args.projectile not in catalogue.projectile_slugs():
            raise ValueError(f"unknown --projectile {args.projectile!r}; one of "
                             f"{catalogue.projectile_slugs()}")
        if args.medium not in catalogue.medium_slugs():
            raise ValueError(f"unknown --medium {args.medium!r}; one of "
                             f"{catalogue.medium_slugs()}")
        if not args.drop_height >= 0:
            raise ValueError(f"`--drop-height` must be >= 0, got {args.drop_height}")
        projectile, medium = catalogue.projectile(args.projectile), catalogue.medium(args.medium)
        result = predict_from_materials(
            projectile.to_fitting(), medium.to_fitting(),
            free_fall_cm=float(args.drop_height), **samples)
        result["projectile"] = projectile.to_dict()
        result["medium"] = medium.to_dict()
        return result
    missing = [flag for flag, value in by_params.items() if value is None]
    if missing:
        raise ValueError(
            "give --m, --k, --d1 and --v0 (force-law parameters) or --projectile, "
            f"--medium and --drop-height (scaling laws); missing {', '.join(missing)}")
    d1 = None if math.isinf(args.d1) and args.d1 > 0 else float(args.d1)
    return predict_from_parameters(mass_g=float(args.m), k_g_s2=float(args.k), d1_cm=d1,
                                   v0_cm_s=float(args.v0), f0_dyn=float(args.f0), **samples)


def materials_listing(catalogue) -> dict:
    """The paper's and the lab's materials as JSON: ``{"projectiles": [...], "media": [...]}``
    (the stored dicts, each with ``source``: ``paper`` or the lab catalogue's path)."""
    def source(slug, paper):
        return "paper" if slug in paper else catalogue.path
    return {"projectiles": [{**catalogue.projectile(slug).to_dict(),
                             "source": source(slug, fitting.PROJECTILES)}
                            for slug in catalogue.projectile_slugs()],
            "media": [{**catalogue.medium(slug).to_dict(), "source": source(slug, fitting.MEDIA)}
                      for slug in catalogue.medium_slugs()]}


def _list_materials(catalogue) -> str:

    projectiles = [
        {
            "projectile": slug,
            "shape": p.shape,
            "rho_p [g/cm3]": f"{p.density_g_cm3:.3g}",
            "Dp [cm]": f"{p.diameter_cm:.4g}",
            "m [g]": f"{p.mass_g:.4g}",
        }
        for slug, p in ((slug, catalogue.projectile(slug)) for slug in catalogue.projectile_slugs())
    ]
    media = [
        {"medium": slug, "rho_g [g/cm3]": f"{m.density_g_cm3:.3g}", "mu": f"{m.mu:.3f}"}
        for slug, m in ((slug, catalogue.medium(slug)) for slug in catalogue.medium_slugs())
    ]
    return (
        format_table(projectiles, list(projectiles[0]) if projectiles else ["projectile"])
        + "\n\n"
        + format_table(media, list(media[0]) if media else ["medium"])
    )


def run(args: argparse.Namespace) -> int:

    if args.list:
        try:
            catalogue = lab_catalogue(args)
        except ValueError as error:
            return fail("predict", str(error))
        print(dumps(materials_listing(catalogue)) if args.json else _list_materials(catalogue))
        return 0
    try:
        result = predict(args)
    except ValueError as error:  # InvalidInput too
        return fail("predict", str(error))
    if args.json:
        print(dumps(result))
        return 0
    print(format_prediction(result))
    return 0


def _number(value, digits: int = 4) -> str:
    """A JSON number for the text table (None is inf here: d1, depth)."""
    return "inf" if value is None else format_number(value, digits)


def format_prediction(result: dict) -> str:
    """The text form of a prediction (the JSON form's numbers, rounded for reading)."""
    lines = []
    if "projectile" in result:
        lines.append(
            f"{result['projectile']['slug']} into {result['medium']['slug']} from "
            f"{format_number(result['free_fall_cm'])} cm (scaling laws, Eqs. 9-10)")
    lines.append(
        f"m = {_number(result['mass_g'])} g, k = {_number(result['k_g_s2'])} g/s^2, "
        f"d1 = {_number(result['d1_cm'])} cm, f0 = {_number(result['f0_dyn'])} dyn, "
        f"v0 = {_number(result['v0_cm_s'])} cm/s")
    lines.append(f"final depth d = {_number(result['depth_cm'], 6)} cm (Eq. 3)")
    if result.get("stop_time_s") is not None:
        lines.append(f"stop time = {format_number(result['stop_time_s'], 6)} s")
    if result.get("empirical_depth_cm") is not None:
        lines.append(
            f"empirical d = {fitting.EMPIRICAL_DEPTH_PREFACTOR}/mu (rho_p/rho_g)^1/2 Dp'^2/3 "
            f"H^1/3 = {format_number(result['empirical_depth_cm'], 4)} cm (Eq. 12)")
    profile = result["speed_at_depth"]
    if profile["depth_cm"]:
        lines += ["", format_table(
            [{"depth [cm]": format_number(d, 6), "speed [cm/s]": format_number(v, 6)}
             for d, v in zip(profile["depth_cm"], profile["speed_cm_s"])],
            ["depth [cm]", "speed [cm/s]"])]
    trajectory = result["trajectory"]
    if trajectory["t_s"]:
        lines += ["", format_table(
            [{"t [s]": format_number(t, 6), "depth [cm]": format_number(d, 6),
              "speed [cm/s]": format_number(v, 6)}
             for t, d, v in zip(trajectory["t_s"], trajectory["depth_cm"],
                                trajectory["speed_cm_s"])],
            ["t [s]", "depth [cm]", "speed [cm/s]"])]
    return "\n".join(lines)
