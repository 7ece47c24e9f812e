"""libpng/libtiff warnings do not reach the terminal: they become warnings of ours naming the
file (in ``Sample.warnings``, or an :class:`ImageDecodeWarning`). Real codecs, real files: a
real Jacquard RGB with a damaged ancillary PNG chunk, a TIFF with a tag libtiff does not know."""

from __future__ import annotations

import os
import shutil
import struct
import threading
import zlib
from pathlib import Path

import numpy as np
import pytest

from cmacf_viz.data.imageio import (
    ImageDecodeWarning,
    _captured_stderr,
    image_warnings,
    read_depth,
    read_rgb,
)
from cmacf_viz.data.jacquard import JacquardDataset
from cmacf_viz.data.sample import CorruptImageError


def _with_bad_text_chunk(png: bytes) -> bytes:
    """``png`` with a tEXt chunk whose CRC is wrong after IHDR: libpng warns and skips it."""
    body = b"tEXt" + b"Comment\x00damaged"
    chunk = struct.pack(">I", len(body) - 4) + body + struct.pack(">I", (zlib.crc32(body) + 1) & 0xFFFFFFFF)
    return png[:33] + chunk + png[33:]


def _tiff_with_unknown_tag(path: Path, depth: np.ndarray) -> Path:
    """A little-endian float32 TIFF (one uncompressed strip) carrying private tag 65000."""
    h, w = depth.shape
    data = depth.astype("<f4").tobytes()
    tags = [(256, 4, w), (257, 4, h), (258, 3, 32), (259, 3, 1), (262, 3, 1), (273, 4, 0), (277, 3, 1),
            (278, 4, h), (279, 4, len(data)), (339, 3, 3), (65000, 4, 7)]
    ifd_at = 8
    data_at = ifd_at + 2 + 12 * len(tags) + 4
    out = bytearray(b"II*\x00" + struct.pack("<I", ifd_at) + struct.pack("<H", len(tags)))
    for tag, typ, val in tags:
        val = data_at if tag == 273 else val
        out += struct.pack("<HHI", tag, typ, 1) + (struct.pack("<HH", val, 0) if typ == 3 else struct.pack("<I", val))
    out += struct.pack("<I", 0) + data
    path.write_bytes(bytes(out))
    return path


@pytest.fixture()
def damaged_scene(jacquard_samples: Path, tmp_path: Path) -> tuple[Path, Path]:
    obj = sorted(p for p in jacquard_samples.iterdir() if p.is_dir())[0]
    root = tmp_path / "jq"
    shutil.copytree(obj, root / obj.name)
    rgb = root / obj.name / f"0_{obj.name}_RGB.png"
    rgb.chmod(0o644)
    rgb.write_bytes(_with_bad_text_chunk(rgb.read_bytes()))
    return root, rgb


def test_png_warning_becomes_a_sample_warning(damaged_scene: tuple[Path, Path], capfd: pytest.CaptureFixture) -> None:
    root, rgb = damaged_scene
    ds = JacquardDataset(root)
    s = ds.load(ds.ids.index(rgb.name.removesuffix("_RGB.png")))
    assert s.rgb is not None and s.rgb.shape == (1024, 1024, 3)
    assert f"{rgb}: decoder warning: libpng warning: tEXt: CRC error" in s.warnings
    assert capfd.readouterr().err == ""  # nothing leaked to the terminal
    clean = ds.load(ds.ids.index(rgb.name.removesuffix("_RGB.png").replace("0_", "1_", 1)))
    assert not [w for w in clean.warnings if "decoder warning" in w]


def test_tiff_warning_outside_a_reader_is_our_warning(tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    depth = np.linspace(0.5, 1.0, 12, dtype=np.float32).reshape(3, 4)
    p = _tiff_with_unknown_tag(tmp_path / "d.tiff", depth)
    with pytest.warns(ImageDecodeWarning) as rec:
        got = read_depth(p)
    assert np.array_equal(got, depth)
    (w,) = rec
    assert str(w.message).startswith(f"{p}: decoder warning: ") and "65000" in str(w.message)
    assert capfd.readouterr().err == ""


def test_decoder_error_text_goes_into_the_error(tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    p = tmp_path / "cut.png"
    import cv2

    ok, buf = cv2.imencode(".png", np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8))
    p.write_bytes(buf.tobytes()[:200])
    with pytest.raises(CorruptImageError, match=r"cut\.png: cannot decode image") as info:
        read_rgb(p)
    assert "libpng" in str(info.value) or "truncated" in str(info.value)
    assert "libpng" not in capfd.readouterr().err


def test_other_output_on_fd2_is_passed_on(capfd: pytest.CaptureFixture) -> None:
    with _captured_stderr() as said:
        os.write(2, b"a traceback from another thread\nlibpng warning: iCCP: known incorrect sRGB profile\n")
    assert said == ["libpng warning: iCCP: known incorrect sRGB profile"]
    assert capfd.readouterr().err == "a traceback from another thread\n"


def test_threads_get_their_own_warnings(damaged_scene: tuple[Path, Path], jacquard_samples: Path) -> None:
    _, bad = damaged_scene
    good = next(jacquard_samples.rglob("*_RGB.png"))
    results: dict[int, list[str]] = {}

    def work(k: int) -> None:
        with image_warnings() as got:
            for _ in range(3):
                read_rgb(bad if k % 2 else good)
        results[k] = got

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k, got in results.items():
        assert got == ([f"{bad}: decoder warning: libpng warning: tEXt: CRC error"] * 3 if k % 2 else []), k
