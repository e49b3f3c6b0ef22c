"""Drawing the search world: the three layers of Hong et al. (2025), Fig. 8 / Fig. 11.

One frame shows, bottom to top:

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

Entry points::

    frame = render_frame(env)                      # (H, W, 3) uint8; env.render() in "rgb_array" mode
    save_gif(frames, "episode.gif", fps=5)
    save_trajectory_png(env, "trajectory.png")     # the episode so far, higher dpi, direction arrows
    save_episode(env, frames, path_gif="episode.gif", path_png="trajectory.png")  # both, at the env's fps

This module only draws: the episode itself is run and recorded by
:func:`sb3_mprs.rollout.record_episode` (a policy's episode, drawn here) or replayed by
:func:`sb3_mprs.experiments.trajectory.render` (a recorded one).

:func:`render_frame` keeps one :class:`FrameRenderer` per env (a Matplotlib ``Figure`` on the Agg
canvas, redrawn by blitting: the axes, colorbar and legend are drawn once, each frame only redraws
the artists that change).  :class:`HumanRenderer` is what ``render_mode="human"`` uses: a pyplot
window, or nothing at all under a non-interactive backend (a headless machine).  Every file is
written to a temporary file in the target directory and moved into place with :func:`os.replace`,
so a failed save never leaves a partial file.
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.markers import MarkerStyle
from matplotlib.path import Path as MplPath
from matplotlib.transforms import Affine2D

from sb3_mprs._files import atomic_write
from sb3_mprs._validation import check_real
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_HEADINGS

__all__ = [
    "FrameRenderer",
    "HumanRenderer",
    "frame_renderer",
    "render_frame",
    "save_episode",
    "save_frame",
    "save_gif",
    "save_trajectory_png",
]

UAV_COLORS = ("#1f77b4", "#9467bd", "#17becf", "#e377c2", "#8c564b", "#000080", "#7f7f7f", "#bcbd22")
"""One colour per UAV (cycled); chosen away from the heat map's yellows and reds and the targets' green."""
HEAT_CMAP = "YlOrRd"
"""Colour map of the coverage layer."""
HEAT_VMIN = 1e-3
"""Lower end of the coverage layer's log colour scale; cells below it (and empty cells) are white."""
TARGET_COLOR = "#2ca02c"
FIGSIZE = (6.4, 6.0)
"""Frame size in inches; at the default 100 dpi a frame is 640 x 600 pixels."""

# an arrowhead pointing along +x; rotated by 45 deg per heading step
_ARROW_PATH = MplPath(
    [(1.0, 0.0), (-0.7, 0.65), (-0.3, 0.0), (-0.7, -0.65), (1.0, 0.0)],
    [MplPath.MOVETO, MplPath.LINETO, MplPath.LINETO, MplPath.LINETO, MplPath.CLOSEPOLY],
)
_HEADING_MARKERS = tuple(MarkerStyle(_ARROW_PATH, transform=Affine2D().rotate_deg(45.0 * h)) for h in range(N_HEADINGS))
_MAX_LEGEND_UAVS = 8
_NON_INTERACTIVE_FALLBACK = frozenset({"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"})


# ---------------------------------------------------------------------------------------- the scene
class _Scene:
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


