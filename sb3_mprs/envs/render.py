"""Drawing the search world: frames on an Agg canvas, a window, and files.

What a frame shows (the belief heat map, the targets, the UAVs: Hong et al. 2025, Fig. 8 / Fig. 11)
is the :class:`~sb3_mprs.envs.scene.Scene` of :mod:`sb3_mprs.envs.scene`; this module puts it where
it goes.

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
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sb3_mprs._files import atomic_write
from sb3_mprs._validation import check_real
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.scene import FIGSIZE as FIGSIZE  # the old import paths of the scene's constants
from sb3_mprs.envs.scene import HEAT_CMAP as HEAT_CMAP
from sb3_mprs.envs.scene import HEAT_VMIN as HEAT_VMIN
from sb3_mprs.envs.scene import TARGET_COLOR as TARGET_COLOR
from sb3_mprs.envs.scene import UAV_COLORS as UAV_COLORS
from sb3_mprs.envs.scene import Scene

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

_NON_INTERACTIVE_FALLBACK = frozenset({"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"})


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
        self._scene = Scene(self.figure, config, animated=blit, direction_arrows=direction_arrows)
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
        self._scene: Scene | None = None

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
            self._scene = Scene(self._figure, base.config, animated=False)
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
