"""The scene of one frame of the search world: the three layers of Hong et al. (2025), Fig. 8 / Fig. 11.

A :class:`Scene` holds the artists of one frame on a Matplotlib figure and sets them from an env's
read-only views; :mod:`sb3_mprs.envs.render` puts scenes on an Agg canvas, in a window or in files.
Bottom to top:

1. the **belief heat map**: the coverage map ``C(g) = sum_j b_j(g)`` of the targets not yet found,
   ``x`` horizontal, ``y`` vertical, origin lower-left, one square per grid cell, on a fixed
   log colour scale over ``[1e-3, 1]`` (so frames of one episode compare, and the thin spread-out
   belief of a moving target stays visible), white below it;
2. the **targets**: each target's known start cell (small ``x``), the true cell of each active
   target (small hollow circle, hidden from the UAVs), and each found target (a star at the cell
   where it was confirmed, labelled with the step of its find);
3. the **UAVs**: one colour per UAV, the path flown so far (dashed, from a small hollow circle at
   its first cell) and the current cell as an arrowhead pointing along the heading.

A title line gives the step, the targets found, the detection rate and the targets escaped.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.markers import MarkerStyle
from matplotlib.path import Path as MplPath
from matplotlib.transforms import Affine2D

from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_HEADINGS

__all__ = ["Scene"]

UAV_COLORS = ("#1f77b4", "#9467bd", "#17becf", "#e377c2", "#8c564b", "#000080", "#7f7f7f", "#bcbd22")
"""One colour per UAV (cycled); chosen away from the heat map's yellows and reds and the targets' green."""
HEAT_CMAP = "YlOrRd"
"""Colour map of the coverage layer."""
HEAT_VMIN = 1e-3
"""Lower end of the coverage layer's log colour scale; cells below it (and empty cells) are white."""
TARGET_COLOR = "#2ca02c"
"""Colour of the target markers (true cells and finds)."""
FIGSIZE = (6.4, 6.0)
"""Frame size in inches; at the default 100 dpi a frame is 640 x 600 pixels."""

# an arrowhead pointing along +x; rotated by 45 deg per heading step
_ARROW_PATH = MplPath(
    [(1.0, 0.0), (-0.7, 0.65), (-0.3, 0.0), (-0.7, -0.65), (1.0, 0.0)],
    [MplPath.MOVETO, MplPath.LINETO, MplPath.LINETO, MplPath.LINETO, MplPath.CLOSEPOLY],
)
_HEADING_MARKERS = tuple(MarkerStyle(_ARROW_PATH, transform=Affine2D().rotate_deg(45.0 * h)) for h in range(N_HEADINGS))
_MAX_LEGEND_UAVS = 8


