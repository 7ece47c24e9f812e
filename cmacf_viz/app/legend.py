"""The legend and the heatmap's colour bar, as HTML strings for viser's ``gui.add_html`` (pure).

The colour bar is drawn from the same lookup tables that colour the maps
(:mod:`cmacf_viz.app.colormaps`), over the same value range the panels use: one range shared by
every model panel, so equal colours mean equal values across models. For quality that range is
[0, 1] stretched to the real extremes of the maps shown: the heads are linear (no sigmoid), and
a score of 1.3 drawn in the colour of 1.0 would be a lie.
"""

from __future__ import annotations

import html
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from cmacf_viz.app import colormaps
from cmacf_viz.app.layout import GT_COLOR, HIGHLIGHT_COLOR, NEG_COLOR
from cmacf_viz.app.verdicts import FAIL_COLOR, FAIL_MARK, MATCHED_GT_COLOR, PASS_COLOR, PASS_MARK

Colour = tuple[int, int, int]

#: How the sent line colours look on the canvas. viser's renderer tone-maps line colours (white
#: comes out 226, dark blue sky blue), so a swatch in the sent colour would not match what is
#: seen; these shades were measured in Chromium (6 px lines, default lights, centre pixels) and
#: tests/app/test_verdicts_browser.py checks the pass and fail shades against the canvas.
SHOWN: dict[Colour, Colour] = {
    (0, 90, 200): (51, 176, 216),  # pass
    (200, 50, 0): (228, 141, 24),  # fail
    (0, 160, 0): (95, 209, 51),  # matched GT
    (40, 220, 60): (166, 222, 164),  # GT
    (230, 40, 40): (236, 131, 125),  # negatives
    (255, 255, 255): (226, 226, 226),  # selection
    (255, 150, 20): (230, 206, 115),  # the model palette, in order
    (40, 140, 255): (150, 202, 225),
    (235, 60, 220): (232, 158, 221),
    (0, 215, 215): (137, 222, 220),
    (250, 235, 40): (228, 224, 154),
    (150, 90, 255): (207, 178, 226),
    (255, 110, 140): (230, 192, 202),
    (150, 200, 80): (208, 218, 178),
}


def shown(c: Colour) -> Colour:
    """The on-screen shade of a sent line colour (itself where not measured)."""
    key = (int(c[0]), int(c[1]), int(c[2]))
    return SHOWN.get(key, key)


@dataclass(frozen=True)
class ColorScale:
    """What the heatmap colours mean: ``cmap`` over ``[vmin, vmax]`` in ``unit``."""

    kind: str
    cmap: str
    vmin: float
    vmax: float
    unit: str
    cyclic: bool
    note: str

    @property
    def title(self) -> str:
        return f"{self.kind} · {self.cmap}" + (" (cyclic)" if self.cyclic else "")


def drawn_cmap(kind: str, cmap: str) -> str:
    """The table a heatmap of ``kind`` is drawn with when ``cmap`` is selected: angle needs a
    cyclic table (its ends meet), the others a sequential one."""
    if kind == "angle":
        return cmap if cmap in colormaps.CYCLIC else colormaps.CYCLIC[0]
    return cmap if cmap in colormaps.SEQUENTIAL else colormaps.SEQUENTIAL[0]


def heat_scale(kind: str, cmap: str, maps_list: Iterable[dict]) -> ColorScale | None:
    """The scale of the ``kind`` heatmap over the shown predictions' maps (None: no heatmap)."""
    maps_list = [m for m in maps_list if m]
    name = drawn_cmap(kind, cmap)
    if kind == "quality":
        lo, hi = colormaps.quality_range(maps_list)
        notes = []
        if hi > 1.0:
            notes.append(f"max {hi:.2f} > 1: the quality heads are linear (no sigmoid), so scores above 1 "
                         "occur; the scale reaches the real maximum instead of clipping at 1")
        if lo < 0.0:
            notes.append(f"min {lo:.2f} < 0, shown as it is")
        return ColorScale("quality", name, lo, hi, "", False, "; ".join(notes) or "grasp quality, 0 to 1")
    if kind == "angle":
        return ColorScale("angle", name, -90.0, 90.0, "°", True,
                          "cyclic: −90° and +90° are the same grasp (a half turn), so they share a colour; "
                          "faded where quality is low")
    if kind == "width":
        hi = max((colormaps.width_range(m) for m in maps_list), default=1.0)
        return ColorScale("width", name, 0.0, hi, " px", False,
                          "gripper opening in image pixels, 0 to the 99th percentile; faded where quality is low")
    return None


