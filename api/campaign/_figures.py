"""PNG figures reproducing the paper's Figs. 1-5 from a trial store.

Drawn with matplotlib's object API on the Agg canvas (no pyplot, no global
state, safe in server threads). The numbers come from
:mod:`api.campaign._figures_data`.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from api.core import atomic_path

from . import _figures_data as data
from ._analysis import CampaignAnalysis

MEDIUM_COLORS = {
    "glass_beads": "tab:blue",
    "rice": "tab:green",
    "beach_sand": "tab:pink",
    "sugar": "gold",
}
VARIABLE_COLORS = {"H": "tab:red", "Dp": "tab:orange", "rho_p": "tab:purple",
                   "rho_g": "tab:brown", "mu": "tab:cyan"}


def _new_figure(n_panels: int = 1):

    figure = Figure(figsize=(4.2 * n_panels, 3.6), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    axes = [figure.add_subplot(1, n_panels, i + 1) for i in range(n_panels)]
    return figure, axes


def _png(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


def _log_axes(axes) -> None:
    """Log-log axes with plain numbers at the decades and unlabelled minor ticks."""

    axes.set_xscale("log")
    axes.set_yscale("log")
    for axis in (axes.xaxis, axes.yaxis):
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        axis.set_minor_formatter(NullFormatter())


def _medium_color(medium) -> str:
    return MEDIUM_COLORS.get(medium, "tab:gray")


def draw_figure1(analysis: CampaignAnalysis) -> bytes:
    """Fig. 1: speed vs depth, joint (dashed) and per-trial (dotted) fits, one panel per sphere."""
    panels = data.figure1_data(analysis)["panels"]
    figure, axes_list = _new_figure(len(panels))
    for axes, panel in zip(axes_list, panels):
        for index, trial in enumerate(panel["trials"]):
            step = max(1, trial["depth_cm"].size // 60)
            axes.plot(-trial["depth_cm"][::step], trial["speed_cm_s"][::step], "o", ms=2.5,
                      color=f"C{index % 10}", label=f"v0 = {trial['v0_cm_s']:.0f} cm/s")
            axes.plot(-trial["curve_depth_cm"], trial["per_trial_speed_cm_s"], ":", color="0.5")
            axes.plot(-trial["curve_depth_cm"], trial["joint_speed_cm_s"], "--", color="k", lw=1)
        axes.set_xlabel("z [cm]")
        axes.set_ylabel("speed |v| [cm/s]")
        axes.set_title(
            f"{panel['projectile']} ({panel['density_g_cm3']:.3g} g/cm³) into {panel['medium']}\n"
            f"joint k = {panel['k']:.3g} g/s², d1 = {panel['d1']:.3g} cm", fontsize=7,
        )
        axes.legend(fontsize=6)
    return _png(figure)


def draw_figure2(analysis: CampaignAnalysis) -> bytes:
    """Fig. 2: d/Dp vs rho_p/rho_g; circles where k, d1 are constant, crosses otherwise."""
    numbers = data.figure2_data(analysis)
    figure, (axes,) = _new_figure()
    for medium in dict.fromkeys(numbers["medium"]):
        mask = np.array([m == medium for m in numbers["medium"]])
        for consistent, marker in ((True, "o"), (False, "x")):
            sel = mask & (numbers["consistent"] == consistent)
            if sel.any():
                style = ({"facecolors": "none", "edgecolors": _medium_color(medium)} if consistent
                         else {"color": _medium_color(medium)})
                axes.scatter(numbers["x"][sel], numbers["y"][sel], marker=marker,
                             label=f"{medium}" + ("" if consistent else " (k, d1 vary)"), **style)
    _log_axes(axes)
    axes.set_xlabel("ρp / ρg")
    axes.set_ylabel("d / Dp")
    axes.legend(fontsize=6)
    return _png(figure)


# The paper's Fig. 3 symbols: open triangles/circle/square for spheres, closed
# diamonds for aluminium cylinders; sizes grow with Dp'.
PROJECTILE_MARKERS = (("hollow_pp", ">"), ("wood", "<"), ("ptfe", "v"), ("delrin", "^"),
                      ("steel", "o"), ("tungsten", "s"), ("aluminum", "D"))


def _marker(projectile) -> tuple[str, bool]:
    """(matplotlib marker, filled) for a projectile slug."""
    for prefix, marker in PROJECTILE_MARKERS:
        if str(projectile).startswith(prefix):
            return marker, prefix == "aluminum"
    return "o", False


def _scaling_axes(axes, panel: dict, *, x_factor: float = 1.0, label: str, xlabel: str) -> None:
    if panel["x"].size:
        sizes = panel["effective_diameter_cm"]
        for index, (x, y, err) in enumerate(zip(panel["x"] * x_factor, panel["y"], panel["y_err"])):
            projectile = panel["projectiles"][index] if panel["projectiles"] else None
            marker, filled = _marker(projectile)
            size = 3.0 + 2.0 * float(sizes[index]) if sizes.size else 5.0
            axes.errorbar([x], [y], yerr=[err], fmt=marker, ms=size, color="tab:blue",
                          mfc="tab:blue" if filled else "none", capsize=2)
        shown = set()
        for x, y, text in zip(panel["x"] * x_factor, panel["y"], panel["labels"]):
            if (text, round(float(x), 6)) in shown:  # one label per medium and x
                continue
            shown.add((text, round(float(x), 6)))
            axes.annotate(str(text), (x, y), fontsize=5, xytext=(3, 3),
                          textcoords="offset points")
    if panel["line_x"].size:
        axes.plot(panel["line_x"] * x_factor, panel["line_y"], "-", color="0.6",
                  label=f"slope {panel['exponent']:.2f} ± {panel['exponent_err']:.2f}")
        axes.plot(panel["line_x"] * x_factor, panel["paper_line_y"], ":", color="0.3", lw=0.8,
                  label=f"paper's slope {panel['paper_exponent']:+g}")
        axes.legend(fontsize=6)
    _log_axes(axes)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(label)


def draw_figure3(analysis: CampaignAnalysis) -> bytes:
    """Fig. 3: d1/Dp' and k Dp'/(m g) vs rho_p (glass beads), power-law fits."""
    numbers = data.figure3_data(analysis)
    figure, (left, right) = _new_figure(2)
    rho_g = numbers["rho_g"] if math.isfinite(numbers["rho_g"]) else 1.0
    _scaling_axes(left, numbers["d1"], x_factor=rho_g, label="d1 / Dp'", xlabel="ρp [g/cm³]")
    _scaling_axes(right, numbers["k"], x_factor=rho_g, label="k Dp' / (m g)", xlabel="ρp [g/cm³]")
    if numbers["k"]["x"].size:
        # the naive expectation k Dp'/mg ~ 1/rho_p through the data's geometric mean
        x = numbers["k"]["line_x"] * rho_g
        anchor = np.exp(np.mean(np.log(numbers["k"]["y"] * numbers["k"]["x"] * rho_g)))
        right.plot(x, anchor / x, "--", color="0.3", lw=0.8, label="expected ρp⁻¹")
        right.legend(fontsize=6)
    return _png(figure)


def draw_figure4(analysis: CampaignAnalysis) -> bytes:
    """Fig. 4: density-scaled d1 and k vs mu, power-law fits."""
    numbers = data.figure4_data(analysis)
    figure, (left, right) = _new_figure(2)
    _scaling_axes(left, numbers["d1"], label="(d1/Dp')(ρg/ρp)", xlabel="μ = tan θr")
    _scaling_axes(right, numbers["k"], label="(k Dp'/mg)(ρp/ρg)^½", xlabel="μ = tan θr")
    return _png(figure)


def draw_figure5(analysis: CampaignAnalysis) -> bytes:
    """Fig. 5: penetration depth vs the empirical scaling variable, force-law curves."""
    numbers = data.figure5_data(analysis)
    figure, (axes,) = _new_figure()
    for medium in dict.fromkeys(numbers["medium"]):
        mask = np.array([m == medium for m in numbers["medium"]])
        axes.plot(numbers["x"][mask], numbers["depth_cm"][mask], "o", mfc="none",
                  color=_medium_color(medium), label=str(medium))
    for name, curve in numbers["curves"].items():
        axes.plot(curve["x"], curve["depth_cm"], "-", color=VARIABLE_COLORS[name], lw=1,
                  label=f"vary {name}")
    axes.plot(*numbers["mean_point"], "o", mfc="none", mec="red", ms=9)
    every_x = np.concatenate([numbers["x"]] + [c["x"] for c in numbers["curves"].values()])
    line = np.geomspace(every_x.min(), every_x.max(), 20)
    axes.plot(line, numbers["empirical_prefactor"] * line, ":", color="k",
              label=f"d = {numbers['empirical_prefactor']} x")
    _log_axes(axes)
    axes.set_xlabel("μ⁻¹ (ρp/ρg)^½ Dp'^⅔ H^⅓ [cm]")
    axes.set_ylabel("d [cm]")
    axes.legend(fontsize=5)
    return _png(figure)


FIGURES = {
    "fig1": ("speed_vs_depth", draw_figure1),
    "fig2": ("depth_vs_density", draw_figure2),
    "fig3": ("drag_vs_density", draw_figure3),
    "fig4": ("drag_vs_friction", draw_figure4),
    "fig5": ("depth_scaling", draw_figure5),
}
"""Figure key -> (file stem suffix, drawing function)."""


def figure_png(analysis: CampaignAnalysis, name: str) -> bytes:
    """PNG bytes of figure ``name`` (``"fig1"`` ... ``"fig5"``)."""
    if name not in FIGURES:
        raise KeyError(f"unknown figure {name!r}; one of {sorted(FIGURES)}")
    return FIGURES[name][1](analysis)


def write_figures(analysis: CampaignAnalysis, out_dir: Path, names=None) -> dict[str, Path]:
    """Write each figure as ``<out_dir>/<key>_<stem>.png`` atomically; return the paths.

    Figures that need data the store lacks (e.g. Fig. 4 without several media)
    are still drawn, with the available points only.
    """

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for key in names or FIGURES:
        path = out_dir / f"{key}_{FIGURES[key][0]}.png"
        png = figure_png(analysis, key)
        with atomic_path(path, exclusive=False) as tmp:
            tmp.write_bytes(png)
        written[key] = path
    return written


__all__ = ["FIGURES", "figure_png", "write_figures"]
