"""Rendering: frames, the heat map (orientation, colours), atomic file writes, human mode, the example."""

from __future__ import annotations

import gc
import importlib.util
import os
import sys
import weakref
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless, whatever the environment says

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib import colormaps  # noqa: E402
from PIL import Image, ImageSequence  # noqa: E402

from sb3_mprs.envs import make_config, parallel_env  # noqa: E402
from sb3_mprs.envs import render as render_lib  # noqa: E402
from sb3_mprs.envs.kinematics import N_ACTIONS, step_uavs  # noqa: E402
from sb3_mprs.envs.render import (  # noqa: E402
    FrameRenderer,
    HumanRenderer,
    frame_renderer,
    render_frame,
    save_episode,
    save_frame,
    save_gif,
    save_trajectory_png,
)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "render_episode.py"
_CMAP_RGB = colormaps[render_lib.HEAT_CMAP](np.linspace(0.0, 1.0, 256))[:, :3] * 255.0


def _random_actions(env: Any, rng: np.random.Generator) -> dict[str, int]:
    return {agent: int(rng.integers(N_ACTIONS)) for agent in env.agents}


def _hotness(frame: np.ndarray, rows: slice, cols: slice) -> float:
    """Median position in the heat colour map (0 = coldest/white, 1 = hottest) of a block's pixels.

    The median ignores the markers and lines that cover a minority of the cell.
    """
    pixels = frame[rows, cols].reshape(-1, 3).astype(float)
    nearest = np.argmin(((pixels[:, None, :] - _CMAP_RGB[None]) ** 2).sum(axis=2), axis=1)
    return float(np.median(nearest)) / 255.0


class _StubEnv:
    """Just the read-only views the renderer reads, with a coverage map set by hand."""

    def __init__(self, coverage: np.ndarray, scenario: str = "2v3") -> None:
        self.config = make_config(scenario)
        n_t, n_u = self.config.n_targets, self.config.n_uavs
        self.coverage = coverage
        far = np.full((n_t, 2), -5)  # off the map: nothing drawn over the heat map
        self.target_starts = self.target_positions = far
        self.target_active = np.zeros(n_t, dtype=bool)
        self.target_found = np.zeros(n_t, dtype=bool)
        self.trajectories = np.full((1, n_u, 2), -5)
        self.uav_headings = np.zeros(n_u, dtype=np.int64)
        self.num_steps = 0
        self.metadata = {"render_fps": 5}

    def episode_metrics(self) -> dict[str, Any]:
        n_t = self.config.n_targets
        return {"n_found": 0, "n_escaped": 0, "first_detection_steps": [-1] * n_t}


