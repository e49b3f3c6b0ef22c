"""The batched backend (:class:`UAVSearchVecEnv`) against the SuperSuit backend, step for step.

For the same per-copy seeds both backends must produce identical observations, rewards, dones,
infos and terminal observations over whole episodes (auto-resets included) with random actions, for
every scenario and a custom world, with one copy and several, with the observation options
(``critic_state``, ``local_obs``) on; and the shaping potentials computed from either backend's
states must be identical, and identical with the agent-specific critic states on and off.  The SB3
conventions both share are tested in ``tests/test_vec_env.py``, over both backends.
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnv

from sb3_mprs import ShapingConfig
from sb3_mprs.batched_vec_env import UAVSearchVecEnv
from sb3_mprs.envs import SCENARIOS, SearchConfig, UAVSearchEnv
from sb3_mprs.envs.state import StateLayout
from sb3_mprs.shaping.potentials import compute_potentials
from sb3_mprs.vec_env import PettingZooVecEnv, make_vec_env

# an odd grid, the uniform kernel, a 3x3 footprint clipped at the edges and overlapping between
# UAVs (cells read twice), targets that are found and escape within a few dozen steps
CUSTOM = SearchConfig(
    grid_size=7, n_uavs=3, n_targets=4, outward_bias=0.0, sensor_lambda=1.0, eta_exist=0.2, max_steps=30
)
# (world, steps): short time limits where the scenario's episodes would otherwise run long, so every
# run holds several whole episodes per copy, ended by termination and by truncation
WORLDS = [
    pytest.param(SCENARIOS["2v3"].replace(max_steps=40), 100, id="2v3"),
    pytest.param(SCENARIOS["4v6"].replace(max_steps=40), 100, id="4v6"),
    pytest.param(SCENARIOS["6v9"].replace(max_steps=40), 90, id="6v9"),
    pytest.param(SCENARIOS["field"].replace(max_steps=30), 120, id="field"),
    pytest.param(CUSTOM, 100, id="custom"),
    # the observation options: agent-specific critic states and the paper's local observation
    pytest.param(SCENARIOS["2v3"].replace(max_steps=40, critic_state="agent_id"), 100, id="2v3-agent_id"),
    pytest.param(CUSTOM.replace(critic_state="agent_local", local_obs="paper"), 100, id="custom-agent_local-paper"),
]


def _assert_same(a: object, b: object, where: str) -> None:
    """Deep equality of observations / infos, numpy arrays compared exactly (dtype included)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, (where, a.dtype, b.dtype, a.shape, b.shape)
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (where, sorted(a), sorted(b))  # type: ignore[arg-type]
        for key in a:
            if key == "episode":  # "t" is wall-clock time since construction
                assert {k: v for k, v in a[key].items() if k != "t"} == {
                    k: v
                    for k, v in b[key].items()
                    if k != "t"  # type: ignore[index]
                }, where
                assert set(a[key]) == set(b[key]) == {"r", "l", "t"}, where  # type: ignore[index]
            else:
                _assert_same(a[key], b[key], f"{where}[{key!r}]")  # type: ignore[index]
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{k}]")
    else:
        assert type(a) is type(b) and a == b, (where, a, b)


def _potentials(states: np.ndarray, layout: StateLayout, n_agents: int) -> np.ndarray:
    shaping = ShapingConfig()
    decoded = layout.decode(states[::n_agents])
    return compute_potentials(
        decoded.uav_positions,
        decoded.beliefs,
        c0=shaping.c0,
        steepness=shaping.steepness,
        centre=shaping.centre,
        support_threshold=shaping.support_threshold,
    )


