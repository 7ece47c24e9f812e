"""One measured speed-up of viser 1.1's server side, applied once by the viewer.

Every new scene-node handle resolves its props class's type hints (``typing.get_type_hints``,
string annotations evaluated afresh) the first time a prop is set. A viewer step creates about
30 nodes (rectangles, heatmaps, grippers), so on this 2-core CPU that was 18 % of the
server's time for a step (cProfile of ``ClientSession.show`` on the real 1024² Jacquard
samples: 207 calls, 0.89 s of 5.4 s under load). The hints depend only on the props class, so
they are memoised per class, as viser already does for its GUI handles
(``_gui_api.get_type_hints_cached``). Nothing is changed if viser's module no longer has
the function (a newer viser).
"""

from __future__ import annotations

import functools
import typing

_applied = False


def memoise_prop_hints() -> bool:
    """Memoise the type hints viser's scene handles look up; True if the patch is in place."""
    global _applied
    if _applied:
        return True
    try:
        from viser import _assignable_props_api as api
    except ImportError:
        return False
    if getattr(api, "get_type_hints", None) is not typing.get_type_hints:
        return False
    cached = functools.lru_cache(maxsize=None)(typing.get_type_hints)

    def get_type_hints(obj, *args, **kwargs):
        return typing.get_type_hints(obj, *args, **kwargs) if args or kwargs else cached(obj)

    api.get_type_hints = get_type_hints  # type: ignore[attr-defined]
    _applied = True
    return True
