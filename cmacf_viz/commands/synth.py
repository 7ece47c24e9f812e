"""``cmacf-viz synth OUT``: generate synthetic Jacquard-format scenes with geometric grasp labels."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def synth(
    out: Annotated[Path, typer.Argument(file_okay=False, help="output folder (Jacquard layout + synth.json)")],
    scenes: Annotated[int, typer.Option("--scenes", min=1, help="number of scenes (object-hash folders)")] = 100,
    seed: Annotated[int, typer.Option("--seed", help="seed: the same seed gives the same bytes")] = 0,
    size: Annotated[int, typer.Option("--size", min=32, help="image side in pixels (Jacquard: 1024)")] = 1024,
    clutter: Annotated[str, typer.Option("--clutter", help="objects per scene, K or a range LO-HI drawn per scene (placed without overlap)")] = "1",
    meshes: Annotated[Path | None, typer.Option("--meshes", exists=True, file_okay=False,
                                                help="folder of .obj/.stl/.ply meshes to use instead of the procedural families")] = None,
    views: Annotated[int, typer.Option("--views", min=1, help="camera views per scene")] = 1,
    families: Annotated[str | None, typer.Option("--families", help="comma-separated families (default: all; 'user' = --meshes); "
                                                                   "a family listed twice is drawn twice as often")] = None,
    workers: Annotated[int, typer.Option("--workers", min=1, help="worker processes")] = 1,
    quiet: Annotated[bool, typer.Option("--quiet", help="no progress bar")] = False,
    label_rule: Annotated[str, typer.Option("--label-rule", help="default; jacquard: jaws of a grasp share x, y, angle, "
                                            "opening, tight clearance; jacquard-contact: also write the opening as "
                                            "the contact width + 2 mm (docs/data.md, Synthetic data levers)")] = "default",
    camera: Annotated[str, typer.Option("--camera", help="default, or jacquard: straight down from 1.5 m, 30.6 deg, "
                                        "12-45 cm objects (matched to the real samples)")] = "default",
    placement: Annotated[str, typer.Option("--placement", help="apart (1 cm gaps), or touching: clutter pushed "
                                           "against / stacked on earlier objects")] = "apart",
    lighting: Annotated[str, typer.Option("--lighting", help="default (hard shadow, 25-45 % ambient), or jacquard: "
                                          "soft shadows, 50-75 % ambient (matched to the real samples)")] = "default",
) -> None:
    """Render tabletop scenes on the CPU (open3d raycasting) and label parallel-jaw grasps from the
    geometry; writes RGB.png, perfect_depth.tiff, stereo_depth.tiff, mask.png, grasps.txt."""
    from cmacf_viz.data.synth.generator import generate_dataset
    from cmacf_viz.data.synth.objects import MeshFolderError
    from cmacf_viz.data.synth.recipe import Recipe

    fams = [f.strip() for f in families.split(",") if f.strip()] if families else None
    try:
        recipe = Recipe(labels=label_rule, camera=camera, placement=placement, lighting=lighting)
        data = generate_dataset(out, scenes, seed, size=size, clutter=clutter, meshes=meshes, workers=workers,
                                views=views, families=fams, progress=not quiet, recipe=recipe)
    except (MeshFolderError, ValueError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    per = data["grasps_per_view"]
    elapsed = float(data["elapsed_s"])  # type: ignore[arg-type]
    typer.echo(f"wrote {data['scenes']} scenes x {data['views']} views to {out} in {elapsed:.1f} s "
               f"({data['scenes'] / max(elapsed, 1e-9):.2f} scenes/s); grasps per view: "  # type: ignore[operator]
               f"mean {per['mean']}, min {per['min']}, max {per['max']}")  # type: ignore[index]


def register(app: typer.Typer) -> None:
    app.command("synth")(synth)
