"""Frames of a flight for ``render_mode="rgb_array"`` and ``"human"`` (matplotlib)."""

from __future__ import annotations

import numpy as np

from tfenv.dynamics import S_GAMMA, S_X, S_Y

FRAME_SIZE_IN = (8.0, 3.6)
FRAME_DPI = 80


def _new_figure(human: bool):
    if human:
        import matplotlib.pyplot as plt

        plt.ion()
        return plt.figure(figsize=FRAME_SIZE_IN, dpi=FRAME_DPI)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=FRAME_SIZE_IN, dpi=FRAME_DPI)
    FigureCanvasAgg(figure)
    return figure


def render_frame(env, figure=None, human: bool = False):
    """Draw terrain G, reference F, the flown path and the aircraft; return (RGB array, figure)."""
    if figure is None:
        figure = _new_figure(human)
    figure.clear()
    ax = figure.add_subplot(1, 1, 1)
    terrain = env.terrain
    x = np.linspace(0.0, terrain.length_ft, 600)
    ground = terrain.ground(x)
    floor = min(float(ground.min()), 0.0) - 100.0
    ax.fill_between(x / 1000, floor, ground, color="#b08d57", alpha=0.8, label="ground G")
    ax.plot(x / 1000, terrain.reference(x), "k--", lw=1, label="reference F")
    if env._history:
        path = np.asarray(env._history)
        ax.plot(path[:, 0] / 1000, path[:, 1], color="#1f5fbf", lw=1.6, label="flown")
    xs, ys, gamma = float(env._s[S_X]), float(env._s[S_Y]), float(env._s[S_GAMMA])
    ax.plot([xs / 1000], [ys], marker=(3, 0, np.degrees(gamma) - 90), ms=12, color="#c0392b")
    ax.set_xlim(0, terrain.length_ft / 1000)
    top = max(float(terrain.reference(x).max()), float(np.max(env._history, axis=0)[1])
              if env._history else 0.0)
    ax.set_ylim(floor, top + 400)
    ax.set_xlabel("downrange x [kft]")
    ax.set_ylabel("altitude [ft]")
    mach = env._s[3] / env.aircraft.speed_of_sound_fps
    ax.set_title(f"{env.scenario.name}  t = {env._s[0]:.1f} s  M = {mach:.2f}")
    ax.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    figure.canvas.draw()
    frame = np.asarray(figure.canvas.buffer_rgba())[:, :, :3].copy()
    if human:
        import matplotlib.pyplot as plt

        plt.pause(1.0 / env.metadata["render_fps"])
    return frame, figure