# ----------------------------------------------------------------------------------- rgb frames
class FrameRenderer:
    """Draws frames of one env configuration on an Agg canvas, reusing one figure.

    With ``blit=True`` the static parts (axes, ticks, colorbar, legend) are drawn once and cached;
    each frame restores them and redraws only the artists that change.

    :param config: the configuration of the envs this renderer will draw
    :param dpi: pixels per inch (frames are :data:`FIGSIZE` inches)
    :param blit: redraw only the changing artists after the first frame
    :param direction_arrows: draw arrows along the paths flown (for stills)
    """

    def __init__(
        self, config: SearchConfig, *, dpi: float = 100.0, blit: bool = True, direction_arrows: bool = False
    ) -> None:
        check_real("dpi", dpi, 0.0, low_open=True)
        self.config = config
        self.blit = blit
        self.figure = Figure(figsize=FIGSIZE, dpi=dpi, layout="constrained")
        self.canvas = FigureCanvasAgg(self.figure)
        self._scene = _Scene(self.figure, config, animated=blit, direction_arrows=direction_arrows)
        self._background: Any = None

    def render(self, env: Any) -> np.ndarray:
        """Draw the env's current state.

        :param env: a :class:`~sb3_mprs.envs.UAVSearchEnv` with this renderer's configuration
        :return: a new ``(H, W, 3)`` uint8 array
        """
        self._scene.update(env)
        if not self.blit:
            self.canvas.draw()
        elif self._background is None:
            self.canvas.draw()  # lays the figure out and draws everything that is not animated
            self.figure.set_layout_engine("none")  # freeze the layout: the cached background stays valid
            self._background = self.canvas.copy_from_bbox(self.figure.bbox)
            self._draw_dynamic()
        else:
            self.canvas.restore_region(self._background)
            self._draw_dynamic()
        return np.ascontiguousarray(np.asarray(self.canvas.buffer_rgba())[:, :, :3])

    def cell_pixels(self, x: int, y: int) -> tuple[slice, slice]:
        """Rows and columns of a frame covered by cell ``(x, y)`` (valid after the first frame).

        :return: ``(rows, cols)`` slices into the ``(H, W, 3)`` frame, grid lines excluded
        """
        to_px = self._scene.ax.transData
        (c0, r0), (c1, r1) = to_px.transform([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)])
        height = self.figure.bbox.height
        rows = slice(int(np.ceil(height - r1)) + 1, int(np.floor(height - r0)) - 1)
        return rows, slice(int(np.ceil(c0)) + 1, int(np.floor(c1)) - 1)

    def close(self) -> None:
        """Release the figure (the renderer cannot be used afterwards)."""
        self.figure.clear()
        self._background = None

    def _draw_dynamic(self) -> None:
        for artist in self._scene.dynamic:
            self.figure.draw_artist(artist)


_FRAME_RENDERERS: weakref.WeakKeyDictionary[Any, FrameRenderer] = weakref.WeakKeyDictionary()


def frame_renderer(env: Any) -> FrameRenderer:
    """The :class:`FrameRenderer` that :func:`render_frame` uses for ``env`` (made on first use).

    It is kept only as long as the env lives, and rebuilt if the env's configuration changes.
    """
    base = getattr(env, "unwrapped", env)
    renderer = _FRAME_RENDERERS.get(base)
    if renderer is None or renderer.config != base.config:
        renderer = FrameRenderer(base.config)
        _FRAME_RENDERERS[base] = renderer
    return renderer


def render_frame(env: Any) -> np.ndarray:
    """One frame of the env's current state (what ``env.render()`` returns in ``"rgb_array"`` mode).

    :param env: a :class:`~sb3_mprs.envs.UAVSearchEnv` (or a wrapper of one)
    :return: a ``(H, W, 3)`` uint8 array, the same size for every frame of an env (640 x 600 pixels)
    """
    return frame_renderer(env).render(getattr(env, "unwrapped", env))


# ---------------------------------------------------------------------------------------- human
def _interactive_backend() -> bool:
    """Whether pyplot's backend can show a window (False for Agg and the other file backends)."""
    import matplotlib.pyplot as plt

    backend = plt.get_backend().lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry
    except ImportError:  # matplotlib < 3.9
        non_interactive: set[str] = set(_NON_INTERACTIVE_FALLBACK)
    else:
        non_interactive = set(backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE))
    return backend not in non_interactive and "inline" not in backend


class HumanRenderer:
    """A pyplot window that shows the env after every step (``render_mode="human"``).

    Under a non-interactive backend (Agg, as on a headless machine) :meth:`show` does nothing.
    If the user closes the window, later calls to :meth:`show` do nothing either.

    :param fps: frames per second; each :meth:`show` pauses ``1 / fps`` seconds (default: the env's
        ``metadata["render_fps"]``)
    """

    def __init__(self, fps: float | None = None) -> None:
        check_real("fps", fps, 0.0, low_open=True, allow_none=True)
        self.fps = fps
        self._enabled: bool | None = None
        self._figure: Any = None
        self._scene: _Scene | None = None

    def show(self, env: Any) -> None:
        """Draw the env's current state in the window (opened on the first call)."""
        if self._enabled is None:
            self._enabled = _interactive_backend()
        if not self._enabled:
            return
        import matplotlib.pyplot as plt

        base = getattr(env, "unwrapped", env)
        if self._figure is not None and not plt.fignum_exists(self._figure.number):
            self._enabled = False  # the user closed the window
            self._figure = self._scene = None
            return
        if self._scene is None or self._scene.config != base.config:
            if self._figure is not None:
                plt.close(self._figure)
            self._figure = plt.figure(figsize=FIGSIZE, layout="constrained")
            self._scene = _Scene(self._figure, base.config, animated=False)
        self._scene.update(base)
        self._figure.canvas.draw_idle()
        fps = self.fps or float(getattr(base, "metadata", {}).get("render_fps", 5))
        plt.pause(1.0 / fps)

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
        self._figure = self._scene = None


