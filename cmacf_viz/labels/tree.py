"""The label files of a dataset directory, without loading any image.

``labels lint|diff|export|apply`` only need label files, and must work on copies of a dataset
whose images are missing or huge. :class:`LabelTree` satisfies the parts of the
:class:`~cmacf_viz.data.sample.Dataset` protocol the label store uses (``root``, ``format``,
``ids``, ``label_path``); the store matches journal records by label-file path as well as by
sample id, so journals written through ``open_dataset`` apply here too.
"""

from __future__ import annotations

from pathlib import Path

from cmacf_viz.data.labelparse import _FRAMES_MAGIC, guess_label_format

SKIP_DIRS = {".cmacf-labels", ".git", "__pycache__"}


def _is_frames_file(p: Path) -> bool:
    try:
        with open(p, "rb") as fh:
            head = fh.read(256)
    except OSError:
        return False
    return head.lstrip().startswith(_FRAMES_MAGIC.encode())


def find_label_files(root: Path) -> list[tuple[Path, str]]:
    """``(path, format)`` of every label file under ``root`` in sorted order (no ``cneg``:
    negatives are not edited)."""
    root = Path(root)
    if root.is_file():
        return [(root, guess_label_format(root))]
    out = []
    for p in sorted(root.rglob("*.txt")):
        if any(part in SKIP_DIRS for part in p.relative_to(root).parts):
            continue
        name = p.name.lower()
        if name.endswith("cneg.txt"):
            continue
        fmt = guess_label_format(p)
        if fmt == "frames" and not _is_frames_file(p):
            continue
        out.append((p, fmt))
    return out


def sample_id_for(path: Path, root: Path) -> str:
    name = path.name
    for suffix in ("cpos.txt", "_grasps.txt", ".txt"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    rel_dir = path.parent.relative_to(root).as_posix() if path.parent != root else ""
    return f"{rel_dir}/{name}" if rel_dir else name


class LabelTree:
    """A dataset seen only through its label files."""

    def __init__(self, root: Path) -> None:
        root = Path(root)
        self.root = root if root.is_dir() else root.parent
        self._files = find_label_files(root)
        formats = {f for _, f in self._files}
        self.format = formats.pop() if len(formats) == 1 else "mixed"
        self._formats = [f for _, f in self._files]
        self._ids = [sample_id_for(p, self.root) for p, _ in self._files]

    @property
    def ids(self) -> list[str]:
        return list(self._ids)

    def __len__(self) -> int:
        return len(self._ids)

    def label_path(self, index: int) -> Path | None:
        return self._files[index][0]

    def label_format(self, index: int) -> str:
        return self._formats[index]

    def object_id(self, index: int) -> str | None:
        return None
