"""One Rerun recording per viewer session (and per batch run): samples, predictions, edits.

The recorder owns a dedicated :class:`rerun.RecordingStream` (never the process-global one, so
two recorders and the viewer never mix their data) writing straight to an ``.rrd`` file. Every
public method holds one lock: the viewer logs from its worker thread while edits arrive from
GUI callbacks. Each call sets the ``sample`` time itself, so Rerun's thread-local time context
cannot leak between threads.

Cheap by construction: RGB goes as JPEG; maps stay at network resolution as class-id images
that the viewer colours (annotation tables logged once), placed by a transform; depth and the
point cloud are subsampled; Rerun's batcher serialises and writes on its own thread.
"""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr

from cmacf_viz.core.camera import Intrinsics, deproject
from cmacf_viz.core.grasp import grasps_to_corners, valid_mask
from cmacf_viz.core.metric import reason_text
from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.sample import Sample
from cmacf_viz.record import blueprint
from cmacf_viz.record import images as im
from cmacf_viz.record import layout as L

THRESHOLDS: tuple[float, ...] = (0.25, 0.30, 0.35, 0.40)
MAX_POINTS = 20_000
DEPTH_MAX_SIDE = 256
MAP_OPACITY = {"quality": 0.8, "angle": 0.9, "width": 0.9}
GT_COLOR = (40, 220, 90)
NEG_COLOR = (230, 50, 50)
#: tab10, so each model keeps one colour in every view and plot
PALETTE = [(31, 119, 180), (255, 127, 14), (148, 103, 189), (214, 39, 40), (23, 190, 207),
           (188, 189, 34), (227, 119, 194), (140, 86, 75), (127, 127, 127), (44, 160, 44)]
LINE_RADIUS = rr.Radius.ui_points(1.2)
GT_RADIUS = rr.Radius.ui_points(0.8)
TOP_RADIUS = rr.Radius.ui_points(2.4)


def default_path(root: str | Path = "recordings") -> Path:
    """``recordings/<YYYYmmdd>-<HHMMSS>-<id>.rrd`` (the id keeps same-second sessions apart)."""
    return Path(root) / f"{time.strftime('%Y%m%d-%H%M%S')}-{uuid.uuid4().hex[:6]}.rrd"