def _css(c: Colour) -> str:
    return f"rgb({int(c[0])},{int(c[1])},{int(c[2])})"


def _swatch(c: Colour, style: str = "solid", text: str = "") -> str:
    c = shown(c)
    light = sum(c) > 600  # a white outline needs a dark ground to be seen
    ground = "background:#444;" if light else ""
    box = (f'<span style="display:inline-block;width:26px;height:11px;border:3px {style} {_css(c)};{ground}'
           f'vertical-align:middle;margin-right:6px;box-sizing:border-box"></span>')
    return box + html.escape(text)


def _row(swatch: str, text: str) -> str:
    return f'<div style="margin:2px 0;font-size:12px;line-height:1.35">{swatch}{text}</div>'


def legend_html(models: Sequence[tuple[str, Colour]], threshold: float) -> str:
    """Colours and marks of the 2D overlays, and each model instance's colour (3D grippers)."""
    t = f"{threshold:.2f}"
    rows = [
        _row(_swatch(PASS_COLOR), f"<b>{PASS_MARK} pass</b>: IoU &gt; {t} with a GT within 30° (solid)"),
        _row(_swatch(FAIL_COLOR, "dashed"), f"<b>{FAIL_MARK} fail</b> at IoU &gt; {t} (dashed); click it for the reason"),
        _row(_swatch(MATCHED_GT_COLOR), "matched GT, labelled IoU · Δθ"),
        _row(_swatch(GT_COLOR), "GT rectangle"),
        _row(_swatch(NEG_COLOR), "negative (cneg)"),
        _row(_swatch(HIGHLIGHT_COLOR, "dashed"), "selected (solid) and its match (dashed)"),
    ]
    if models:
        rows.append('<div style="margin-top:4px;font-size:12px">model colours (3D grippers):</div>')
        rows += [_row(_swatch(c), html.escape(label)) for label, c in models]
    return '<div style="padding:0 4px">' + "".join(rows) + "</div>"


def colorbar_html(scale: ColorScale | None, stops: int = 16) -> str:
    """A horizontal bar in the scale's colours with its ends and middle labelled, and its note."""
    if scale is None:
        return '<div style="font-size:12px;padding:0 4px"><i>no heatmap shown</i></div>'
    table = colormaps.lut(scale.cmap, stops)
    grad = ", ".join(_css(tuple(c)) for c in table)
    mid = (scale.vmin + scale.vmax) / 2
    fmt = (lambda v: f"{v:+.0f}{scale.unit}") if scale.cyclic else (lambda v: f"{v:.2f}{scale.unit}")
    ticks = "".join(f"<span>{html.escape(fmt(v))}</span>" for v in (scale.vmin, mid, scale.vmax))
    return (f'<div style="padding:0 4px;font-size:12px">'
            f"<div><b>{html.escape(scale.title)}</b></div>"
            f'<div data-colorbar="{html.escape(scale.kind)}" style="height:12px;border-radius:2px;'
            f'background:linear-gradient(to right, {grad})"></div>'
            f'<div style="display:flex;justify-content:space-between">{ticks}</div>'
            f'<div style="opacity:0.8">{html.escape(scale.note)}</div></div>')


def scale_values(scale: ColorScale) -> np.ndarray:
    """The three labelled values of the bar (for tests and the docs)."""
    return np.array([scale.vmin, (scale.vmin + scale.vmax) / 2, scale.vmax])