# ---------------------------------------------------------------------------------------- files
def _check_frame(frame: Any, name: str = "frame") -> np.ndarray:
    array = np.asarray(frame)
    if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3:
        raise ValueError(
            f"{name} must be a uint8 array of shape (H, W, 3) as render_frame returns, "
            f"got dtype {array.dtype} and shape {array.shape}"
        )
    return array


def save_frame(frame: np.ndarray, path: str | os.PathLike) -> Path:
    """Save one frame as a PNG.

    :param frame: ``(H, W, 3)`` uint8, e.g. from :func:`render_frame`
    :param path: the file to write (parent directories are created)
    :return: the path written
    """
    from PIL import Image

    image = Image.fromarray(_check_frame(frame))
    return atomic_write(path, lambda tmp: image.save(tmp, format="PNG"))


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 5) -> Path:
    """Save frames as a looping GIF.

    Pillow merges consecutive frames that are identical into one (with their durations added);
    frames of an env always differ, since the step counter in the title changes.

    :param frames: ``(H, W, 3)`` uint8 frames of one size, at least one
    :param path: the file to write (parent directories are created)
    :param fps: frames per second
    :return: the path written
    """
    from PIL import Image

    if len(frames) == 0:
        raise ValueError("save_gif needs at least one frame, got an empty sequence")
    check_real("fps", fps, 0.0, low_open=True)
    arrays = [_check_frame(f, f"frames[{i}]") for i, f in enumerate(frames)]
    shapes = {a.shape for a in arrays}
    if len(shapes) > 1:
        raise ValueError(f"all frames must have the same shape, got {sorted(shapes)}")
    images = [Image.fromarray(a) for a in arrays]
    duration = max(1, round(1000.0 / fps))

    def write(tmp: str) -> None:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0)

    return atomic_write(path, write)


def save_trajectory_png(env: Any, path: str | os.PathLike, dpi: float = 200.0) -> Path:
    """Save one still of the episode so far: every layer, plus arrows along the paths flown.

    :param env: a :class:`~sb3_mprs.envs.UAVSearchEnv` (or a wrapper of one)
    :param path: the PNG to write (parent directories are created)
    :param dpi: resolution (the frame is :data:`FIGSIZE` inches)
    :return: the path written
    """
    base = getattr(env, "unwrapped", env)
    renderer = FrameRenderer(base.config, dpi=dpi, blit=False, direction_arrows=True)
    try:
        frame = renderer.render(base)
    finally:
        renderer.close()
    return save_frame(frame, path)


def save_episode(
    env: Any,
    frames: Sequence[np.ndarray],
    path_gif: str | os.PathLike | None = None,
    path_png: str | os.PathLike | None = None,
    fps: float | None = None,
) -> None:
    """Save an episode's frames as a GIF and/or the env's last step as :func:`save_trajectory_png`'s still.

    :param env: the env the frames are of, at the end of the episode (its ``metadata["render_fps"]``
        and, for the still, its state)
    :param frames: the episode's frames (:func:`render_frame`), needed only with ``path_gif``
    :param path_gif: the GIF to write (``None``: not written)
    :param path_png: the PNG still to write (``None``: not written)
    :param fps: GIF frame rate (default: the env's ``metadata["render_fps"]``, else 5)
    """
    if path_gif is not None:
        save_gif(frames, path_gif, fps=fps or float(env.metadata.get("render_fps", 5)))
    if path_png is not None:
        save_trajectory_png(env, path_png)