@pytest.mark.parametrize("n_envs", [1, 3])
@pytest.mark.parametrize(("config", "n_steps"), WORLDS)
def test_batched_and_supersuit_backends_are_identical(config: SearchConfig, n_steps: int, n_envs: int) -> None:
    batched = make_vec_env(config, n_envs=n_envs, seed=100, backend="batched")
    supersuit = make_vec_env(config, n_envs=n_envs, seed=100, backend="supersuit")
    assert isinstance(batched, UAVSearchVecEnv) and isinstance(supersuit, PettingZooVecEnv)
    assert batched.observation_space == supersuit.observation_space
    assert batched.action_space == supersuit.action_space
    assert (batched.num_envs, batched.n_agents, batched.n_copies) == (
        supersuit.num_envs,
        supersuit.n_agents,
        supersuit.n_copies,
    )
    layout = StateLayout.from_config(config)
    obs_b, obs_s = batched.reset(), supersuit.reset()
    _assert_same(obs_b, obs_s, "reset")
    _assert_same(batched.reset_infos, supersuit.reset_infos, "reset_infos")
    rng = np.random.default_rng(n_envs)
    ends = {"terminated": 0, "truncated": 0}
    for t in range(n_steps):
        actions = rng.integers(0, 5, size=batched.num_envs)
        out_b, out_s = batched.step(actions), supersuit.step(actions)
        for name, x, y in zip(("obs", "rewards", "dones", "infos"), out_b, out_s, strict=True):
            _assert_same(x, y, f"step {t} {name}")
        np.testing.assert_array_equal(
            _potentials(out_b[0]["state"], layout, batched.n_agents),
            _potentials(out_s[0]["state"], layout, supersuit.n_agents),
        )
        for info in out_b[3][:: batched.n_agents]:
            if "episode" in info:
                ends["truncated" if info["TimeLimit.truncated"] else "terminated"] += 1
    # whole episodes, ended both ways, were compared
    assert ends["truncated"] + ends["terminated"] >= 2 * n_envs
    batched.close()
    supersuit.close()


@pytest.mark.parametrize("backend", ["batched", "supersuit"])
def test_critic_state_options_keep_the_global_state_and_the_potentials(backend: str) -> None:
    """Same seeds, same actions: every option's ``obs["state"]`` begins with the plain global state (so the
    shaping potentials are the same), its suffix is the slot's one-hot (and ``"local"``), and ``"local"`` and
    the rewards do not change."""
    config = SCENARIOS["2v3"].replace(max_steps=15)
    venvs = {
        option: make_vec_env(config, n_envs=2, seed=7, backend=backend, critic_state=option)
        for option in ("global", "agent_id", "agent_local")
    }
    layout = StateLayout.from_config(config)
    n, local_size = config.n_uavs, venvs["global"].observation_space["local"].shape[0]
    assert {k: v.observation_space["state"].shape for k, v in venvs.items()} == {
        "global": (layout.size,),
        "agent_id": (layout.size + n,),
        "agent_local": (layout.size + n + local_size,),
    }
    outs = {k: (v.reset(), None, None, v.reset_infos) for k, v in venvs.items()}
    rng = np.random.default_rng(0)
    ends = 0
    for t in range(40):
        if t:
            actions = rng.integers(0, 5, size=2 * n)
            outs = {k: v.step(actions) for k, v in venvs.items()}
        plain_obs = outs["global"][0]
        for option, (obs, rewards, dones, infos) in outs.items():
            where = f"{option} step {t}"
            np.testing.assert_array_equal(obs["local"], plain_obs["local"], err_msg=where)
            np.testing.assert_array_equal(obs["state"][:, : layout.size], plain_obs["state"], err_msg=where)
            own_layout = StateLayout.from_config(venvs[option].config)  # the callback's: it reads env.config
            np.testing.assert_array_equal(
                _potentials(obs["state"], own_layout, n), _potentials(plain_obs["state"], layout, n), err_msg=where
            )
            suffix = obs["state"][:, layout.size :]
            if option != "global":
                np.testing.assert_array_equal(suffix[:, :n], np.tile(np.eye(n, dtype=np.float32), (2, 1)))
            if option == "agent_local":
                np.testing.assert_array_equal(suffix[:, n:], obs["local"], err_msg=where)
            if t:
                np.testing.assert_array_equal(rewards, outs["global"][1], err_msg=where)
                np.testing.assert_array_equal(dones, outs["global"][2], err_msg=where)
                for info, plain in zip(infos, outs["global"][3], strict=True):
                    if "terminal_observation" in info:  # the final observation has the same layout
                        final, plain_final = info["terminal_observation"], plain["terminal_observation"]
                        np.testing.assert_array_equal(final["state"][: layout.size], plain_final["state"])
                        assert final["state"].shape == obs["state"].shape[1:]
                        ends += option == "global"
    assert ends >= 2 * n  # episodes ended (and were compared) in both copies
    for venv in venvs.values():
        venv.close()


