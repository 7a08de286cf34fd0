"""Matplotlib rendering of the finger, tendon and coil (rgb_array works without a display)."""

from __future__ import annotations

import numpy as np

from .. import system as S
from ..params import KELVIN_OFFSET
from . import task as tk


class FingerRenderer:
    """Draws one env of a (possibly batched) state; the wire is coloured by temperature."""

    def __init__(self, task: tk.Task, human: bool = False, size_px=(480, 360)):
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.human = human
        if human:
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=(size_px[0] / 80, size_px[1] / 80), dpi=80)
        else:
            self.fig = Figure(figsize=(size_px[0] / 80, size_px[1] / 80), dpi=80)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(1, 1, 1)
        self.cmap = matplotlib.colormaps["inferno"]

    def draw(self, state: S.State, book: tk.Book, task: tk.Task, current_A: float, index: int = 0):
        fm = task.model.finger
        theta = S.fg.theta_from_q(state.q[index])
        pts = S.fg.joint_positions(theta, fm) * 1e3  # mm
        T_C = float(state.T_K[index]) - KELVIN_OFFSET
        ex = float(S.fg.tendon_excursion(theta, fm))
        delta_mm = float(S.tendon(ex, float(state.xi[index]), task.model)[1]) * 1e3
        ax = self.ax
        ax.clear()
        ax.set_xlim(-110, 130)
        ax.set_ylim(-60, 120)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        H = task.model.params.finger.H_m * 1e3
        ax.add_patch(_rect(0, -H / 2, fm.joint1_x_m * 1e3, H, "#888888"))   # base link 0
        ax.plot(pts[:, 0], pts[:, 1], "-", color="#3060a0", lw=H * 0.9, solid_capstyle="round", alpha=0.8)
        ax.plot(pts[:, 0], pts[:, 1], "o", color="k", ms=3)
        # tendon from the tip along the finger to the coil mount at the left
        mount_x = -delta_mm * 0.5
        ax.plot([pts[-1, 0], fm.joint1_x_m * 1e3, 0, mount_x], [pts[-1, 1], H * 0.4, H * 0.4, H * 0.4], "-",
                color="#444", lw=1)
        # coil drawn as a zig-zag between the mount and the fixed anchor, coloured by T
        Tmin, Tmax = task.model.params.thermal.T_amb_K - KELVIN_OFFSET, task.T_max_K - KELVIN_OFFSET + 20
        colour = self.cmap(np.clip((T_C - Tmin) / (Tmax - Tmin), 0, 1) * 0.85 + 0.1)
        xs = np.linspace(mount_x, -105, 40)
        ys = H * 0.4 + 3 * np.sign(np.sin(np.linspace(0, 20 * np.pi, 40)))
        ax.plot(xs, ys, "-", color=colour, lw=2)
        phase = tk.PHASE_NAMES[int(book.phase[index])]
        ax.text(-105, 110, f"T = {T_C:6.1f} C   xi = {float(state.xi[index]):.2f}   i = {current_A:.2f} A", fontsize=8, va="top")
        ax.text(-105, 100, f"phase: {phase}   cycle {int(book.cycle[index]) + 1}/{task.config.n_cycles}"
                           f"   t = {int(book.ep_steps[index]) * task.config.dt_s:.2f} s", fontsize=8, va="top")
        ax.text(-105, 90, f"excursion {ex * 1e3:5.1f} mm   coil stretch {delta_mm:5.1f} mm", fontsize=8, va="top")
        self.fig.canvas.draw()
        if self.human:
            import matplotlib.pyplot as plt

            plt.pause(0.001)
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        return buf[..., :3].copy()

    def close(self):
        if self.human:
            import matplotlib.pyplot as plt

            plt.close(self.fig)


def _rect(x, y, w, h, colour):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, color=colour)
