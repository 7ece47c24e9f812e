"""``cmacf-viz serve``: the live viewer (a viser web app) over a dataset and models.

With no arguments it opens the bundled demo set with every shipped model (``model/*.safetensors``);
until checkpoints ship it falls back to freshly initialised registered models and says, in the
terminal and in the GUI, that they are untrained.
"""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from typing import Annotated

import typer

#: Shown when nothing is shipped: CMACF-Net and the four baselines (the ablations stay opt-in).
FALLBACK_MODELS = ("cmacf", "grconvnet3", "ggcnn", "se-resunet", "tf-grasp")
FORMATS = ("cornell", "jacquard", "frames", "pointcloud")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def load_models(specs: list[str], device: str, precision: str, threads: int | None = None,
                trust_pickle: bool = False) -> tuple[list, str]:
    """Predictors for ``--model NAME[=CHECKPOINT][@LABEL]`` specs (a name with nothing shipped
    runs untrained), or the shipped/untrained defaults; plus a notice (empty when every model has
    trained weights). Raises ``PredictorError`` / ``ModelSpecError`` with a clear message."""
    from cmacf_viz.models import list_models
    from cmacf_viz.pipeline.instances import load_instances, shipped_stems
    from cmacf_viz.pipeline.predictor import Predictor
    from cmacf_viz.pipeline.zoo import model_dir, shipped_checkpoint

    registered = list_models()
    predictors = []
    if specs:
        predictors = load_instances(specs, device=device, precision=precision, threads=threads,
                                    trust_pickle=trust_pickle, untrained="fallback")
    else:
        # Every checkpoint in model/: ours, named after their networks (in registry order), then
        # the others (the official published weights, e.g. ggcnn-cornell), labelled by file stem.
        ours = [n for n in registered if shipped_checkpoint(n) is not None]
        shipped = ours + [s for s in shipped_stems() if s not in ours and s not in registered]
        if shipped:
            predictors = load_instances(shipped, device=device, precision=precision, threads=threads)
        else:
            names = [n for n in FALLBACK_MODELS if n in registered] or registered[:5]
            predictors = [Predictor.load(n, device=device, precision=precision, init="random", threads=threads)
                          for n in names]
            typer.echo(f"notice: no checkpoints in {model_dir()}; showing UNTRAINED (randomly initialised) "
                       f"models: {', '.join(names)}")
    untrained = [getattr(p, "label", p.name) for p in predictors if p.checkpoint is None]
    notice = ""
    if untrained:
        notice = ("⚠ **untrained models** (random weights, predictions are meaningless): "
                  + ", ".join(untrained))
    return predictors, notice


def make_recorder(record: Path | None, no_record: bool, models: list[str],
                  checkpoints: dict[str, str | None] | None = None):
    """The session recorder (``recordings/<date>-<time>-<id>.rrd`` unless ``--record PATH``),
    or None with ``--no-record`` or where the record layer is not installed."""
    if no_record:
        return None
    try:
        from cmacf_viz.record.session import SessionRecorder
    except ImportError:
        typer.echo("notice: recording is unavailable (rerun-sdk not installed)")
        return None
    rec = SessionRecorder(record, models, checkpoints=checkpoints)
    typer.echo(f"recording to {rec.path}")
    return rec


def make_editor_factory(dataset, write_labels: str, recorder):
    """The GT editor's per-tab factory (label store, journal, undo), where installed."""
    try:
        from cmacf_viz.app import editing
    except ImportError:
        return None
    return editing.make_editor_factory(dataset, write_labels=write_labels, recorder=recorder)


