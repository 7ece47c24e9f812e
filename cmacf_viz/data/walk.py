"""One directory walk for every reader: follows symlinked folders (a dataset assembled from
several disks is a tree of symlinks), visits each real folder once (no loops, no duplicates)
and costs one ``scandir`` per folder, not a ``stat`` per file.

``Path.rglob`` and ``os.walk`` skip symlinked folders by default, so such a tree read as 0
samples; ``os.walk(followlinks=True)`` would follow them but loops forever on a link to an
ancestor.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path


def walk_files(root: str | Path, file_like: Callable[[str], bool] | None = None,
               max_depth: int | None = None) -> Iterator[tuple[Path, list[str]]]:
    """``(folder, file names)`` for ``root`` and every folder below it, symlinked ones
    included, each real folder once (the first path that reaches it, in sorted order, wins).

    ``file_like(name)``: a symlink whose name it accepts is taken as a file without a ``stat``
    (a tree of 275,000 linked files otherwise pays one ``stat`` per link); a broken link so
    named is then listed, and its reader reports the missing file when the sample is loaded.
    Other entries are typed from ``scandir`` (free for plain files and folders).
    ``max_depth``: folders below ``root`` to descend (None: all).
    """
    seen: set[tuple[int, int]] = set()
    stack: list[tuple[str, int]] = [(os.fspath(root), 0)]
    while stack:
        folder, depth = stack.pop()
        try:
            st = os.stat(folder)
        except OSError:
            continue
        key = (st.st_dev, st.st_ino)
        if key in seen:
            continue
        seen.add(key)
        files: list[str] = []
        subdirs: list[str] = []
        try:
            with os.scandir(folder) as it:
                for e in it:
                    try:
                        if e.is_symlink() and file_like is not None and file_like(e.name):
                            files.append(e.name)
                        elif e.is_dir():  # follows a symlink (one stat for a linked folder)
                            subdirs.append(e.name)
                        elif e.is_file():
                            files.append(e.name)
                    except OSError:
                        continue
        except OSError:
            continue
        yield Path(folder), files
        if max_depth is None or depth < max_depth:
            for name in sorted(subdirs, reverse=True):  # popped in sorted order
                stack.append((os.path.join(folder, name), depth + 1))