def test_worlds_end_both_ways_across_the_table() -> None:
    """Over the equivalence runs' worlds, both episode ends happen (so both info paths are compared)."""
    seen = set()
    for param in WORLDS:
        config, n_steps = param.values
        venv = UAVSearchVecEnv(config, n_envs=3, seed=100)
        venv.reset()
        rng = np.random.default_rng(3)
        for _ in range(n_steps):
            *_, infos = venv.step(rng.integers(0, 5, size=venv.num_envs))
            seen.update(info["TimeLimit.truncated"] for info in infos if "episode" in info)
        venv.close()
    assert seen == {True, False}


def test_copies_are_views_of_one_engine() -> None:
    venv = make_vec_env("2v3", n_envs=3, seed=4, max_steps=9)
    assert isinstance(venv, UAVSearchVecEnv) and isinstance(venv, VecEnv)
    obs = venv.reset()
    copies = venv.env_copies
    assert all(isinstance(env, UAVSearchEnv) and env.engine is venv.engine for env in copies)
    for c, env in enumerate(copies):
        np.testing.assert_array_equal(env.state(), obs["state"][2 * c][: env.state().size])  # the global part
        assert env.agents == env.possible_agents and env.num_steps == 0
    venv.step(np.zeros(6, dtype=np.int64))
    assert venv.get_attr("num_steps") == [1] * 6
    with pytest.raises(RuntimeError, match="steps together"):
        copies[0].step({"uav_0": 0, "uav_1": 0})
    venv.close()


def test_default_backend_is_batched_and_validates() -> None:
    assert isinstance(make_vec_env("2v3", n_envs=1), UAVSearchVecEnv)
    with pytest.raises(ValueError, match="backend"):
        make_vec_env("2v3", backend="gym")
    with pytest.raises(ValueError, match="num_cpus must be 1 for backend='batched'"):
        make_vec_env("2v3", n_envs=2, num_cpus=2)
    with pytest.raises(ValueError, match="render_mode"):
        UAVSearchVecEnv("2v3", render_mode="ascii")
    venv = UAVSearchVecEnv("2v3", n_envs=2, seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros(4, dtype=np.int64))
    venv.reset()
    for bad in (np.full(4, 5), np.full(4, -1), np.zeros(3, dtype=np.int64), np.zeros(4) + 0.5):
        with pytest.raises(ValueError, match="action"):
            venv.step(bad)
    venv.close()


def test_get_images_renders_each_copy() -> None:
    venv = UAVSearchVecEnv("field", n_envs=2, seed=0, render_mode="rgb_array")
    venv.reset()
    for _ in range(3):
        venv.step(np.zeros(2, dtype=np.int64))
    frames = venv.get_images()
    reference = make_vec_env("field", n_envs=2, seed=0, render_mode="rgb_array", backend="supersuit")
    reference.reset()
    for _ in range(3):
        reference.step(np.zeros(2, dtype=np.int64))
    expected = reference.get_images()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].ndim == 3
    for frame, other in zip(frames, expected, strict=True):
        np.testing.assert_array_equal(frame, other)  # the same world drawn the same way
    assert venv.get_attr("trajectories", indices=[0])[0].shape == (4, 1, 2)
    venv.close()
    reference.close()
    plain = UAVSearchVecEnv("field", n_envs=2)
    with pytest.warns(UserWarning, match="render_mode"):
        assert plain.get_images() == [None, None]


def test_memory_per_copy() -> None:
    """What one 4v6 copy holds (the documented figure): about 140 KiB, mostly the kernel's move probabilities."""
    venv = UAVSearchVecEnv("4v6", n_envs=8, seed=0)
    venv.reset()
    venv.step(np.zeros(32, dtype=np.int64))
    per_copy = venv.engine.nbytes_per_copy()
    kernel = 9 * 6 * 17 * 17 * 8  # move probabilities on the padded 17 x 17 grid, float64
    scratch = kernel if not venv.engine.accelerated else 0  # the numpy path's prediction scratch
    assert kernel < per_copy - scratch < kernel + 20_000
    venv.close()