# ------------------------------------------------------------------------------------------ frames
@pytest.mark.parametrize("scenario", ["2v3", "4v6", "field"])
def test_frame_shape_and_dtype(scenario: str) -> None:
    env = parallel_env(scenario, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.flags.c_contiguous
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape == (600, 640, 3)
    env.step(_random_actions(env, np.random.default_rng(0)))
    assert env.render().shape == frame.shape


def test_frames_change_between_steps_and_renderer_is_reused() -> None:
    env = parallel_env("4v6", render_mode="rgb_array")
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    frames = [env.render()]
    renderer = frame_renderer(env)
    for _ in range(3):
        env.step(_random_actions(env, rng))
        frames.append(env.render())
    assert frame_renderer(env) is renderer
    for before, after in zip(frames, frames[1:], strict=False):
        assert not np.array_equal(before, after)
    # a frame is a copy, not a view of the canvas buffer
    first = frames[0].copy()
    env.render()
    assert np.array_equal(frames[0], first)


def test_cached_renderer_does_not_keep_the_env_alive() -> None:
    env = parallel_env("2v3", render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    ref = weakref.ref(env)
    gc.collect()  # envs of earlier tests go first
    n_cached = len(render_lib._FRAME_RENDERERS)
    del env
    gc.collect()
    assert ref() is None
    assert len(render_lib._FRAME_RENDERERS) == n_cached - 1


def test_blitted_frame_equals_full_draw() -> None:
    env = parallel_env("4v6", render_mode="rgb_array")
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    render_frame(env)  # the cached renderer draws its background here
    for _ in range(6):
        env.step(_random_actions(env, rng))
    blitted = render_frame(env)
    full = FrameRenderer(env.config, blit=False).render(env)
    assert np.array_equal(blitted, full)


def test_same_seed_same_frames() -> None:
    def frames(seed: int) -> list[np.ndarray]:
        env = parallel_env("2v3", render_mode="rgb_array")
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        out = [env.render()]
        for _ in range(3):
            env.step(_random_actions(env, rng))
            out.append(env.render())
        return out

    assert all(np.array_equal(a, b) for a, b in zip(frames(5), frames(5), strict=True))


# -------------------------------------------------------------------------------------- heat map
def test_heat_map_hotter_where_belief_is_higher() -> None:
    env = parallel_env("4v6", render_mode="rgb_array")
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(4):
        env.step(_random_actions(env, rng))
    frame = env.render()
    renderer = frame_renderer(env)
    cov = env.coverage
    hot = np.unravel_index(np.argmax(cov), cov.shape)
    cold = np.unravel_index(np.argmin(cov), cov.shape)
    assert cov[hot] > 10 * cov[cold] and cov[hot] > 10 * render_lib.HEAT_VMIN
    assert _hotness(frame, *renderer.cell_pixels(*hot)) > _hotness(frame, *renderer.cell_pixels(*cold)) + 0.2
    # at reset all belief sits on the start cells: a start cell is hotter than any empty cell
    env.reset(seed=3)
    frame = env.render()
    start = tuple(env.target_starts[0])
    empty = tuple(np.argwhere(env.coverage == 0.0)[0])
    assert _hotness(frame, *renderer.cell_pixels(*start)) > 0.9
    assert _hotness(frame, *renderer.cell_pixels(*empty)) < 0.1


def test_heat_map_orientation_x_right_y_up() -> None:
    """Belief at cell (G-1, 0) must appear at the lower right of the map, (0, G-1) at the upper left."""
    g = make_config("2v3").grid_size
    for cell, right, low in [((g - 1, 0), True, True), ((0, g - 1), False, False)]:
        coverage = np.zeros((g, g))
        coverage[cell] = 1.0
        env = _StubEnv(coverage)
        frame = render_frame(env)
        renderer = frame_renderer(env)
        map_rows, map_cols = (
            slice(renderer.cell_pixels(0, g - 1)[0].start, renderer.cell_pixels(0, 0)[0].stop),
            slice(renderer.cell_pixels(0, 0)[1].start, renderer.cell_pixels(g - 1, 0)[1].stop),
        )
        block = frame[map_rows, map_cols].astype(int)
        red = (block[:, :, 0] > 100) & (block[:, :, 1] < 40) & (block[:, :, 2] < 60)  # the hottest colour
        rows, cols = np.nonzero(red)
        assert rows.size > 0
        h, w = red.shape
        assert (cols.mean() > w / 2) == right
        assert (rows.mean() > h / 2) == low


# ----------------------------------------------------------------------------------------- files
def _distinct_frames(n: int, shape: tuple[int, int] = (20, 30)) -> list[np.ndarray]:
    return [np.full((*shape, 3), 40 * i, dtype=np.uint8) for i in range(n)]


def test_save_gif_frame_count_and_timing(tmp_path: Path) -> None:
    path = save_gif(_distinct_frames(4), tmp_path / "sub" / "a.gif", fps=4)
    assert path == tmp_path / "sub" / "a.gif"
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.size == (30, 20)
        assert sum(1 for _ in ImageSequence.Iterator(im)) == 4
        assert im.info["duration"] == 250
    assert sorted(os.listdir(path.parent)) == ["a.gif"]  # no temporary file left behind


@pytest.mark.parametrize(
    ("frames", "match"),
    [
        ([], "at least one frame"),
        ([np.zeros((4, 4, 3), dtype=np.float32)], "uint8"),
        ([np.zeros((4, 4), dtype=np.uint8)], "shape"),
        ([np.zeros((4, 4, 3), dtype=np.uint8), np.zeros((5, 4, 3), dtype=np.uint8)], "same shape"),
    ],
)
def test_save_gif_rejects_bad_frames_and_writes_nothing(tmp_path: Path, frames: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        save_gif(frames, tmp_path / "bad.gif")
    assert os.listdir(tmp_path) == []


def test_failed_write_leaves_no_partial_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "episode.gif"
    target.write_bytes(b"previous")

    def broken_save(self: Image.Image, fp: Any, *args: Any, **kwargs: Any) -> None:
        with open(fp, "wb") as f:
            f.write(b"GIF89a half")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        save_gif(_distinct_frames(3), target)
    with pytest.raises(OSError, match="disk full"):
        save_frame(_distinct_frames(1)[0], tmp_path / "frame.png")
    assert target.read_bytes() == b"previous"  # the old file is untouched
    assert sorted(os.listdir(tmp_path)) == ["episode.gif"]


def test_save_trajectory_png(tmp_path: Path) -> None:
    env = parallel_env("2v3")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(_random_actions(env, rng))
    path = save_trajectory_png(env, tmp_path / "deep" / "traj.png", dpi=150)
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size == (960, 900)  # FIGSIZE (6.4 x 6.0 in) at 150 dpi


def test_save_episode_writes_what_is_asked(tmp_path: Path) -> None:
    env = parallel_env("2v3", max_steps=3)
    env.reset(seed=0)
    frames = [render_frame(env)]
    save_episode(env, frames)  # nothing asked, nothing written
    assert list(tmp_path.iterdir()) == []
    save_episode(env, frames, path_gif=tmp_path / "a.gif", fps=10)
    with Image.open(tmp_path / "a.gif") as im:
        assert im.info["duration"] == 100
    save_episode(env, [], path_png=tmp_path / "a.png")  # the still needs no frames
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.png"]


def test_envs_import_nothing_above_them() -> None:
    """``envs/`` is the bottom layer: it imports only itself and sb3_mprs's private helpers (``_files``...)."""
    import ast

    root = Path(render_lib.__file__).parent
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sb3_mprs"):
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("sb3_mprs")]
            else:
                continue
            for name in names:
                assert name.startswith(("sb3_mprs.envs", "sb3_mprs._")), f"{path.name} imports {name}"


# ---------------------------------------------------------------------------------- render modes
def test_render_mode_none_warns_and_returns_none() -> None:
    env = parallel_env("2v3")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_human_mode_under_agg_does_nothing_visible() -> None:
    plt.close("all")
    env = parallel_env("2v3", render_mode="human", max_steps=3)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        assert env.render() is None
        env.step(_random_actions(env, rng))
    assert plt.get_fignums() == []
    env.close()
    env.close()  # twice is fine


def test_human_renderer_with_a_window(monkeypatch: pytest.MonkeyPatch) -> None:
    """The interactive path, with the window and the pause faked (the figure lives on Agg)."""
    plt.close("all")
    pauses: list[float] = []
    monkeypatch.setattr(render_lib, "_interactive_backend", lambda: True)
    monkeypatch.setattr(plt, "pause", pauses.append)
    env = parallel_env("2v3", max_steps=3)
    env.reset(seed=0)
    renderer = HumanRenderer(fps=10)
    renderer.show(env)
    env.step(_random_actions(env, np.random.default_rng(0)))
    renderer.show(env)
    assert len(plt.get_fignums()) == 1
    assert pauses == [0.1, 0.1]
    plt.close("all")  # the user closes the window: later calls do nothing
    renderer.show(env)
    assert plt.get_fignums() == [] and len(pauses) == 2
    renderer.close()
    with pytest.raises(ValueError, match="fps"):
        HumanRenderer(fps=0)


# --------------------------------------------------------------------------------------- example
def _load_example() -> Any:
    """Import ``examples/render_episode.py`` (not a package) as a module, once."""
    name = "render_episode_example"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, EXAMPLE)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up while the class is built
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.mark.parametrize("policy", ["greedy", "random"])
def test_example_main_end_to_end(tmp_path: Path, policy: str, capsys: pytest.CaptureFixture[str]) -> None:
    example = _load_example()
    result = example.main(["--max-steps", "10", "--out-dir", str(tmp_path), "--policy", policy])
    assert 1 <= result["episode_length"] <= 10
    for name in ("frame.png", "episode.gif", "trajectory.png"):
        assert (tmp_path / name).is_file()
    with Image.open(tmp_path / "episode.gif") as im:
        assert sum(1 for _ in ImageSequence.Iterator(im)) == result["episode_length"] + 1
    with Image.open(tmp_path / "frame.png") as im:
        assert im.size == (640, 600)
    out = capsys.readouterr().out
    assert "search/detection_rate" in out and str(tmp_path / "episode.gif") in out


def test_example_greedy_takes_a_best_next_cell() -> None:
    example = _load_example()
    env = parallel_env("4v6")
    env.reset(seed=7)
    policy = example.greedy_policy(0)
    policy.attach_env(env)
    rng = np.random.default_rng(7)
    for _ in range(5):
        joint, _ = policy.predict(None)
        actions = {agent: int(a) for agent, a in zip(env.possible_agents, joint, strict=True)}
        for i, agent in enumerate(env.agents):
            pos = np.repeat(env.uav_positions[i : i + 1], N_ACTIONS, axis=0)
            head = np.repeat(env.uav_headings[i : i + 1], N_ACTIONS)
            cells, _ = step_uavs(pos, head, np.arange(N_ACTIONS), env.config.grid_size)
            values = env.coverage[cells[:, 0], cells[:, 1]]
            assert values[actions[agent]] == pytest.approx(values.max())
        env.step(actions if rng.random() < 0.5 else _random_actions(env, rng))


def test_example_rejects_unknown_policy() -> None:
    example = _load_example()
    with pytest.raises(SystemExit):
        example.parse_args(["--policy", "smart"])
    with pytest.raises(ValueError, match="policy"):
        example.run(example.Args(policy="smart"))
