"""The paper's Figs. 1-5 from a campaign analysis, as PNG, SVG or PDF.

Drawn with matplotlib's object API on the Agg canvas (no pyplot, no global
state, safe in server threads). The numbers come from
:mod:`api.campaign._figures_data`. Every figure says in its caption note
how many trials it shows, how many were left out and why (failed, stale,
older track: the fits the joint fits also leave out), and how many are
synthetic-camera recordings; synthetic points carry an "s" marker. A medium
has one colour in every figure (:func:`medium_color`).

The cache of rendered figures is :mod:`api.campaign._figure_cache`.
"""

from __future__ import annotations

import io
import math
import zlib
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from api.core import atomic_path

from . import _figures_data as data
from ._analysis import CampaignAnalysis

FORMATS = {"png": "image/png", "svg": "image/svg+xml", "pdf": "application/pdf"}
"""Output format -> media type."""

MEDIUM_COLORS = {"glass_beads": "tab:blue", "rice": "tab:green", "beach_sand": "tab:pink",
                 "sugar": "goldenrod"}
_OTHER_COLORS = ("tab:olive", "tab:gray", "teal", "slateblue", "sienna", "darkkhaki")
VARIABLE_COLORS = {"H": "tab:red", "Dp": "tab:orange", "rho_p": "tab:purple",
                   "rho_g": "tab:brown", "mu": "tab:cyan"}
FONT = {"label": 9.0, "tick": 8.0, "title": 8.0, "legend": 7.0, "note": 7.0, "annotation": 6.5}
"""Font sizes [pt] at the figures' size (3.4 in per panel, a journal column)."""
SYNTHETIC_MARKER = "$s$"
_SAVE_METADATA = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}


def medium_color(medium) -> str:
    """The colour of a medium in every figure (the paper's four fixed, others by name)."""
    if medium in MEDIUM_COLORS:
        return MEDIUM_COLORS[medium]
    return _OTHER_COLORS[zlib.crc32(str(medium).encode("utf-8")) % len(_OTHER_COLORS)]


def _shade(color, fraction: float) -> tuple:
    """``color`` blended toward white by ``fraction`` (0 the colour itself)."""
    rgb = np.asarray(to_rgb(color))
    return tuple(rgb + (1.0 - rgb) * float(fraction))


def _with_error(value, err) -> str:
    """``value ± err`` rounded to the error's second significant digit."""
    if value is None or not math.isfinite(value):
        return "∞" if value is not None and value > 0 else "n/a"
    if err is None or not math.isfinite(err) or err <= 0:
        return f"{value:.3g}"
    digits = max(0, 1 - int(math.floor(math.log10(err))))
    if digits > 6:  # an error far below the value's last shown digit
        return f"{value:.6g} ± {err:.2g}"
    return f"{value:.{digits}f} ± {err:.{digits}f}"


def _bars(err):
    """Error-bar lengths with the unknown (0, NaN, None) ones left undrawn (no bare caps)."""
    if err is None:
        return None
    err = np.asarray(err, dtype=float)
    return np.where(np.isfinite(err) & (err > 0), err, np.nan)