# ---------------------------------------------------------------------------------------- the scene
class Scene:
    """The artists of one frame on a given figure, and how to update them from an env.

    :param figure: the figure to draw on (an Agg figure or a pyplot one)
    :param config: the env's configuration (fixes the grid and the number of UAVs and targets)
    :param animated: mark the changing artists animated (left out of ``canvas.draw()``, for blitting)
    :param direction_arrows: also draw arrows along the paths flown (for stills)
    """

    def __init__(self, figure: Figure, config: SearchConfig, *, animated: bool, direction_arrows: bool = False) -> None:
        self.config = config
        self.figure = figure
        self.direction_arrows = direction_arrows
        g, n_uavs, n_targets = config.grid_size, config.n_uavs, config.n_targets
        lim = (-0.5, g - 0.5)
        ax = figure.add_subplot()
        self.ax = ax
        ax.set_xlim(*lim)
        ax.set_ylim(*lim)
        ax.set_aspect("equal")
        edges = np.arange(g + 1) - 0.5
        # one quad per cell (a QuadMesh normalises G*G values; an image would normalise every pixel)
        self.heat = ax.pcolormesh(
            edges,
            edges,
            np.zeros((g, g)),
            norm=LogNorm(vmin=HEAT_VMIN, vmax=1.0),
            cmap=colormaps[HEAT_CMAP].with_extremes(under="white", bad="white"),
            shading="flat",
            zorder=0,
        )
        segments = [[(e, lim[0]), (e, lim[1])] for e in edges] + [[(lim[0], e), (lim[1], e)] for e in edges]
        self.grid = LineCollection(segments, colors="0.55", linewidths=0.4, alpha=0.7, zorder=1)
        ax.add_collection(self.grid)
        ticks = np.arange(0, g, 1 if g <= 16 else max(2, g // 8))
        ax.set_xticks(ticks)
        ax.set_yticks(ticks)
        ax.tick_params(labelsize=8)
        unit = _format_length(config.cell_size_m)
        ax.set_xlabel(f"x  [cell, 1 cell = {unit}]", fontsize=9)
        ax.set_ylabel(f"y  [cell, 1 cell = {unit}]", fontsize=9)
        colorbar = figure.colorbar(self.heat, ax=ax, shrink=0.85, pad=0.02, extend="min")
        colorbar.set_label("coverage C(g): sum of the unfound targets' beliefs", fontsize=9)
        colorbar.ax.tick_params(labelsize=8)

        nan2 = [np.nan]
        self.starts = ax.plot(nan2, nan2, ls="none", marker="x", ms=5, mew=1.2, color="0.15", zorder=3)[0]
        self.true_pos = ax.plot(
            nan2, nan2, ls="none", marker="o", ms=6, mfc="none", mec=TARGET_COLOR, mew=1.5, zorder=4
        )[0]
        self.found = ax.plot(nan2, nan2, ls="none", marker="*", ms=15, mfc=TARGET_COLOR, mec="k", mew=0.8, zorder=5)[0]
        self.found_labels = [
            ax.text(0, 0, "", fontsize=7, fontweight="bold", ha="left", va="bottom", visible=False, zorder=6)
            for _ in range(n_targets)
        ]
        colors = [UAV_COLORS[i % len(UAV_COLORS)] for i in range(n_uavs)]
        self.paths = [ax.plot(nan2, nan2, ls="--", lw=1.5, color=c, zorder=7)[0] for c in colors]
        self.path_starts = [
            ax.plot(nan2, nan2, ls="none", marker="o", ms=4, mfc="white", mec=c, mew=1.2, zorder=8)[0] for c in colors
        ]
        self.uavs = [
            ax.plot(nan2, nan2, ls="none", marker=_HEADING_MARKERS[0], ms=15, color=c, mec="k", mew=0.8, zorder=9)[0]
            for c in colors
        ]
        self.arrows: list[Artist] = []
        # a representative title, so that a layout engine reserves room for it
        self.title = figure.suptitle(_title_text(config, 0, 0, 0), fontsize=10)

        handles = [
            Line2D([], [], ls="--", lw=1.5, color=c, marker=_HEADING_MARKERS[0], ms=9, mec="k", mew=0.6)
            for c in colors[:_MAX_LEGEND_UAVS]
        ]
        labels = [f"uav_{i}" for i in range(min(n_uavs, _MAX_LEGEND_UAVS))]
        if n_uavs > _MAX_LEGEND_UAVS:
            labels[-1] = f"uav_{_MAX_LEGEND_UAVS - 1} .. uav_{n_uavs - 1}"
        handles += [
            Line2D([], [], ls="none", marker="*", ms=11, mfc=TARGET_COLOR, mec="k", mew=0.8),
            Line2D([], [], ls="none", marker="o", ms=6, mfc="none", mec=TARGET_COLOR, mew=1.5),
            Line2D([], [], ls="none", marker="x", ms=5, mew=1.2, color="0.15"),
        ]
        labels += ["found (step of find)", "target, true cell", "target start cell"]
        figure.legend(handles, labels, loc="outside lower center", ncols=min(4, len(labels)), fontsize=8, frameon=False)

        # the spines are static, but the heat map covers their inner half: they are redrawn too
        dynamic: list[Artist] = [
            self.heat,
            self.grid,
            *ax.spines.values(),
            self.starts,
            self.true_pos,
            self.found,
            *self.found_labels,
            *self.paths,
            *self.path_starts,
            *self.uavs,
            self.title,
        ]
        for artist in dynamic:
            artist.set_animated(animated)
        self.dynamic = sorted(dynamic, key=lambda a: a.get_zorder())  # the order a full draw uses

    def update(self, env: Any) -> None:
        """Set every changing artist from the env's read-only views."""
        g = self.config.grid_size
        # QuadMesh rows run along y: C[y, x]
        self.heat.set_array(np.asarray(env.coverage, dtype=float).T)
        starts = np.asarray(env.target_starts)
        self.starts.set_data(starts[:, 0], starts[:, 1])
        positions = np.asarray(env.target_positions)
        active = np.asarray(env.target_active, dtype=bool)
        found = np.asarray(env.target_found, dtype=bool)
        self.true_pos.set_data(positions[active, 0], positions[active, 1])
        self.found.set_data(positions[found, 0], positions[found, 1])
        metrics = env.episode_metrics()
        steps = metrics["first_detection_steps"]
        for j, label in enumerate(self.found_labels):
            label.set_visible(bool(found[j]))
            if found[j]:
                x, y = positions[j]
                # upper right of the star, pulled inside the map at the top and right edges
                label.set_position((min(x + 0.25, g - 1.1), min(y + 0.2, g - 0.95)))
                label.set_text(str(steps[j]))
        trail = np.asarray(env.trajectories)
        headings = np.asarray(env.uav_headings)
        for i, (path, start, uav) in enumerate(zip(self.paths, self.path_starts, self.uavs, strict=True)):
            path.set_data(trail[:, i, 0], trail[:, i, 1])
            start.set_data(trail[:1, i, 0], trail[:1, i, 1])
            uav.set_data(trail[-1:, i, 0], trail[-1:, i, 1])
            uav.set_marker(_HEADING_MARKERS[int(headings[i]) % N_HEADINGS])
        self.title.set_text(_title_text(self.config, int(env.num_steps), metrics["n_found"], metrics["n_escaped"]))
        if self.direction_arrows:
            self._draw_arrows(trail)

    def _draw_arrows(self, trail: np.ndarray) -> None:
        for arrow in self.arrows:
            arrow.remove()
        self.arrows = []
        if len(trail) < 2:
            return
        every = max(1, -(-(len(trail) - 1) // 10))  # at most 10 arrows per path
        for i, path in enumerate(self.paths):
            seg = np.arange(0, len(trail) - 1, every)
            a, b = trail[seg, i].astype(float), trail[seg + 1, i].astype(float)
            mid, delta = (a + b) / 2.0, b - a
            self.arrows.append(
                self.ax.quiver(
                    mid[:, 0],
                    mid[:, 1],
                    delta[:, 0],
                    delta[:, 1],
                    color=path.get_color(),
                    angles="xy",
                    scale_units="xy",
                    scale=3.0,
                    pivot="mid",
                    width=0.004,
                    headwidth=4.0,
                    headlength=4.0,
                    headaxislength=3.5,
                    zorder=7.5,
                )
            )


def _title_text(config: SearchConfig, step: int, n_found: int, n_escaped: int) -> str:
    n = config.n_targets
    text = f"step {step}/{config.max_steps}   found {n_found}/{n}   detection rate {100.0 * n_found / n:.1f}%"
    return text + (f"   escaped {n_escaped}" if n_escaped else "")


def _format_length(metres: float) -> str:
    if metres >= 1000.0:
        return f"{metres / 1000.0:g} km"
    return f"{metres:g} m"
