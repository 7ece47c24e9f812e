"""Writing label text: the number format of new or replaced entries and the whitespace and line
terminators they take from the lines they replace (see :mod:`cmacf_viz.data.labelfile`)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import grasps_to_corners, grasps_to_jacquard
from cmacf_viz.data.labelparse import FloatArray, _content, _terminator


def encode_text(text: str) -> bytes:
    """The inverse of :func:`decode_text`."""
    return text.encode("utf-8", "surrogateescape")


def _set_last(out: list[list[str]], pos: int, fn: Callable[[str], str]) -> None:
    """Apply ``fn`` to the last line before chunk ``pos``."""
    for k in range(pos - 1, -1, -1):
        if out[k]:
            out[k][-1] = fn(out[k][-1])
            return


def _restyle(bodies: list[str], template: tuple[str, ...] | None, newline: str | None,
             fallback: str = "\n") -> list[str]:
    """Give new line bodies the leading/trailing whitespace of ``template``'s lines, and its
    terminators too when ``newline`` is None (a replacement in place). A replacement with more
    lines than it replaces (a fixed incomplete Cornell rectangle) ends its extra lines with
    ``fallback`` and its last line as the template's last line ended."""
    out = []
    for k, body in enumerate(bodies):
        if template and k < len(template):
            content = _content(template[k])
            lead = content[: len(content) - len(content.lstrip())]
            trail = content[len(content.rstrip()):]
            end = _terminator(template[k]) if newline is None else newline
            if newline is None and k < len(bodies) - 1 and not end:
                end = fallback  # more lines follow inside this entry
            out.append(lead + body + trail + end)
        elif newline is None and template:
            end = _terminator(template[-1]) if k == len(bodies) - 1 else (_terminator(template[-1]) or fallback)
            out.append(body + end)
        else:
            out.append(body + (newline or "\n"))
    return out


def _checked_grasp(g: npt.ArrayLike, what: str) -> FloatArray:
    arr = np.asarray(g, dtype=np.float64).reshape(-1)
    if arr.shape != (5,):
        raise ValueError(f"{what}: a grasp needs 5 values (x, y, angle, opening, jaw), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: grasps written to a label file must be finite; delete invalid entries instead")
    return arr


def _trim(v: float, decimals: int) -> str:
    s = f"{float(v):.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _repr_round(v: float, decimals: int) -> str:
    s = _trim(v, decimals)
    return s if "." in s else s + ".0"


def format_lines(fmt: str, g: FloatArray) -> list[str]:
    """The line bodies (no terminators) of the grasp ``g`` written in format ``fmt``, in the number
    format the module docstring of :mod:`cmacf_viz.data.labelfile` gives."""
    if fmt == "cornell":
        corners = grasps_to_corners(g[None])[0]
        return [f"{_trim(x, 3)} {_trim(y, 3)}" for x, y in corners]
    if fmt == "jacquard":
        x, y, theta, opening, jaw = grasps_to_jacquard(g[None])[0]
        return [";".join(_repr_round(v, d) for v, d in ((x, 5), (y, 5), (theta, 4), (opening, 4), (jaw, 4)))]
    x, y, a, opening, jaw = g
    return [" ".join([_trim(x, 3), _trim(y, 3), _trim(math.degrees(a), 4), _trim(opening, 3), _trim(jaw, 3)])]
