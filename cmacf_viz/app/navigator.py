"""One tab's navigation over viser (modes, fit / reset view, zoom-dependent sizes).

The pure parts (camera poses, the browser script, handle sizes) are in :mod:`navigation`; this
is the thin adapter a :class:`~cmacf_viz.app.viewer.ClientSession` owns: the *View* folder
(mode, *fit*, *reset view*), their hotkeys, and a camera callback that keeps a 2D camera
face-on, keeps the edit handles a fixed number of screen pixels wide and picks the panels'
texture size for the current zoom (:func:`textures.display_side`).
"""

from __future__ import annotations

import threading
import traceback
from typing import Any

import numpy as np
from viser import _messages

from cmacf_viz.app import navigation, textures
from cmacf_viz.app.layout import PANEL_WIDTH

GUI_WIDTH_PX = 400  # the control panel's width (theme control_width="large"), kept clear of panels


def viewport_size(camera: Any) -> tuple[int, int]:
    """The tab's viewport in pixels; 1280 x 720 until the browser has reported its camera."""
    try:
        w, h = int(camera.image_width), int(camera.image_height)
    except (AssertionError, AttributeError):
        return 1280, 720
    return (w, h) if w > 0 and h > 0 else (1280, 720)


class Navigator:
    """The *View* controls of one tab (see the module docstring)."""

    def __init__(self, session: Any, fov: float) -> None:
        self.session = session
        self.client = session.client
        self.fov = fov
        self._ref_viewport: tuple[int, int] | None = None  # see _viewport
        self.mode = "2d"
        self._lock = threading.Lock()
        self._script_mode: str | None = None
        self._settled = False  # True once the browser reported the face-on pose we set
        self._max_side = textures.SIDE_BUCKETS[-1]
        gui = session.gui
        with gui.add_folder("View"):
            self.mode_group = gui.add_button_group("view", options=navigation.MODES)
            self.fit_btn = gui.add_button("fit panel (0)")
            self.reset_btn = gui.add_button("reset view (R)")
            gui.add_markdown("2D: drag to pan, wheel to zoom at the cursor. 3D: drag to orbit the cloud.")
        self.mode_group.on_click(lambda _e: self.set_mode("3d" if self.mode_group.value == navigation.MODES[1]
                                                          else "2d"))
        self.fit_btn.on_click(lambda _e: self.fit())
        self.reset_btn.on_click(lambda _e: self.reset())
        fit_cmd = gui.add_command("Fit panel", hotkey="0", description="frame the panel at the centre of the view")
        reset_cmd = gui.add_command("Reset view", hotkey="R", description="2D, every panel in view")
        mode_cmd = gui.add_command("Toggle 2D / 3D", hotkey="V", description="panels face-on or orbit the cloud")
        fit_cmd.on_trigger(lambda _e: self.fit())
        reset_cmd.on_trigger(lambda _e: self.reset())
        mode_cmd.on_trigger(lambda _e: self.set_mode("2d" if self.mode == "3d" else "3d"))
        self.client.camera.on_update(lambda _cam: self.on_camera())

    # -- browser side ----------------------------------------------------------------------
    def _send_script(self) -> None:
        """Put the tab's camera controls in this mode (idempotent; sent on each mode change
        and with each new layout, so a reconnected page gets it too)."""
        try:
            self.client._websock_connection.queue_message(
                _messages.RunJavascriptMessage(navigation.controls_script(self.mode)))
            self._script_mode = self.mode
        except Exception:
            traceback.print_exc()

    def _set_camera(self, pos, look) -> None:
        self._settled = False
        cam = self.client.camera
        cam.fov = self.fov
        cam.position = pos
        cam.look_at = look
        cam.up_direction = (0.0, -1.0, 0.0)

    def _viewport(self) -> tuple[float, float]:
        """Aspect and GUI share of the view. The browser reports its camera in render pixels,
        which viser's adaptive resolution scales with the frame rate (1280 CSS px came back as
        1120 in software GL), while the control panel is 400 CSS px: so the size first used is
        kept until the aspect changes (a real resize), and reset view always gives one framing."""
        w, h = viewport_size(self.client.camera)
        ref = self._ref_viewport
        if ref is None or abs(ref[0] / ref[1] - w / h) > 0.01:
            self._ref_viewport = ref = (w, h)
        return ref[0] / ref[1], min(0.6, GUI_WIDTH_PX / ref[0])

    # -- the controls ----------------------------------------------------------------------
    def layout_changed(self) -> None:
        """New panels: frame them in the current mode."""
        self.max_side_for(self.session.sample)
        if self.mode == "3d" and self.session.panel("cloud") is not None:
            self.set_mode("3d", force=True)
        else:
            self.mode = "2d"
            self.reset(send=False)
        self._send_script()

    def max_side_for(self, sample: Any) -> None:
        """Textures never exceed the image itself (no upsampling)."""
        try:
            h, w = sample.shape
            self._max_side = textures.display_side(max(h, w))
        except Exception:
            self._max_side = textures.SIDE_BUCKETS[-1]

    def side_for(self, world_per_px: float) -> int:
        """Texture side for panels drawn at ``world_per_px`` (capped at the image's own size)."""
        return min(self._max_side, textures.display_side(PANEL_WIDTH / world_per_px))

    def reset(self, send: bool = True) -> None:
        """Reset view: 2D mode, every panel framed face-on."""
        panels = self.session.panels
        if not panels:
            return
        was_3d = self.mode == "3d"
        self.mode = "2d"
        aspect, gui = self._viewport()
        pos, look = navigation.fit_camera(panels, self.fov, aspect, gui)
        _, h = viewport_size(self.client.camera)
        self.session.tex_side = self.side_for(navigation.world_per_pixel(abs(pos[2]), self.fov, h))
        try:
            with self.client.atomic():
                self._set_camera(pos, look)
                if was_3d:
                    self.session.set_panels_visible(True)
                self._sync_group()
                if send or was_3d:
                    self._send_script()
            self.client.flush()
        except Exception:
            traceback.print_exc()

    def fit(self) -> None:
        """Fit: frame the panel at the centre of the view (2D)."""
        panels = [p for p in self.session.panels]
        if not panels:
            return
        if self.mode == "3d":
            self.reset()
            return
        try:
            look = np.asarray(self.client.camera.look_at, dtype=np.float64)
        except Exception:
            look = np.zeros(3)
        panel = navigation.panel_at(panels, look[:2])
        if panel is None:
            return
        aspect, gui = self._viewport()
        self._set_camera(*navigation.fit_camera([panel], self.fov, aspect, gui))
        self.client.flush()

    def set_mode(self, mode: str, force: bool = False) -> None:
        """2D panels or 3D cloud (see :mod:`navigation`)."""
        if mode == self.mode and not force:
            return
        if mode == "2d":
            self.reset()
            return
        cloud = self.session.panel("cloud")
        if cloud is None:
            self.session.notify("No 3D view", "this sample has no depth, so there is no point cloud")
            self._sync_group()
            return
        self.mode = "3d"
        try:
            with self.client.atomic():
                self.session.set_panels_visible(False)
                self._set_camera(*navigation.orbit_camera(cloud, self.fov))
                self._sync_group()
                self._send_script()
            self.client.flush()
        except Exception:
            traceback.print_exc()

    def _sync_group(self) -> None:
        want = navigation.MODES[1] if self.mode == "3d" else navigation.MODES[0]
        if self.mode_group.value != want:
            self.mode_group.value = want

    # -- camera updates from the browser ----------------------------------------------------
    def on_camera(self) -> None:
        """Keep a 2D camera face-on; size handles and textures for the current zoom."""
        if not self._lock.acquire(blocking=False):
            return  # a previous update is still being handled: the next one will catch up
        try:
            cam = self.client.camera
            pos, look = np.asarray(cam.position, dtype=np.float64), np.asarray(cam.look_at, dtype=np.float64)
            if self.mode != "2d":
                return
            off_axis = navigation.face_on_error(pos, look) > navigation.FACE_ON_TOLERANCE_RAD
            if not self._settled:
                # The pose we set has not reached the browser yet (its first reports are the
                # default view): snapping that would undo our own framing.
                if off_axis:
                    return
                self._settled = True
            if off_axis:
                p, t = navigation.face_on(pos, look)
                self._set_camera(p, t)
                pos = np.asarray(p)
            _, h = viewport_size(cam)
            wpp = navigation.world_per_pixel(abs(float(pos[2])), float(cam.fov), h)
            self.session.zoom_changed(wpp, self.side_for(wpp))
        except Exception:
            traceback.print_exc()
        finally:
            self._lock.release()
