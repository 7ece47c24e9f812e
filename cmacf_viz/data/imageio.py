"""Image and depth files with typed errors: decode failures, truncation and wrong types become
:class:`CorruptImageError` naming the file, never a ``None`` that crashes later.

Depth conventions (in memory): float32 metres, NaN where missing. Files: ``.tiff`` float32
metres (0, negative or non-finite = missing), ``.png`` uint16 millimetres (0 = missing),
``.npy`` float metres (0, negative or non-finite = missing).

libpng and libtiff (inside OpenCV) print their warnings straight to the C ``stderr``, where they
interleave with our output and name no file. Every decode therefore runs with file descriptor 2
pointed at a private capture file (:func:`_captured_stderr`; one lock per process, since fd 2 is
process-wide), and what the libraries said becomes a warning of ours naming the file: appended
to the list of an enclosing :func:`image_warnings` block (readers put them in
``Sample.warnings``), else issued as an :class:`ImageDecodeWarning`. Anything else written to
fd 2 meanwhile (another thread's traceback) is passed on to the real stderr unchanged.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from cmacf_viz.data.sample import CorruptImageError, MissingFileError

DEPTH_SUFFIXES = (".png", ".tiff", ".tif", ".npy")
RGB_SUFFIXES = (".png", ".jpg", ".jpeg")


def _bytes(path: Path) -> bytes:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MissingFileError(path, "file not found") from None
    except OSError as exc:
        raise CorruptImageError(path, f"cannot read: {exc.strerror or exc}") from None
    if not data:
        raise CorruptImageError(path, "empty file")
    return data


class ImageDecodeWarning(UserWarning):
    """A decoder library warned about an image file (outside an :func:`image_warnings` block)."""


# What the codecs print: "libpng warning: ...", "libpng error: ...", OpenCV's log lines
# "[ WARN:0@1.2] global grfmt_tiff.cpp:123 TIFF_Warning ..." and bare libtiff "TIFF...: ...".
_LIB_LINE = re.compile(r"^(libpng |\[ ?(WARN|ERROR|INFO):|TIFF|OpenCV|(Warning|Error), )")
_OPENCV_PREFIX = re.compile(r"^\[ ?(WARN|ERROR|INFO):[^\]]*\] (global )?\S+:\d+ ")
_stderr_lock = threading.Lock()
_capture_fd: int | None = None
_sink = threading.local()


@contextlib.contextmanager
def image_warnings() -> Iterator[list[str]]:
    """Collect the decoder warnings of the images read in this thread inside the block."""
    prev = getattr(_sink, "items", None)
    items: list[str] = []
    _sink.items = items
    try:
        yield items
    finally:
        _sink.items = prev


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Run the block with fd 2 redirected; yields the list that receives the library lines."""
    global _capture_fd
    lines: list[str] = []
    with _stderr_lock:
        if _capture_fd is None:
            fd, name = tempfile.mkstemp(prefix="cmacf-viz-stderr-")
            os.unlink(name)
            _capture_fd = fd
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        os.ftruncate(_capture_fd, 0)
        os.lseek(_capture_fd, 0, os.SEEK_SET)
        try:
            saved = os.dup(2)
        except OSError:  # no fd 2 at all (a daemon): nothing can leak, decode as is
            yield lines
            return
        os.dup2(_capture_fd, 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            size = os.lseek(_capture_fd, 0, os.SEEK_END)
            text = os.pread(_capture_fd, size, 0).decode("utf-8", "replace") if size else ""
            other = []
            for line in text.splitlines():
                if _LIB_LINE.match(line.strip()):
                    lines.append(_OPENCV_PREFIX.sub("", line.strip()))
                elif line:
                    other.append(line)
            if other:  # not ours to swallow
                os.write(2, ("\n".join(other) + "\n").encode("utf-8", "replace"))


def _report(path: Path, messages: list[str]) -> None:
    items = getattr(_sink, "items", None)
    for m in dict.fromkeys(messages):  # libpng repeats itself per row for some problems
        text = f"{path}: decoder warning: {m}"
        if items is not None:
            items.append(text)
        else:
            warnings.warn(text, ImageDecodeWarning, stacklevel=4)


def _decode(path: Path, flags: int) -> npt.NDArray:
    data = _bytes(path)
    with _captured_stderr() as said:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    if img is None:
        why = f": {'; '.join(dict.fromkeys(said))}" if said else ""
        raise CorruptImageError(path, f"cannot decode image (corrupt, truncated or not an image){why}")
    _report(path, said)
    if path.suffix.lower() in (".jpg", ".jpeg") and b"\xff\xd9" not in data[-1024:]:
        raise CorruptImageError(path, "truncated JPEG (no end-of-image marker)")
    return img


def read_rgb(path: str | Path) -> npt.NDArray[np.uint8]:
    """Any 8/16-bit grey, RGB or RGBA image to ``H x W x 3`` uint8 RGB."""
    p = Path(path)
    img = _decode(p, cv2.IMREAD_UNCHANGED)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    if img.dtype != np.uint8:
        raise CorruptImageError(p, f"expected an 8-bit colour image, got {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    elif img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    else:
        raise CorruptImageError(p, f"unexpected channel count {img.shape[2]}")
    return np.ascontiguousarray(img)


def read_mask(path: str | Path) -> npt.NDArray[np.bool_]:
    p = Path(path)
    img = _decode(p, cv2.IMREAD_UNCHANGED)
    if img.ndim == 3:
        img = img[:, :, 0]
    return img > 0


def read_depth(path: str | Path) -> npt.NDArray[np.float32]:
    """A depth file (see the module docstring for units) to float32 metres, NaN = missing."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except FileNotFoundError:
            raise MissingFileError(p, "file not found") from None
        except (ValueError, OSError, EOFError) as exc:
            raise CorruptImageError(p, f"cannot read .npy depth: {exc}") from None
        if arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[:, :, 0]
        if arr.ndim != 2 or arr.dtype.kind not in "fiu":
            raise CorruptImageError(p, f"depth .npy must be a 2-D number array, got {arr.dtype} {arr.shape}")
        depth = arr.astype(np.float32)
    else:
        img = _decode(p, cv2.IMREAD_UNCHANGED)
        if img.ndim == 3:
            raise CorruptImageError(p, f"depth image must have one channel, got {img.shape[2]}")
        if suffix == ".png":
            if img.dtype != np.uint16:
                raise CorruptImageError(p, f"depth .png must be uint16 millimetres, got {img.dtype}")
            depth = img.astype(np.float32) / 1000.0
        else:
            if img.dtype.kind != "f":
                raise CorruptImageError(p, f"depth .tiff must be float32 metres, got {img.dtype}")
            depth = img.astype(np.float32)
    depth = depth.copy()
    depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    return depth


def write_rgb(path: str | Path, rgb: npt.ArrayLike) -> Path:
    p = Path(path)
    img = np.asarray(rgb)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"rgb must be H x W x 3 uint8, got {img.dtype} {img.shape}")
    return _atomic_imwrite(p, cv2.cvtColor(img, cv2.COLOR_RGB2BGR))


def write_mask(path: str | Path, mask: npt.ArrayLike) -> Path:
    return _atomic_imwrite(Path(path), (np.asarray(mask) > 0).astype(np.uint8) * 255)


def write_depth_tiff(path: str | Path, depth: npt.ArrayLike, missing: float = np.nan) -> Path:
    """float32 metres, LZW-compressed (as Jacquard's files). NaN pixels are written as ``missing``."""
    d = np.asarray(depth, dtype=np.float32).copy()
    d[~np.isfinite(d)] = missing
    return _atomic_imwrite(Path(path), d, [cv2.IMWRITE_TIFF_COMPRESSION, 5])


def write_depth(path: str | Path, depth: npt.ArrayLike) -> Path:
    """Write metres in the file type named by the suffix (.png uint16 mm, .tiff, .npy)."""
    p = Path(path)
    d = np.asarray(depth, dtype=np.float32)
    suffix = p.suffix.lower()
    if suffix == ".png":
        mm = np.where(np.isfinite(d), np.round(d * 1000.0), 0)
        if mm.max(initial=0) > 65535 or mm.min(initial=0) < 0:
            raise ValueError(f"{p}: depth outside 0..65.535 m cannot be stored as uint16 millimetres")
        return _atomic_imwrite(p, mm.astype(np.uint16))
    if suffix in (".tiff", ".tif"):
        return write_depth_tiff(p, d)
    if suffix == ".npy":
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(f".tmp-{p.name}")
        np.save(tmp, d)
        os.replace(tmp, p)
        return p
    raise ValueError(f"{p}: depth suffix must be one of {DEPTH_SUFFIXES}")


def _atomic_imwrite(p: Path, img: npt.NDArray, params: list[int] | None = None) -> Path:
    """Write via a hidden temp file (same suffix, so cv2 picks the codec) then rename, so a
    folder watcher never sees half a file."""
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".tmp-{p.name}")
    if not cv2.imwrite(str(tmp), img, params or []):
        tmp.unlink(missing_ok=True)
        raise OSError(f"{p}: cv2 could not write this image type")
    os.replace(tmp, p)
    return p