def register(app: typer.Typer) -> None:
    @app.command("serve")
    def serve(
        data: Annotated[Path | None, typer.Option("--data", help="Dataset: Cornell, Jacquard, frame folder, .pcd/.ply.")] = None,
        format: Annotated[str | None, typer.Option("--format", help=f"Force a reader: {', '.join(FORMATS)}.")] = None,
        model: Annotated[list[str] | None, typer.Option("--model", "-m", help=(
            "NAME[=CHECKPOINT][@LABEL]: a network or a checkpoint in model/, optionally with any checkpoint "
            "file (ours, or an official one) and a label; repeat for several, the same NAME too."))] = None,
        trust_pickle: Annotated[bool, typer.Option("--trust-pickle", help=(
            "Allow a GR-ConvNet whole-module pickle (read with a restricted unpickler)."))] = False,
        results: Annotated[list[Path] | None, typer.Option("--results", help=(
            "A results folder of `cmacf-viz eval --out DIR` (repeatable): triage and samples table filled "
            "at once from it, its stored top-k drawn, no inference (networks load only for heatmaps)."))] = None,
        host: Annotated[str, typer.Option("--host", help="Address to bind (loopback by default).")] = "127.0.0.1",
        port: Annotated[int, typer.Option("--port", min=0, max=65535, help="0 picks a free port.")] = 8080,
        allow_remote: Annotated[bool, typer.Option("--allow-remote", help="Needed to bind a non-loopback address.")] = False,
        device: Annotated[str, typer.Option("--device", help="cpu or cuda.")] = "cpu",
        precision: Annotated[str, typer.Option("--precision", help="fp32 or bf16.")] = "fp32",
        watch: Annotated[Path | None, typer.Option("--watch", help="Follow a frames folder; new frames show live.")] = None,
        record: Annotated[Path | None, typer.Option("--record", help="Session recording (.rrd) path.")] = None,
        no_record: Annotated[bool, typer.Option("--no-record", help="Do not record the session.")] = False,
        write_labels: Annotated[str, typer.Option("--write-labels", help="overlay (default) or in-place.")] = "overlay",
        top_k: Annotated[int, typer.Option("--top-k", min=1, max=20, help="Grasps decoded per model.")] = 5,
        threads: Annotated[int | None, typer.Option("--threads", min=1, help=(
            "CPU threads for inference (default: torch's). On a busy shared machine 1 is often fastest."))] = None,
    ) -> None:
        """Open the live viewer in the browser (prints the URL)."""
        if format is not None and format not in FORMATS:
            raise typer.BadParameter(f"unknown format {format!r}; use one of {FORMATS}", param_hint="--format")
        if write_labels not in ("overlay", "in-place"):
            raise typer.BadParameter("use overlay or in-place", param_hint="--write-labels")
        if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
            raise typer.BadParameter("use cpu or cuda", param_hint="--device")
        if not is_loopback(host):
            if not allow_remote:
                typer.echo(f"error: --host {host} is not a loopback address; add --allow-remote to expose "
                           "the viewer (and your data) to the network", err=True)
                raise typer.Exit(2)
            typer.echo(f"WARNING: serving on {host}: anyone who can reach this address can see the data "
                       "and edit labels. There is no authentication.", err=True)

        # Before torch loads OpenMP: idle worker threads sleep instead of spinning, which on a
        # busy machine made inference several times slower (bench/bench_models.py).
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        from cmacf_viz.data.open import open_dataset
        from cmacf_viz.data.sample import DataError

        reopen = None
        try:
            if watch is not None:
                watch.mkdir(parents=True, exist_ok=True)
                watch_dir = watch

                def reopen():
                    return open_dataset(watch_dir, format="frames")

                dataset = reopen()
            elif data is not None:
                dataset = open_dataset(data, format=format)
                if len(dataset) == 0:  # as ``inspect`` does (a --watch folder may start empty)
                    typer.echo(f"error: {data}: no {dataset.format} samples found", err=True)
                    raise typer.Exit(2)
            else:
                from cmacf_viz.data.synth import demo_path

                dataset = open_dataset(demo_path(), format="jacquard")
        except (DataError, FileNotFoundError) as e:
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(2) from None
        predictors, notice = [], ""
        if model or not results:  # --results alone: the stored grasps, no network (nor torch) loaded
            from cmacf_viz.pipeline.predictor import PredictorError

            try:
                predictors, notice = load_models(list(model or []), device, precision, threads, trust_pickle)
            except (PredictorError, KeyError, ValueError, RuntimeError) as e:
                typer.echo(f"error: cannot load model: {e}", err=True)
                raise typer.Exit(2) from None
        loaded_results = None
        if results:
            from cmacf_viz.app.layout import model_color
            from cmacf_viz.app.stored import results_for_serve
            from cmacf_viz.results import ResultsError

            try:
                stored, loaded_results = results_for_serve(results, dataset, predictors, model_color)
            except ResultsError as e:
                typer.echo(f"error: {e}", err=True)
                raise typer.Exit(2) from None
            predictors = [*predictors, *stored]
        names = [getattr(p, "label", None) or p.name for p in predictors]
        recorder = make_recorder(record, no_record, names, {p.label: p.checkpoint for p in predictors})
        editor_factory = make_editor_factory(dataset, write_labels, recorder)
        if loaded_results is not None:
            from cmacf_viz.app.stored import flag_edited, label_edits

            flag_edited(loaded_results, dataset.ids, *label_edits(editor_factory))
            n = sum(int(m.columns.has.sum()) for m in loaded_results.models)
            typer.echo(f"results: {n} per-sample results of {len(loaded_results.models)} model instances from "
                       f"{', '.join(str(r) for r in results)} in {loaded_results.seconds:.2f} s; "
                       f"{loaded_results.stale_count()} flagged stale")
            for note in loaded_results.notes:
                typer.echo(f"results: {note}")

        from cmacf_viz.app.server import run_viewer

        code = run_viewer(dataset, predictors, host=host, port=port, recorder=recorder,
                          editor_factory=editor_factory, watch_dir=watch, reopen=reopen, top_k=top_k,
                          notice=notice, echo=typer.echo, results=loaded_results)
        if code:
            raise typer.Exit(code)