def _new_figure(n_panels: int = 1):
    figure = Figure(figsize=(3.4 * n_panels, 3.1), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    axes = [figure.add_subplot(1, n_panels, i + 1) for i in range(n_panels)]
    for ax in axes:
        ax.tick_params(labelsize=FONT["tick"])
    return figure, axes


def _finish(figure, note: str) -> Figure:
    """The caption note under the panels (trials shown, left out, synthetic)."""
    figure.supxlabel(note, fontsize=FONT["note"], color="0.25", wrap=True)
    return figure


def _log_axes(axes) -> None:
    """Log-log axes with plain numbers at the decades and unlabelled minor ticks."""
    axes.set_xscale("log")
    axes.set_yscale("log")
    for axis in (axes.xaxis, axes.yaxis):
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        axis.set_minor_formatter(NullFormatter())


def _mark_synthetic(axes, x, y, synthetic) -> list:
    """An "s" on each synthetic point; the legend handle (empty list when none)."""
    synthetic = np.asarray(synthetic, dtype=bool)
    if not synthetic.any():
        return []
    axes.plot(np.asarray(x)[synthetic], np.asarray(y)[synthetic], linestyle="none",
              marker=SYNTHETIC_MARKER, ms=4, color="0.1", zorder=5)
    return [Line2D([], [], linestyle="none", marker=SYNTHETIC_MARKER, color="0.1", ms=5,
                   label="synthetic source")]


def _legend(axes, extra=(), **options) -> None:
    handles, labels = axes.get_legend_handles_labels()
    handles, labels = handles + list(extra), labels + [h.get_label() for h in extra]
    if handles:
        axes.legend(handles, labels, fontsize=FONT["legend"], **options)


def _labels(axes, *, x: str, y: str) -> None:
    axes.set_xlabel(x, fontsize=FONT["label"])
    axes.set_ylabel(y, fontsize=FONT["label"])


def draw_figure1(analysis: CampaignAnalysis) -> Figure:
    """Fig. 1: speed vs depth, joint (dashed) and per-trial (dotted) fits, one panel per sphere."""
    numbers = data.figure1_data(analysis)
    panels = numbers["panels"]
    figure, axes_list = _new_figure(len(panels))
    for axes, panel in zip(axes_list, panels):
        color = medium_color(panel["medium"])
        n = len(panel["trials"])
        for index, trial in enumerate(panel["trials"]):
            step = max(1, trial["depth_cm"].size // 40)
            shade = _shade(color, 0.6 * (1.0 - index / max(1, n - 1)) if n > 1 else 0.0)
            err = trial["speed_err_cm_s"]
            axes.errorbar(-trial["depth_cm"][::step], trial["speed_cm_s"][::step],
                          yerr=None if err is None else _bars(err[::step]), fmt="o", ms=2.5,
                          elinewidth=0.5, color=shade, label=f"v0 = {trial['v0_cm_s']:.0f} cm/s")
            axes.plot(-trial["curve_depth_cm"], trial["per_trial_speed_cm_s"], ":", color="0.5",
                      lw=0.8)
            axes.plot(-trial["curve_depth_cm"], trial["joint_speed_cm_s"], "--", color="k", lw=0.8)
        marks = [(-t["depth_cm"][::max(1, t["depth_cm"].size // 8)],
                  t["speed_cm_s"][::max(1, t["depth_cm"].size // 8)], t["synthetic"])
                 for t in panel["trials"]]
        extra = _mark_synthetic(axes, np.concatenate([m[0] for m in marks]),
                                np.concatenate([m[1] for m in marks]),
                                np.concatenate([np.full(m[0].size, m[2]) for m in marks]))
        _labels(axes, x="z [cm]", y="speed |v| [cm/s]")
        axes.set_title(
            f"{panel['projectile']} ({panel['density_g_cm3']:.3g} g/cm³)\n"
            f"into {panel['medium']}: joint k = {_with_error(panel['k'], panel['k_err'])} g/s²,\n"
            f"d1 = {_with_error(panel['d1'], panel['d1_err'])} cm", fontsize=FONT["title"])
        _legend(axes, extra, ncols=2 if n > 4 else 1)
    return _finish(figure, numbers["note"])


def draw_figure2(analysis: CampaignAnalysis) -> Figure:
    """Fig. 2: d/Dp vs rho_p/rho_g; circles where k, d1 are constant, crosses otherwise."""
    numbers = data.figure2_data(analysis)
    figure, (axes,) = _new_figure()
    for medium in dict.fromkeys(numbers["medium"]):
        mask = np.array([m == medium for m in numbers["medium"]])
        color = medium_color(medium)
        for consistent, marker in ((True, "o"), (False, "x")):
            sel = mask & (numbers["consistent"] == consistent)
            if sel.any():
                axes.errorbar(numbers["x"][sel], numbers["y"][sel], yerr=_bars(numbers["y_err"][sel]),
                              fmt=marker, ms=5, color=color, mfc="none", elinewidth=0.6,
                              capsize=1.5,
                              label=f"{medium}" + ("" if consistent else " (k, d1 vary)"))
    extra = _mark_synthetic(axes, numbers["x"], numbers["y"], numbers["synthetic"])
    _log_axes(axes)
    _labels(axes, x="ρp / ρg", y="d / Dp")
    _legend(axes, extra)
    return _finish(figure, numbers["note"])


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


_LABEL_OFFSETS = ((4, 4), (4, -9), (-4, 4), (-4, -9), (6, -2), (-6, -2), (0, 8), (0, -12))
"""Candidate label positions around a point [points], tried in order."""


def place_labels(axes, points) -> list:
    """Annotate ``(x, y, text)`` points without two labels overlapping; return the labels.

    Each label takes the first of :data:`_LABEL_OFFSETS` at which it overlaps
    no label placed before it, the legend or another point's marker, and
    stays inside the axes; a label with no free
    position is left out (its point is still drawn and named in the legend
    or by a neighbour with the same text).
    """
    renderer = axes.figure.canvas.get_renderer()
    frame = axes.get_window_extent(renderer)
    legend = axes.get_legend()
    placed, boxes = [], [] if legend is None else [legend.get_window_extent(renderer)]
    half = 4.0 * axes.figure.dpi / 72.0  # a marker's half size [px]
    centres = axes.transData.transform([(x, y) for x, y, _ in points]) if points else []
    markers = [Bbox.from_extents(cx - half, cy - half, cx + half, cy + half)
               for cx, cy in centres]
    for index, (x, y, text) in enumerate(points):
        others = boxes + markers[:index] + markers[index + 1:]
        for dx, dy in _LABEL_OFFSETS:
            label = axes.annotate(str(text), (x, y), fontsize=FONT["annotation"],
                                  xytext=(dx, dy), textcoords="offset points",
                                  ha="left" if dx >= 0 else "right")
            box = label.get_window_extent(renderer)
            inside = (box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y0 >= frame.y0
                      and box.y1 <= frame.y1)
            if inside and not any(box.overlaps(other) for other in others):
                placed.append(label)
                boxes.append(box)
                break
            label.remove()
    return placed


def _scaling_axes(axes, panel: dict, *, x_factor: float = 1.0, label: str, xlabel: str) -> None:
    points = []
    if panel["x"].size:
        sizes = panel["effective_diameter_cm"]
        xs = panel["x"] * x_factor
        for index, (x, y, err) in enumerate(zip(xs, panel["y"], panel["y_err"])):
            projectile = panel["projectiles"][index] if panel["projectiles"] else None
            marker, filled = _marker(projectile)
            color = medium_color(panel["media"][index] if panel["media"] else None)
            size = 3.0 + 2.0 * float(sizes[index]) if sizes.size else 5.0
            axes.errorbar([x], [y], yerr=_bars([err]), fmt=marker, ms=size, color=color,
                          mfc=color if filled else "none", capsize=2, elinewidth=0.6)
        shown = set()
        for x, y, text in zip(xs, panel["y"], panel["labels"]):
            if (text, round(float(x), 6)) not in shown:  # one label per name and x
                shown.add((text, round(float(x), 6)))
                points.append((x, y, text))
        extra = _mark_synthetic(axes, xs, panel["y"], panel["synthetic"])
    else:
        extra = []
    if panel["line_x"].size:
        axes.plot(panel["line_x"] * x_factor, panel["line_y"], "-", color="0.6",
                  label=f"slope {_with_error(panel['exponent'], panel['exponent_err'])}")
        axes.plot(panel["line_x"] * x_factor, panel["paper_line_y"], ":", color="0.3", lw=0.8,
                  label=f"paper's slope {panel['paper_exponent']:+g}")
    _log_axes(axes)
    _labels(axes, x=xlabel, y=label)
    axes._impactlab_labels = points  # placed once the layout is final (see _declutter)
    axes._impactlab_extra = extra


def _declutter(figure, axes_list) -> None:
    """Legends, then the point labels placed on the final layout (no overlaps)."""
    for axes in axes_list:
        _legend(axes, getattr(axes, "_impactlab_extra", []))
    figure.canvas.draw()  # fixes the constrained layout the labels are measured on
    figure.set_layout_engine("none")
    for axes in axes_list:
        place_labels(axes, getattr(axes, "_impactlab_labels", []))


def draw_figure3(analysis: CampaignAnalysis) -> Figure:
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
    _finish(figure, numbers["note"])
    _declutter(figure, (left, right))
    return figure


def draw_figure4(analysis: CampaignAnalysis) -> Figure:
    """Fig. 4: density-scaled d1 and k vs mu, power-law fits."""
    numbers = data.figure4_data(analysis)
    figure, (left, right) = _new_figure(2)
    _scaling_axes(left, numbers["d1"], label="(d1/Dp')(ρg/ρp)", xlabel="μ = tan θr")
    _scaling_axes(right, numbers["k"], label="(k Dp'/mg)(ρp/ρg)^½", xlabel="μ = tan θr")
    _finish(figure, numbers["note"])
    _declutter(figure, (left, right))
    return figure


def draw_figure5(analysis: CampaignAnalysis) -> Figure:
    """Fig. 5: penetration depth vs the empirical scaling variable, force-law curves."""
    numbers = data.figure5_data(analysis)
    figure, (axes,) = _new_figure()
    figure.set_size_inches(4.6, 3.1)
    for medium in dict.fromkeys(numbers["medium"]):
        mask = np.array([m == medium for m in numbers["medium"]])
        axes.errorbar(numbers["x"][mask], numbers["depth_cm"][mask],
                      yerr=_bars(numbers["depth_err_cm"][mask]), fmt="o", ms=4, mfc="none",
                      elinewidth=0.6, color=medium_color(medium), label=str(medium))
    extra = _mark_synthetic(axes, numbers["x"], numbers["depth_cm"], numbers["synthetic"])
    for name, curve in numbers["curves"].items():
        axes.plot(curve["x"], curve["depth_cm"], "-", color=VARIABLE_COLORS[name], lw=1,
                  label=f"vary {name}")
    axes.plot(*numbers["mean_point"], "o", mfc="none", mec="red", ms=9)
    every_x = np.concatenate([numbers["x"]] + [c["x"] for c in numbers["curves"].values()])
    line = np.geomspace(every_x.min(), every_x.max(), 20)
    axes.plot(line, numbers["empirical_prefactor"] * line, ":", color="k",
              label=f"d = {numbers['empirical_prefactor']} x")
    _log_axes(axes)
    _labels(axes, x="μ⁻¹ (ρp/ρg)^½ Dp'^⅔ H^⅓ [cm]", y="d [cm]")
    handles, labels = axes.get_legend_handles_labels()
    figure.legend(handles + extra, labels + [h.get_label() for h in extra],
                  loc="outside right upper", fontsize=FONT["legend"])
    return _finish(figure, numbers["note"])


FIGURES = {
    "fig1": ("speed_vs_depth", draw_figure1),
    "fig2": ("depth_vs_density", draw_figure2),
    "fig3": ("drag_vs_density", draw_figure3),
    "fig4": ("drag_vs_friction", draw_figure4),
    "fig5": ("depth_scaling", draw_figure5),
}
"""Figure key -> (file stem suffix, drawing function)."""


def _check(name: str, fmt: str) -> None:
    if name not in FIGURES:
        raise KeyError(f"unknown figure {name!r}; one of {sorted(FIGURES)}")
    if fmt not in FORMATS:
        raise ValueError(f"`fmt` must be one of {sorted(FORMATS)}, got {fmt!r}")


def render_figure(analysis: CampaignAnalysis, name: str) -> Figure:
    """The matplotlib Figure of figure ``name`` (``"fig1"`` ... ``"fig5"``)."""
    _check(name, "png")
    return FIGURES[name][1](analysis)


def _render(analysis: CampaignAnalysis, name: str, fmt: str) -> bytes:
    """Draw and encode one figure (the step the cache saves)."""
    buffer = io.BytesIO()
    render_figure(analysis, name).savefig(buffer, format=fmt, dpi=150 if fmt == "png" else 100,
                                          metadata=_SAVE_METADATA[fmt])
    return buffer.getvalue()


def figure_bytes(analysis: CampaignAnalysis, name: str, fmt: str = "png") -> bytes:
    """Figure ``name`` encoded as ``fmt`` (``"png"``, ``"svg"`` or ``"pdf"``)."""
    _check(name, fmt)
    return _render(analysis, name, fmt)


def figure_png(analysis: CampaignAnalysis, name: str) -> bytes:
    """PNG bytes of figure ``name`` (``"fig1"`` ... ``"fig5"``)."""
    return figure_bytes(analysis, name, "png")


def write_figures(analysis: CampaignAnalysis, out_dir: Path, names=None,
                  fmt: str = "png") -> dict[str, Path]:
    """Write each figure as ``<out_dir>/<key>_<stem>.<fmt>`` atomically; return the paths.

    Figures that need data the store lacks (e.g. Fig. 4 without several media)
    are still drawn, with the available points only.
    """
    return _write(out_dir, {key: figure_bytes(analysis, key, fmt) for key in names or FIGURES},
                  fmt)


def _write(out_dir: Path, encoded: dict[str, bytes], fmt: str) -> dict[str, Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for key, content in encoded.items():
        path = out_dir / f"{key}_{FIGURES[key][0]}.{fmt}"
        with atomic_path(path, exclusive=False) as tmp:
            tmp.write_bytes(content)
        written[key] = path
    return written


__all__ = ["FIGURES", "FORMATS", "figure_bytes", "figure_png", "medium_color", "place_labels",
           "render_figure", "write_figures"]
