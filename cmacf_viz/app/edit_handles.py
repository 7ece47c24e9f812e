"""The editor's handles on the GT panel: the selected rectangle, its five drag handles (one
batched icosphere node), the add gesture's first click and the training-target preview (a mixin
of :class:`cmacf_viz.app.editing.Editor`; geometry in :mod:`cmacf_viz.labels.handles`)."""

from __future__ import annotations

import traceback
from typing import TYPE_CHECKING, Any

import numpy as np

from cmacf_viz.app import render
from cmacf_viz.labels import handles as hg
from cmacf_viz.labels.overlay import target_preview

HANDLE_COLORS = np.array([(255, 255, 255), (255, 140, 0), (255, 140, 0), (0, 200, 255), (230, 60, 230)],
                         dtype=np.uint8)
HANDLE_RADIUS = 0.012  # world units (panels are 1 unit wide)
SELECTED_COLOR = (255, 230, 0)
Z_EDIT = -0.004
Z_TARGET = -0.0015


class HandleMixin:
    """Drags and drawing of one tab's :class:`~cmacf_viz.app.editing.Editor`."""

    if TYPE_CHECKING:  # the rest of the editor's state and methods: app/editing.py's Editor
        _drag: dict[str, Any] | None
        _handles: Any
        handle_scale: float
        def __getattr__(self, name: str) -> Any: ...

    def on_drag(self, event: Any) -> None:
        """Handle drags (``instance_index`` picks the handle; Shift snaps the angle)."""
        with self._lock:
            if self.plane is None or self.selected is None or self.sample is None:
                return
            uv = self.plane.world_to_pixel(np.asarray(event.end_position))
            if event.phase == "start":
                k = event.instance_index if event.instance_index is not None else 0
                self._drag = {"handle": hg.HANDLES[int(k)], "grasp": self.selection_grasp(),
                              "uv": uv, "version": self.version, "index": self.selected, "sample": self.sample.id}
                return
            d = self._drag
            if d is None or d["sample"] != self.sample.id:
                return
            new = hg.drag(d["grasp"], d["handle"], d["uv"], uv, snap=event.modifier == "shift")
            if event.phase == "update":
                self.saved_md.content = "_editing… (not saved yet)_"
                self._draw(preview=new)
                return
            self._drag = None  # "end" (also fires on cancel/disconnect): commit what was shown
            if d["index"] != self.selected:
                return
        self.edit_selected(new, base_version=d["version"], before=d["grasp"])

    def _draw(self, preview: np.ndarray | None = None) -> None:
        plane = self.plane
        scene = self.scene
        prefix = "/panels/gt/edit"
        if plane is None or self.sample is None:
            return
        g = self.grasps()
        sel = None
        rows = self.group_rows()
        members = None
        if self.selected is not None and self.selected < len(g) and np.isfinite(g[self.selected]).all():
            sel = self.selection_grasp() if preview is None else preview
            if rows is not None:  # every jaw of the group, thin, around the thick outline
                members = g[rows] if preview is None else hg.group_preview(g[rows], self.selection_grasp(), preview)
        if members is not None:
            render.draw_rects(scene, f"{prefix}/jaws", members, plane, SELECTED_COLOR, thickness=1.0, z=Z_EDIT)
        else:
            scene.remove_by_name(f"{prefix}/jaws")
        if sel is not None:
            render.draw_rects(scene, f"{prefix}/selected", sel[None], plane, SELECTED_COLOR, thickness=3.0,
                              z=Z_EDIT)
            pts = plane.pixel_to_world(hg.handle_points(sel), plane.centre[2] + Z_EDIT - 0.001)
            self._ensure_handles(pts.astype(np.float32))
        else:
            scene.remove_by_name(f"{prefix}/selected")
            if self._handles is not None:
                self._handles.visible = False
        if self.adding:
            p = plane.pixel_to_world(self.adding[0], plane.centre[2] + Z_EDIT)
            scene.add_icosphere(f"{prefix}/first_click", radius=HANDLE_RADIUS * self.handle_scale, color=(255, 140, 0),
                                position=p)
        else:
            scene.remove_by_name(f"{prefix}/first_click")
        if self.show_target:
            shown = g.copy()
            if preview is not None and self.selected is not None:
                if members is not None and rows is not None:
                    shown[rows] = members
                else:
                    shown[self.selected] = preview
            rgba = target_preview(shown, self.sample.shape)
            scene.add_image(f"{prefix}/target", rgba, plane.width, plane.height, format="png",
                            position=(plane.centre[0], plane.centre[1], plane.centre[2] + Z_TARGET),
                            cast_shadow=False, receive_shadow=False)
        else:
            scene.remove_by_name(f"{prefix}/target")
        try:
            self.session.client.flush()
        except Exception:
            traceback.print_exc()

    def _ensure_handles(self, positions: np.ndarray) -> None:
        """One batched icosphere node for the five handles; moved by updating its positions
        (re-adding it mid-drag would end the drag)."""
        if self._handles is None:
            import trimesh

            sphere = trimesh.creation.icosphere(subdivisions=2, radius=HANDLE_RADIUS)
            n = len(positions)
            h = self.scene.add_batched_meshes_simple(
                "/panels/gt/edit/handles", np.asarray(sphere.vertices, dtype=np.float32),
                np.asarray(sphere.faces, dtype=np.uint32),
                batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (n, 1)),
                batched_positions=positions, batched_colors=HANDLE_COLORS, cast_shadow=False,
                receive_shadow=False, batched_scales=np.full(n, self.handle_scale, np.float32))
            h.on_drag("left")(self.on_drag)
            h.on_drag("left", modifier="shift")(self.on_drag)
            self._handles = h
        else:
            self._handles.batched_positions = positions
            scales = self._handles.batched_scales
            if scales is None or len(scales) != len(positions):
                self._handles.batched_scales = np.full(len(positions), self.handle_scale, np.float32)
            self._handles.visible = True

    def set_world_per_pixel(self, world_per_px: float) -> None:
        """The camera zoomed (navigator.py): keep the handles navigation.HANDLE_SCREEN_PX wide."""
        from cmacf_viz.app.navigation import handle_scale

        scale = handle_scale(world_per_px, HANDLE_RADIUS)
        if abs(scale - self.handle_scale) <= 0.02 * self.handle_scale:
            return
        self.handle_scale = scale
        if self._handles is not None:
            self._handles.batched_scales = np.full(len(self._handles.batched_positions), scale, np.float32)
            self.session.client.flush()
