"""Rendering of a rover on its terrain (matplotlib, no display needed for ``rgb_array``).

One frame has four panels, after the paper's Figs. 7 and 8:

* top view: the height map (and soil map when there are several soils), the trajectory of
  the body reference point, the rover's hubs and body outline, the waypoints;
* side profile along the rover's heading: the terrain profile, the wheels, the body, and the
  contact-force arrows (the ground's force on each wheel, ``Fn n + Ft t`` projected on the
  profile plane; 0.3 m for a sixth of the weight);
* a per-wheel read-out: longitudinal slip and sinkage bars, with the values.

``RoverRenderer(mode="rgb_array").render(data)`` returns a uint8 array (H, W, 3) drawn by
the Agg canvas (``FigureCanvasAgg`` -> ``buffer_rgba``); ``mode="human"`` draws into a
pyplot window when a display is available and silently does nothing otherwise (headless CI).
Artists are created once and updated, so a frame takes a few tens of ms.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

__all__ = ["RoverRenderer", "display_available", "render_frame"]

WHEELS = ("FL", "FR", "ML", "MR", "RL", "RR")


def display_available() -> bool:
    """Whether a pyplot window can be shown (an interactive backend and a display)."""
    try:
        import matplotlib
    except ImportError:
        return False
    backend = str(matplotlib.get_backend()).lower()
    if backend in ("agg", "pdf", "ps", "svg", "cairo", "template", "pgf") or "inline" in backend:
        return False
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    return True


class RoverRenderer:
    """Draws :class:`~rover_slip_env.envs.core.RenderData` frames (see the module docstring)."""

    def __init__(self, mode: str = "rgb_array", width: int = 800, height: int = 600, dpi: int = 100):
        if mode not in ("rgb_array", "human"):
            raise ValueError(f"mode = {mode!r}; allowed: 'rgb_array', 'human'")
        try:
            from matplotlib.figure import Figure
        except ImportError as e:  # pragma: no cover - matplotlib is in the render extra
            raise ImportError("rendering needs matplotlib: pip install 'rover-slip-env[render]'") from e
        self.mode = mode
        self.size = (width, height)
        self._human = mode == "human" and display_available()
        if mode == "human" and not self._human:
            self.fig = None
            return
        if self._human:
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
            self.canvas = self.fig.canvas
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            self.fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
            self.canvas = FigureCanvasAgg(self.fig)
        self._built = False
        self._terrain_key = None

    # ------------------------------------------------------------------------------------
    def _build(self):
        fig = self.fig
        gs = fig.add_gridspec(
            2,
            2,
            width_ratios=(2.2, 1.0),
            height_ratios=(1.25, 1.0),
            wspace=0.3,
            hspace=0.38,
            left=0.07,
            right=0.98,
            top=0.9,
            bottom=0.08,
        )
        self.ax_top = fig.add_subplot(gs[0, 0])
        self.ax_side = fig.add_subplot(gs[1, 0])
        self.ax_slip = fig.add_subplot(gs[0, 1])
        self.ax_sink = fig.add_subplot(gs[1, 1])
        a = self.ax_top
        a.set_xlabel("x [m]", fontsize=8)
        a.set_ylabel("y [m]", fontsize=8)
        a.set_aspect("equal", adjustable="box")
        self.im = a.imshow(
            np.zeros((2, 2)), origin="lower", cmap="YlOrBr", extent=(0, 1, 0, 1), interpolation="nearest"
        )
        self.im_soil = a.imshow(
            np.zeros((2, 2)),
            origin="lower",
            cmap="Set1",
            alpha=0.0,
            extent=(0, 1, 0, 1),
            interpolation="nearest",
            vmin=0,
            vmax=8,
        )
        (self.traj,) = a.plot([], [], "-", color="tab:red", lw=1.2)
        (self.body,) = a.plot([], [], "-", color="tab:blue", lw=1.5)
        self.hub_pts = a.scatter(np.zeros(6), np.zeros(6), s=16, c="tab:blue", zorder=5)
        (self.wps,) = a.plot([], [], "x", color="tab:green", ms=7, mew=2)
        (self.wp_cur,) = a.plot([], [], "o", mfc="none", color="tab:green", ms=12, mew=1.5)
        self.soil_txt = a.text(
            0.01,
            0.02,
            "",
            transform=a.transAxes,
            fontsize=7,
            va="bottom",
            bbox=dict(boxstyle="round", fc="w", alpha=0.7, lw=0),
        )
        s = self.ax_side
        s.set_xlabel("distance along the heading [m]", fontsize=8)
        s.set_ylabel("z [m]", fontsize=8)
        (self.profile,) = s.plot([], [], "-", color="saddlebrown", lw=1.5)
        self.fill = None
        theta = np.linspace(0, 2 * np.pi, 33)
        self._circle = np.stack([np.cos(theta), np.sin(theta)], -1)
        self.wheel_lines = [s.plot([], [], "-", color="0.2", lw=1.2)[0] for _ in range(3)]
        (self.chassis,) = s.plot([], [], "-", color="k", lw=2.0)
        self.q = s.quiver(
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            angles="xy",
            scale_units="xy",
            scale=1.0,
            color="tab:red",
            width=0.006,
            zorder=6,
        )
        self.side_txt = s.text(0.01, 0.97, "", transform=s.transAxes, fontsize=7, va="top")
        idx = np.arange(6)
        self.slip_bars = self.ax_slip.bar(idx, np.zeros(6), color="tab:orange")
        self.ax_slip.set_ylim(-1.05, 1.05)
        self.ax_slip.axhline(0, color="k", lw=0.6)
        self.ax_slip.set_title("slip", fontsize=9)
        self.sink_bars = self.ax_sink.bar(idx, np.zeros(6), color="tab:brown")
        self.ax_sink.set_title("sinkage [mm]", fontsize=9)
        for ax in (self.ax_slip, self.ax_sink):
            ax.set_xticks(idx)
            ax.set_xticklabels(WHEELS, fontsize=7)
            ax.tick_params(labelsize=7)
        for ax in (self.ax_top, self.ax_side):
            ax.tick_params(labelsize=7)
        self.slip_txt = [self.ax_slip.text(i, 0, "", ha="center", fontsize=6) for i in idx]
        self.sink_txt = [self.ax_sink.text(i, 0, "", ha="center", va="bottom", fontsize=6) for i in idx]
        self.title = fig.suptitle("", fontsize=9)
        self._built = True

    def _set_terrain(self, t):
        key = id(t)
        if key == self._terrain_key:
            return
        self._terrain_key = key
        x0, x1, y0, y1 = t.extent
        h = np.asarray(t.heights)
        step = max(1, int(np.ceil(max(h.shape) / 300)))
        self.im.set_data(h[::step, ::step])
        self.im.set_extent((x0, x1, y0, y1))
        lo, hi = float(h.min()), float(h.max())
        span = max(hi - lo, 1e-3)
        self.im.set_clim(lo - 0.6 * span, hi + 0.6 * span)
        if len(t.soils) > 1:
            self.im_soil.set_data(np.asarray(t.soil_labels)[::step, ::step])
            self.im_soil.set_extent((x0, x1, y0, y1))
            self.im_soil.set_alpha(0.35)
            names = ", ".join(f"{k}: {s.name}" for k, s in enumerate(t.soils))
            self.soil_txt.set_text(f"soil map (overlay) {names}")
        else:
            self.im_soil.set_alpha(0.0)
            self.soil_txt.set_text(f"soil: {t.soils[0].name}")
        self.ax_top.set_xlim(x0, x1)
        self.ax_top.set_ylim(y0, y1)

    # ------------------------------------------------------------------------------------
    def render(self, d: Any):
        """Draw one frame; returns uint8 (H, W, 3) in rgb_array mode, None in human mode."""
        if self.fig is None:  # human mode without a display
            return None
        if not self._built:
            self._build()
        t = d.terrain
        self._set_terrain(t)
        if len(d.soil_names) == 1 and len(t.soils) > 1:
            pass
        elif len(d.soil_names) == 1:
            self.soil_txt.set_text(f"soil: {d.soil_names[0]}")
        tr = d.trajectory
        self.traj.set_data(tr[:, 0], tr[:, 1]) if len(tr) else self.traj.set_data([], [])
        hubs = d.hubs
        order = [0, 2, 4, 5, 3, 1, 0]  # outline FL ML RL RR MR FR FL
        self.body.set_data(hubs[order, 0], hubs[order, 1])
        self.hub_pts.set_offsets(hubs[:, :2])
        self.hub_pts.set_color(["tab:blue" if ld else "0.6" for ld in d.loaded])
        wp = d.waypoints
        self.wps.set_data(wp[:, 0], wp[:, 1])
        cur = wp[min(d.waypoint_index, len(wp) - 1)]
        self.wp_cur.set_data([cur[0]], [cur[1]])
        # --- side profile along the heading through B (left wheels: one per axle) --------
        x, y, yaw = d.pose
        e = np.array([np.cos(yaw), np.sin(yaw)])
        s = np.linspace(-1.5, 1.5, 160)
        s = s * max(1.0, float(np.ptp(hubs[:, 0] * e[0] + hubs[:, 1] * e[1])))
        px, py = x + s * e[0], y + s * e[1]
        x0, x1, y0, y1 = t.extent
        z = t.height(np.clip(px, x0, x1), np.clip(py, y0, y1))
        self.profile.set_data(s, z)
        if self.fill is not None:
            self.fill.remove()
        zb = float(z.min()) - 5.0  # fill well below the view
        self.fill = self.ax_side.fill_between(s, z, zb, color="burlywood", alpha=0.6, lw=0)
        R = d.wheel_radius
        sh = (hubs[:, 0] - x) * e[0] + (hubs[:, 1] - y) * e[1]
        left = [0, 2, 4]
        for line, i in zip(self.wheel_lines, left, strict=True):
            c = np.array([sh[i], hubs[i, 2]]) + R * self._circle
            line.set_data(c[:, 0], c[:, 1])
        self.chassis.set_data(sh[left], hubs[left, 2] + 0.0)
        # contact-force arrows on the left wheels: F = Fn n + Ft t (+ Fl l), projected
        F = np.einsum("wk,wkj->wj", d.forces, d.frames)  # (6, 3) world
        scale = 0.3 / max(d.weight / 6.0, 1e-9)
        cs = (d.contacts[:, 0] - x) * e[0] + (d.contacts[:, 1] - y) * e[1]
        U = (F[:, 0] * e[0] + F[:, 1] * e[1]) * scale
        V = F[:, 2] * scale
        self.q.set_offsets(np.stack([cs[left], d.contacts[left, 2]], -1))
        self.q.set_UVC(U[left], V[left])
        # equal scales: the z span follows the axes' pixel aspect
        self.ax_side.set_xlim(s[0], s[-1])
        bbox = self.ax_side.get_position()
        W, H = self.size
        zspan = (s[-1] - s[0]) * (bbox.height * H) / max(bbox.width * W, 1.0)
        zmid = 0.5 * (float(z.min()) + float(max(z.max(), hubs[:, 2].max() + R)))
        self.ax_side.set_ylim(zmid - 0.5 * zspan, zmid + 0.5 * zspan)
        self.side_txt.set_text("arrows: ground force on the left wheels (0.3 m = M g / 6)")
        # --- read-out ------------------------------------------------------------------
        sink_mm = d.sinkage * 1e3
        for i in range(6):
            self.slip_bars[i].set_height(d.slip[i])
            self.sink_bars[i].set_height(sink_mm[i])
            self.slip_txt[i].set_text(f"{d.slip[i]:.2f}")
            self.slip_txt[i].set_y(d.slip[i] + (0.05 if d.slip[i] >= 0 else -0.12))
            self.sink_txt[i].set_text(f"{sink_mm[i]:.1f}")
            self.sink_txt[i].set_y(sink_mm[i])
        self.ax_sink.set_ylim(0, max(5.0, float(sink_mm.max()) * 1.25))
        self.title.set_text(f"{d.title}   t = {d.time:.1f} s")
        if self._human:
            import matplotlib.pyplot as plt

            self.canvas.draw_idle()
            plt.pause(1e-3)
            return None
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self):
        if self.fig is not None and self._human:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None


def render_frame(data: Any, width: int = 800, height: int = 600) -> np.ndarray:
    """One-off rgb_array frame of ``data`` (a RenderData)."""
    r = RoverRenderer("rgb_array", width, height)
    try:
        return r.render(data)
    finally:
        r.close()