def closed_strips(grasps: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Valid grasps as ``(N, 5, 2)`` closed loops of their corners (Cornell order, p0 repeated)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    g = g[valid_mask(g)]
    c = grasps_to_corners(g)
    return np.concatenate([c, c[:, :1]], axis=1)


def verdict_metrics(verdict: Any, thresholds: Sequence[float]) -> dict[str, float]:
    """The per-sample scalars of a verdict, from either the metric's ``ImageVerdict`` (angle in
    radians, ``success`` per its ``thresholds``) or the evaluator's ``SampleRow`` (angle in
    degrees, ``success`` keyed by threshold)."""
    out: dict[str, float] = {"best_iou": float(verdict.best_iou)}
    if hasattr(verdict, "angle_error_deg"):
        out["angle_error_deg"] = float(verdict.angle_error_deg)
    else:
        out["angle_error_deg"] = float(np.rad2deg(verdict.angle_error))
    success = verdict.success
    if not isinstance(success, Mapping):
        success = dict(zip(verdict.thresholds, success, strict=True))
    for t in thresholds:
        hit = next((v for k, v in success.items() if np.isclose(float(k), t, rtol=0, atol=1e-9)), None)
        if hit is not None:
            out[f"success/{L.threshold_part(t)}"] = 1.0 if hit else 0.0
    return out


class SessionRecorder:
    """Writes one ``.rrd`` for a session: call :meth:`log_sample` per shown sample,
    :meth:`log_edit` per label edit, :meth:`close` at the end (also a context manager)."""

    def __init__(self, path: str | Path | None, models: list[str], *,
                 checkpoints: Mapping[str, str | None] | None = None,
                 application_id: str = L.APPLICATION_ID, recording_id: str | None = None,
                 thresholds: Sequence[float] = THRESHOLDS, max_points: int = MAX_POINTS,
                 depth_max_side: int = DEPTH_MAX_SIDE, width_max_px: float = im.WIDTH_MAX_PX) -> None:
        self.path = Path(path) if path is not None else default_path()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.models = list(models)
        if len(set(self.models)) != len(self.models):
            raise ValueError(f"model labels must be unique (one /models/<label>/ subtree each): {self.models}")
        #: label -> checkpoint path (None: untrained), for the accuracy table's checkpoint column
        self.checkpoints = dict(checkpoints or {})
        for m in self.models:
            L.model_root(m)  # reject names that cannot be paths, before anything is written
        self.thresholds = tuple(float(t) for t in thresholds)
        self.max_points = int(max_points)
        self.depth_max_side = int(depth_max_side)
        self.width_max_px = float(width_max_px)
        self.recording_id = recording_id or str(uuid.uuid4())
        self._lock = threading.RLock()
        self._closed = False
        self._success: dict[str, dict[int, tuple[bool, ...]]] = {m: {} for m in self.models}
        self.stats = {"samples": 0, "edits": 0, "log_s": 0.0}
        self.rec = rr.RecordingStream(application_id, recording_id=self.recording_id)
        self.rec.save(str(self.path), default_blueprint=blueprint.build(self.models))
        self._log_static()

    # -- setup ------------------------------------------------------------------------------
    def colour(self, model: str) -> tuple[int, int, int]:
        return PALETTE[self.models.index(model) % len(PALETTE)] if model in self.models else (200, 200, 200)

    def _log_static(self) -> None:
        """Frames, colour tables and every style component that never changes, once: per
        sample only the data itself is logged (each extra component costs a conversion)."""
        rec = self.rec
        rec.log(L.CAMERA, rr.Transform3D(parent_frame=L.WORLD_FRAME, child_frame=L.CAMERA_FRAME), static=True)
        rec.log(L.POINTS, rr.CoordinateFrame(L.CAMERA_FRAME), rr.Points3D.from_fields(radii=rr.Radius.ui_points(1.5)),
                static=True)
        for path in L.image_entities(self.models):
            rec.log(path, rr.CoordinateFrame(L.IMAGE_FRAME), static=True)
        rec.log(L.RGB, rr.EncodedImage.from_fields(media_type="image/jpeg", draw_order=0.0), static=True)
        rec.log(L.DEPTH, rr.CoordinateFrame(L.DEPTH_FRAME),
                rr.DepthImage.from_fields(meter=1.0, colormap="turbo", draw_order=-1.0), static=True)
        rec.log(L.GT_GRASPS, rr.LineStrips2D.from_fields(colors=[GT_COLOR], radii=[GT_RADIUS], draw_order=10.0),
                static=True)
        rec.log(L.GT_NEGATIVES, rr.LineStrips2D.from_fields(colors=[NEG_COLOR], radii=[GT_RADIUS], draw_order=10.0),
                static=True)
        contexts = {k: rr.AnnotationContext([rr.AnnotationInfo(id=i, label=lab, color=c)
                                             for i, lab, c in im.map_annotations(k, self.width_max_px)])
                    for k in L.MAP_KINDS}
        for m in self.models:
            rec.log(L.model_grasps(m), rr.LineStrips2D.from_fields(colors=[self.colour(m)], draw_order=20.0),
                    static=True)
            rec.log(L.model_gt(m), rr.LineStrips2D.from_fields(colors=[GT_COLOR], radii=[GT_RADIUS], draw_order=10.0),
                    static=True)
            for kind in L.MAP_KINDS:
                rec.log(L.model_map(m, kind), rr.CoordinateFrame(L.map_frame(m)), contexts[kind],
                        rr.SegmentationImage.from_fields(opacity=MAP_OPACITY[kind], draw_order=5.0), static=True)
            rec.log(L.model_metric(m, "best_iou"), rr.SeriesLines(colors=[self.colour(m)], names=[m]), static=True)
            for t in self.thresholds:
                rec.log(L.summary_accuracy(m, t), rr.SeriesLines(colors=[self.colour(m)], names=[f"{m} @{t:.2f}"]),
                        static=True)

    # -- per sample -------------------------------------------------------------------------
    def log_sample(self, index: int, sample: Sample, predictions: Mapping[str, Prediction],
                   verdicts: Mapping[str, Any] | None = None) -> None:
        """Log a sample, every model's prediction on it and (optionally) the metric's verdicts
        (``ImageVerdict`` or evaluator ``SampleRow`` per model) at ``sample = index``."""
        t0 = time.perf_counter()
        with self._lock:
            if self._closed:
                raise RuntimeError(f"{self.path}: recorder is closed")
            rec = self.rec
            rec.set_time(L.SAMPLE_TIMELINE, sequence=int(index))
            self._log_input(sample)
            self._log_gt(sample)
            for m in self.models:
                self._log_prediction(m, predictions.get(m))
                v = (verdicts or {}).get(m)
                if v is not None:
                    self._log_verdict(m, int(index), v, predictions.get(m))
            if verdicts:
                self._log_accuracy()
            self.stats["samples"] += 1
            self.stats["log_s"] += time.perf_counter() - t0

    def _log_input(self, sample: Sample) -> None:
        rec = self.rec
        h, w = sample.shape
        K = sample.intrinsics or Intrinsics.default_for(w, h)
        depth = sample.depth
        pts = None
        if depth is not None:
            pts, flat = deproject(depth, K, im.point_stride(h, w, self.max_points))
        # The frustum's image plane well in front of the scene, so it does not hide the points.
        dist = 0.25 * float(np.median(pts[:, 2])) if pts is not None and len(pts) else 0.1
        rec.log(L.PINHOLE, rr.Pinhole(image_from_camera=K.K, resolution=[w, h], parent_frame=L.CAMERA_FRAME,
                                      child_frame=L.IMAGE_FRAME, image_plane_distance=dist))
        rec.log(L.INFO, rr.TextDocument(_info_markdown(sample), media_type="text/markdown"))
        if sample.rgb is not None:
            rec.log(L.RGB, rr.EncodedImage.from_fields(blob=im.jpeg(sample.rgb)))
        else:
            rec.log(L.RGB, rr.Clear(recursive=False))
        if depth is not None and pts is not None:
            step = im.depth_step(h, w, self.depth_max_side)
            rec.log(L.DEPTH_WINDOW, rr.Transform3D(scale=[step, step, 1.0], parent_frame=L.IMAGE_FRAME,
                                                   child_frame=L.DEPTH_FRAME))
            rec.log(L.DEPTH, rr.DepthImage(im.depth_for_log(im.subsample(depth, step))))
            colours = sample.rgb.reshape(-1, 3)[flat] if sample.rgb is not None else None
            rec.log(L.POINTS, rr.Points3D(pts, colors=colours))
        else:
            rec.log(L.DEPTH, rr.Clear(recursive=False))
            rec.log(L.POINTS, rr.Clear(recursive=False))
        for text in sample.warnings:
            rec.log(L.WARNINGS, rr.TextLog(f"{sample.id}: {text}", level="WARN"))

    def _log_gt(self, sample: Sample) -> None:
        gt = rr.LineStrips2D(closed_strips(sample.grasps))
        self.rec.log(L.GT_GRASPS, gt)
        self.rec.log(L.GT_NEGATIVES, rr.LineStrips2D(closed_strips(sample.negatives)))
        for m in self.models:  # the same rows again under each model, for that model's view
            self.rec.log(L.model_gt(m), gt)

    def _log_prediction(self, m: str, p: Prediction | None) -> None:
        rec = self.rec
        if p is None:  # the model failed on this sample: show nothing rather than stale data
            rec.log(L.model_grasps(m), rr.Clear(recursive=False))
            for kind in L.MAP_KINDS:
                rec.log(L.model_map(m, kind), rr.Clear(recursive=False))
            return
        strips = closed_strips(p.grasps)
        ok = valid_mask(p.grasps)
        scores = p.scores[ok]
        radii = np.full(len(strips), LINE_RADIUS, dtype=np.float32)
        radii[:1] = TOP_RADIUS  # best first: the top-1 grasp is what the metric judges
        rec.log(L.model_grasps(m), rr.LineStrips2D(strips, radii=radii, labels=[f"{s:.2f}" for s in scores]))
        if not p.maps or p.window is None or "quality" not in p.maps:
            for kind in L.MAP_KINDS:
                rec.log(L.model_map(m, kind), rr.Clear(recursive=False))
            return
        win = p.window
        s = win.map_size
        rec.log(L.model_window(m), rr.Transform3D(
            translation=[win.left, win.top, 0.0], scale=[win.width / s, win.height / s, 1.0],
            parent_frame=L.IMAGE_FRAME, child_frame=L.map_frame(m)))
        classes = im.map_classes(p.maps, self.width_max_px)
        for kind in L.MAP_KINDS:
            if kind in classes:
                rec.log(L.model_map(m, kind), rr.SegmentationImage(classes[kind]))
            else:
                rec.log(L.model_map(m, kind), rr.Clear(recursive=False))

    def _log_verdict(self, m: str, index: int, verdict: Any, p: Prediction | None) -> None:
        values = verdict_metrics(verdict, self.thresholds)
        if p is not None and len(p.scores):
            values["top_score"] = float(p.scores[0])
        total = (p.timings_ms or {}).get("total") if p is not None else None
        if total is not None and total > 0:  # this sample's own model time (stored results carry none)
            values["latency_ms"] = float(total)
        for key, value in values.items():
            if np.isfinite(value):
                self.rec.log(f"{L.model_metrics(m)}/{key}", rr.Scalars(value))
        self._success[m][index] = tuple(bool(values.get(f"success/{L.threshold_part(t)}", 0.0))
                                        for t in self.thresholds)
        code = getattr(verdict, "reason", None)
        if code is not None:  # the first threshold's reason, in the viewer's and eval's words
            self.rec.log(L.model_reason(m), rr.TextLog(f"{reason_text(code)} ({code})",
                                                       level="INFO" if code == "ok" else "WARN"))

    def _log_accuracy(self) -> None:
        for m in self.models:
            for t, acc in zip(self.thresholds, self.accuracy(m), strict=True):
                if np.isfinite(acc):
                    self.rec.log(L.summary_accuracy(m, t), rr.Scalars(acc))
        self.rec.log(L.SUMMARY_TABLE, rr.TextDocument(self.summary_markdown(), media_type="text/markdown"),
                     static=True)

    # -- summary ----------------------------------------------------------------------------
    def accuracy(self, model: str) -> list[float]:
        """Accuracy per threshold over the distinct samples judged so far (NaN before any);
        a sample seen twice (e.g. after a label edit) counts with its latest verdict."""
        rows = list(self._success.get(model, {}).values())
        if not rows:
            return [float("nan")] * len(self.thresholds)
        a = np.asarray(rows, dtype=np.float64)
        return a.mean(axis=0).tolist()

    def summary_markdown(self) -> str:
        """One row per model instance (label, checkpoint file, samples judged, accuracies)."""
        head = "| model | checkpoint | samples | " + " | ".join(f"acc@{t:.2f}" for t in self.thresholds) + " |"
        sep = "|---|---|---:|" + "---:|" * len(self.thresholds)
        lines = ["## Accuracy per Jaccard threshold", "", head, sep]
        for m in self.models:
            accs = " | ".join("-" if not np.isfinite(a) else f"{a:.3f}" for a in self.accuracy(m))
            ckpt = self.checkpoints.get(m)
            shown = Path(ckpt).name if ckpt else ("untrained" if m in self.checkpoints else "-")
            lines.append(f"| {_md_cell(m)} | {_md_cell(shown)} | {len(self._success[m])} | {accs} |")
        return "\n".join(lines)

    # -- events -----------------------------------------------------------------------------
    def log_edit(self, text: str, sample_index: int | None = None) -> None:
        """A label edit as a line in ``/edits`` (on the sample's time when one is given)."""
        with self._lock:
            if self._closed:
                raise RuntimeError(f"{self.path}: recorder is closed")
            if sample_index is None:
                self.rec.disable_timeline(L.SAMPLE_TIMELINE)
            else:
                self.rec.set_time(L.SAMPLE_TIMELINE, sequence=int(sample_index))
            self.rec.log(L.EDITS, rr.TextLog(str(text), level="INFO"))
            self.stats["edits"] += 1

    def log_text(self, text: str, level: str = "WARN") -> None:
        """A note in ``/warnings`` (e.g. a sample that failed to load), on no sample."""
        with self._lock:
            if self._closed:
                return
            self.rec.disable_timeline(L.SAMPLE_TIMELINE)
            self.rec.log(L.WARNINGS, rr.TextLog(str(text), level=level))

    def flush(self) -> None:
        with self._lock:
            if not self._closed:
                self.rec.flush()

    def close(self) -> None:
        """Write the summary, flush everything to disk and detach the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self.rec.log(L.SUMMARY_TABLE, rr.TextDocument(self.summary_markdown(), media_type="text/markdown"),
                         static=True)
            self.rec.flush()
            self.rec.disconnect()

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _md_cell(text: str) -> str:
    """Text safe inside a markdown table cell (a ``|`` would start a new column)."""
    return str(text).replace("|", "\\|")


def _info_markdown(sample: Sample) -> str:
    lines = [f"**{sample.id}** ({sample.format or 'unknown format'})", ""]
    lines += [f"- {k}: `{v}`" for k, v in sample.sources.items()]
    if sample.n_invalid:
        lines.append(f"- {sample.n_invalid} invalid GT rows (NaN) not drawn")
    return "\n".join(lines)
