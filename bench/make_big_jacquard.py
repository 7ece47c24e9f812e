"""Build a full-size Jacquard tree (for benches, never for CI) out of symlinks to the real samples.

The shared Jacquard samples (``/work/shared/data/jacquard-samples``: 3 objects, 13 views, one object
has only 3) are linked into ``--folders`` generated object folders of ``--views`` views each,
every file renamed to its folder's new hash (``<view>_<hash>_RGB.png`` …). A source object with
fewer views than asked for is cycled (view 3 of a 3-view source links its view 0), so every
folder has ``--views`` scenes; the script counts the scenes it made (the grasps.txt links) and
prints that count, which ``inspect --labels-only`` must report.

Folders are grouped like the real release (``Jacquard_Dataset_<k>/<hash>/``, 1,000 per group).
``--symlink-folders`` makes the object folders themselves symlinks into ``<out>.disks/disk<d>/``
(how a dataset assembled from several disks looks), plus one symlink back to the tree's root
inside the first group so readers must guard against loops.

    .venv/bin/python bench/make_big_jacquard.py /tmp/jacquard-55k            # 11,000 x 5
    .venv/bin/python bench/make_big_jacquard.py /tmp/jq-links --symlink-folders
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "jacquard-samples"
GROUP = 1000


def sources(root: Path) -> list[tuple[str, list[dict[str, Path]]]]:
    """``(hash, [files of view 0, view 1, …])`` for each real object folder (views by number)."""
    out = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        views: dict[int, dict[str, Path]] = {}
        for f in folder.iterdir():
            view, obj, rest = f.name.split("_", 2)
            if obj == folder.name:
                views.setdefault(int(view), {})[rest] = f.resolve()
        out.append((folder.name, [views[v] for v in sorted(views)]))
    if not out:
        raise SystemExit(f"no Jacquard object folders under {root}")
    return out


def new_hash(k: int) -> str:
    return hashlib.md5(f"cmacf-big-{k}".encode()).hexdigest()  # noqa: S324 - a name, not security


def build(out: Path, folders: int, views: int, symlink_folders: bool, src_root: Path) -> int:
    """Make the tree; returns the number of scenes (views with a grasps.txt) linked."""
    src = sources(src_root)
    disks = out.with_name(out.name + ".disks")
    for p in (out, disks):
        if p.exists() or p.is_symlink():
            shutil.rmtree(p)
    out.mkdir(parents=True)
    scenes = 0
    made_groups: set[Path] = set()
    for k in range(folders):
        _, src_views = src[k % len(src)]
        h = new_hash(k)
        group = out / f"Jacquard_Dataset_{k // GROUP}"
        if group not in made_groups:
            group.mkdir()
            made_groups.add(group)
        if symlink_folders:
            real = disks / f"disk{k % 2}" / h
            real.mkdir(parents=True)
            os.symlink(real, group / h, target_is_directory=True)
        else:
            real = group / h
            real.mkdir()
        for v in range(views):
            for rest, target in src_views[v % len(src_views)].items():
                os.symlink(target, real / f"{v}_{h}_{rest}")
                scenes += rest == "grasps.txt"
    if symlink_folders:
        os.symlink(out, out / "Jacquard_Dataset_0" / "loop", target_is_directory=True)
    return scenes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path, help="tree to (re)create, e.g. /tmp/jacquard-55k")
    ap.add_argument("--folders", type=int, default=11_000)
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--symlink-folders", action="store_true",
                    help="object folders are symlinks into <out>.disks/ (plus one loop back to <out>)")
    ap.add_argument("--source", type=Path, default=SHARED)
    args = ap.parse_args(argv)
    if not args.source.is_dir():
        print(f"error: {args.source}: shared Jacquard samples not found", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    scenes = build(args.out.resolve(), args.folders, args.views, args.symlink_folders, args.source)
    print(f"{args.out}: {scenes} scenes in {args.folders} object folders "
          f"({'symlinked folders' if args.symlink_folders else 'real folders'}), "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
