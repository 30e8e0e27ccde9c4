"""The Robotarium's figure: a pyplot figure, as rps 2.1 makes it, so that it is pyplot's current one.

Scripts written with `show_figure=True` draw on it through pyplot (`plt.plot`, `plt.text`,
`plt.savefig`) or through `r._fig` / `r._axes_handle` (PyPI: `r.figure` / `r.axes`); it is updated
every iteration (robot squares with a heading mark). Under `mjformation robotarium` pyplot runs
on the Agg backend: nothing is shown, `plt.savefig(...)` writes the arena.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import ARENA, ROBOT_DIAMETER

ROBOT_COLOUR = "#FFD700"
PADDING = 0.05  # m around the arena


class ArenaFigure:
    """The arena, its boundary, obstacle segments and one square per robot."""

    def __init__(self, pose: np.ndarray, *, boundary: bool = True, obstacles=None, robots: bool = True):
        import matplotlib.pyplot as plt
        from matplotlib.patches import Rectangle, RegularPolygon

        x0, x1, y0, y1 = ARENA
        self.figure, ax = plt.subplots(figsize=((x1 - x0 + 2 * PADDING) * 2.5, (y1 - y0 + 2 * PADDING) * 2.5))
        self.axes = ax
        ax.set_aspect("equal")
        ax.set_xlim(x0 - PADDING, x1 + PADDING)
        ax.set_ylim(y0 - PADDING, y1 + PADDING)
        ax.set_axis_off()
        self.figure.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.99)
        if boundary:
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, linewidth=2, edgecolor="k"))
        for (a, b) in np.asarray(obstacles if obstacles is not None else np.zeros((0, 2, 2))).reshape(-1, 2, 2):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.5", linewidth=4)
        self.robots = []
        self.headings = []
        if robots:
            for p in pose:
                square = RegularPolygon(p[:2], 4, radius=math.sqrt(2) * ROBOT_DIAMETER / 2,
                                        orientation=p[2] + math.pi / 4, facecolor=ROBOT_COLOUR, edgecolor="k")
                ax.add_patch(square)
                (line,) = ax.plot(*self._heading(p), color="k", linewidth=1.5)
                self.robots.append(square)
                self.headings.append(line)

    @staticmethod
    def _heading(p):
        r = ROBOT_DIAMETER / 2
        return [p[0], p[0] + r * math.cos(p[2])], [p[1], p[1] + r * math.sin(p[2])]

    def update(self, pose: np.ndarray) -> None:
        """Move the robot patches to `pose` (N, 3); nothing is rendered until the figure is drawn."""
        for square, line, p in zip(self.robots, self.headings, pose):
            square.xy = (float(p[0]), float(p[1]))
            square.orientation = float(p[2]) + math.pi / 4
            line.set_data(*self._heading(p))
