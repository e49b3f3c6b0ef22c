"""``UAVSearchEnv``: multi-UAV dynamic target search with Bayesian belief maps (PettingZoo ParallelEnv).

Env card
--------

=====================  ======================================================================
Agents                 ``uav_0 .. uav_{n_uavs-1}``, all present until the episode ends
Action space           ``Discrete(5)``: straight, left 45, left 90, right 45, right 90, then one
                       cell forward (diagonals too); see :mod:`sb3_mprs.envs.kinematics` for the
                       rule at the map's edge
Observation space      ``Dict({"local": Box, "state": Box})``, float32
``"local"``            what the UAV's actor may act on: own ``(x, y)`` / (G-1), own heading
                       one-hot (8), own index one-hot (N), step / max_steps, fraction of
                       targets not yet found, a per-action lookahead (for each of the 5
                       actions: the coverage of the cell it leads to and the coverage mass
                       around that cell weighted by 1/(1+d)^2, as a fraction of all mass),
                       teammates' ``(x, y)`` / (G-1) in index order (if ``share_positions``), and
                       the fused coverage map ``C(g) = sum_j b_j(g)`` (G*G, row-major in x);
                       :class:`~sb3_mprs.envs.state.LocalLayout` decodes it
``"state"``            the global state for a centralised critic (also ``env.state()``): every
                       UAV's ``(x, y)`` / (G-1) and heading one-hot, step / max_steps, each
                       target's found flag, and every target's belief map (n_targets*G*G)
Reward (per UAV)       ``find_reward`` (50) per target this UAV finds this step, plus
                       ``prior_reward_scale * C(q_uav)`` (20 x coverage of the visited cell,
                       read from the predicted belief, *before* this step's Bayes update);
                       with ``shared_reward`` every UAV gets the team sum
Termination            every target found or escaped
Truncation             ``max_steps`` reached (never reported as termination)
Info at episode end    ``info[agent]["search"]``: ``detection_rate``, ``global_return`` (sum of
                       all UAVs' base rewards), ``episode_length``, ``first_detection_steps``
                       (step of each target's find, -1 if never found), ``false_confirmations``,
                       ``n_found``, ``n_escaped``
Parameters             :class:`~sb3_mprs.envs.SearchConfig`; scenarios ``"2v3"``, ``"4v6"``,
                       ``"6v9"``, ``"field"``
=====================  ======================================================================

**One step.** (1) every UAV turns and moves one cell; (2) every active target moves with
probability ``move_prob`` to a neighbour drawn from its kernel, escaping if that neighbour is
off the map; (3) every unfound target's belief is predicted with the same kernel; (4) the base
rewards are read from the predicted coverage; (5) every UAV observes the cells of its footprint,
one independent reading per (cell, target) (the sensor tells targets apart), and the beliefs get
the exact Bayes update; (6) a true detection (``z = 1`` in the target's own cell) whose posterior
reaches ``eta_exist`` confirms a find: the target is dropped and its map zeroed.  A ``z = 1``
that is a false alarm only updates the beliefs; when its posterior reaches ``eta_exist`` it is
counted as a false confirmation.  Observations are shared (one fused belief, as with a ground
station).
"""

from __future__ import annotations

import operator
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from sb3_mprs.envs import belief
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.kinematics import DIRECTIONS, N_ACTIONS, N_HEADINGS, TURN_TABLE, edge_classes
from sb3_mprs.envs.state import LocalLayout, StateLayout

ObsDict = dict[str, dict[str, np.ndarray]]


class UAVSearchEnv(ParallelEnv):
    """Multi-UAV dynamic target search (see the module docstring for the env card).

    :param config: a :class:`SearchConfig` (or a scenario name)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    """

    metadata: dict[str, Any] = {
        "name": "uav_search_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 5,
        "is_parallelizable": True,
    }

    def __init__(self, config: SearchConfig | str | None = None, render_mode: str | None = None) -> None:
        self.config = make_config(config if config is not None else "4v6")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        cfg = self.config
        self.possible_agents = [f"uav_{i}" for i in range(cfg.n_uavs)]
        self.agents: list[str] = []
        g = cfg.grid_size
        self._footprint, self._footprint_pd = belief.sensor_footprint(cfg.sensor_lambda, cfg.p_max, cfg.p_min)
        self.local_layout = LocalLayout.from_config(cfg)
        n_local = self.local_layout.size
        self.state_layout = StateLayout.from_config(cfg)
        n_state = self.state_layout.size
        high = float(max(1, cfg.n_targets))
        self.state_space = gymnasium.spaces.Box(0.0, high, shape=(n_state,), dtype=np.float32)
        local_space = gymnasium.spaces.Box(0.0, high, shape=(n_local,), dtype=np.float32)
        obs_space = gymnasium.spaces.Dict({"local": local_space, "state": self.state_space})
        self._observation_spaces = {a: obs_space for a in self.possible_agents}
        self._action_spaces = {a: gymnasium.spaces.Discrete(N_ACTIONS) for a in self.possible_agents}
        self._obs_pd = np.tile(self._footprint_pd, cfg.n_uavs)
        self._obs_owner = np.repeat(np.arange(cfg.n_uavs), len(self._footprint))
        self._cell_class = edge_classes(g)
        self._turn_table = TURN_TABLE.reshape(9, N_HEADINGS, N_ACTIONS)
        self.np_random, self._np_random_seed = seeding.np_random(None)
        self._renderer: Any = None
        # a well-formed (empty) world before the first reset
        self._target_start = np.zeros((cfg.n_targets, 2), dtype=np.int64)
        self._target_pos = self._target_start.copy()
        self._uav_pos = np.zeros((cfg.n_uavs, 2), dtype=np.int64)
        self._uav_heading = np.zeros(cfg.n_uavs, dtype=np.int64)
        self._beliefs = np.zeros((cfg.n_targets, g, g))
        self._trail = [self._uav_pos.copy()]
        self._reset_counters()

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> gymnasium.spaces.Dict:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self._action_spaces[agent]

    # --------------------------------------------------------- read-only views
    @property
    def beliefs(self) -> np.ndarray:
        """Posterior ``(n_targets, G, G)`` over each target's current cell, indexed ``[j, x, y]``."""
        return _readonly(self._beliefs)

    @property
    def target_positions(self) -> np.ndarray:
        """True cells ``(n_targets, 2)``; an escaped target keeps the off-map cell it stepped to."""
        return _readonly(self._target_pos)

    @property
    def target_active(self) -> np.ndarray:
        """``(n_targets,)`` bool: neither found nor escaped."""
        return _readonly(self._active)

    @property
    def target_found(self) -> np.ndarray:
        """``(n_targets,)`` bool: confirmed found."""
        return _readonly(self._found)

    @property
    def target_starts(self) -> np.ndarray:
        """Known start cells ``(n_targets, 2)``."""
        return _readonly(self._target_start)

    @property
    def uav_positions(self) -> np.ndarray:
        """UAV cells ``(n_uavs, 2)``."""
        return _readonly(self._uav_pos)

    @property
    def uav_headings(self) -> np.ndarray:
        """UAV headings ``(n_uavs,)`` in ``0..7`` (multiples of 45 deg counter-clockwise from +x)."""
        return _readonly(self._uav_heading)

    @property
    def coverage(self) -> np.ndarray:
        """Coverage map ``C(g) = sum_j b_j(g)`` over unfound targets, ``(G, G)``."""
        return self._beliefs.sum(axis=0)

    @property
    def trajectories(self) -> np.ndarray:
        """UAV cells visited so far, ``(t + 1, n_uavs, 2)``."""
        return np.array(self._trail)

    @property
    def num_steps(self) -> int:
        """Steps taken in the current episode."""
        return self._t

    # -------------------------------------------------------------- PettingZoo
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[ObsDict, dict]:
        if seed is not None:
            self.np_random, self._np_random_seed = seeding.np_random(seed)
        cfg, rng = self.config, self.np_random
        g = cfg.grid_size
        self._reset_counters()
        self._target_start = rng.integers(0, g, size=(cfg.n_targets, 2))
        self._target_pos = self._target_start.copy()
        self._uav_pos = rng.integers(0, g, size=(cfg.n_uavs, 2))
        self._uav_heading = rng.integers(0, N_HEADINGS, size=cfg.n_uavs)
        self._weights = belief.motion_weights(self._target_start, g, cfg.motion)
        self._cum_weights = np.cumsum(self._weights, axis=1)
        self._transition = belief.transition_matrix(self._weights, cfg.move_prob)
        self._beliefs = np.zeros((cfg.n_targets, g, g))
        self._beliefs[np.arange(cfg.n_targets), self._target_start[:, 0], self._target_start[:, 1]] = 1.0
        self._trail = [self._uav_pos.copy()]
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> tuple[ObsDict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        cfg, rng = self.config, self.np_random
        try:
            act = np.array([operator.index(actions[a]) for a in self.agents], dtype=np.int64)
        except KeyError as err:
            raise KeyError(f"step() needs an action for every agent {self.agents}; missing {err}") from None
        except TypeError:
            raise ValueError(
                f"actions must be integers in [0, {N_ACTIONS - 1}], got {[actions[a] for a in self.agents]}"
            ) from None
        if act.min() < 0 or act.max() >= N_ACTIONS:
            raise ValueError(f"actions must be in [0, {N_ACTIONS - 1}], got {act.tolist()}")
        if len(actions) != len(self.agents):
            raise ValueError(f"step() got actions for unknown agents {sorted(set(actions) - set(self.agents))}")
        # (1) UAVs
        # same rule as kinematics.step_uavs, with the cell -> edge-class lookup precomputed
        cls = self._cell_class[self._uav_pos[:, 0], self._uav_pos[:, 1]]
        self._uav_heading = self._turn_table[cls, self._uav_heading, act]
        self._uav_pos = self._uav_pos + DIRECTIONS[self._uav_heading]
        self._trail.append(self._uav_pos.copy())
        # (2) targets
        self._move_targets(rng)
        # (3) predict every unfound target's belief with the simulator's kernel
        prior = belief.predict_sparse(self._beliefs, self._transition)
        # (4) base reward: coverage of the visited cell under the predicted belief
        ux, uy = self._uav_pos[:, 0], self._uav_pos[:, 1]
        rewards = cfg.prior_reward_scale * prior[:, ux, uy].sum(axis=0)
        # (5) observe and update
        posterior, finder = self._observe(prior, rng)
        # (6) confirm finds
        self._t += 1
        for j in np.flatnonzero(finder >= 0):
            self._found[j] = True
            self._active[j] = False
            self._first_detection[j] = self._t
            posterior[j] = 0.0
            rewards[finder[j]] += cfg.find_reward
        self._beliefs = posterior
        self._global_return += float(rewards.sum())
        if cfg.shared_reward:
            rewards = np.full(cfg.n_uavs, rewards.sum())

        terminated = not self._active.any()
        truncated = (not terminated) and self._t >= cfg.max_steps
        obs = self._observations()
        reward_d = {a: float(r) for a, r in zip(self.agents, rewards, strict=True)}
        term_d = {a: terminated for a in self.agents}
        trunc_d = {a: truncated for a in self.agents}
        if terminated or truncated:
            metrics = self.episode_metrics()
            infos: dict[str, dict] = {a: {"search": metrics} for a in self.agents}
            self.agents = []
        else:
            infos = {a: {} for a in self.agents}
        if self.render_mode == "human":
            self.render()
        return obs, reward_d, term_d, trunc_d, infos

    def state(self) -> np.ndarray:
        """The global state (the ``"state"`` entry of every observation)."""
        return self._state_vector()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from sb3_mprs.envs import render as render_lib

        if self.render_mode == "rgb_array":
            return render_lib.render_frame(self)
        if self._renderer is None:
            self._renderer = render_lib.HumanRenderer()
        self._renderer.show(self)
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----------------------------------------------------------------- metrics
    def episode_metrics(self) -> dict[str, Any]:
        """Metrics of the episode so far (the ``info[agent]["search"]`` dict at its end)."""
        n_found = int(self._found.sum())
        return {
            "detection_rate": n_found / self.config.n_targets,
            "global_return": self._global_return,
            "episode_length": self._t,
            "first_detection_steps": self._first_detection.tolist(),
            "false_confirmations": self._false_confirmations,
            "n_found": n_found,
            "n_escaped": int(self._escaped.sum()),
        }

    # ----------------------------------------------------------------- private
    def _reset_counters(self) -> None:
        cfg = self.config
        self._t = 0
        self._global_return = 0.0
        self._false_confirmations = 0
        self._active = np.ones(cfg.n_targets, dtype=bool)
        self._found = np.zeros(cfg.n_targets, dtype=bool)
        self._escaped = np.zeros(cfg.n_targets, dtype=bool)
        self._first_detection = np.full(cfg.n_targets, -1, dtype=np.int64)

    def _move_targets(self, rng: np.random.Generator) -> None:
        cfg = self.config
        act = np.flatnonzero(self._active)
        if act.size == 0 or cfg.move_prob == 0.0:
            return
        moving = act[rng.random(act.size) < cfg.move_prob]
        if moving.size == 0:
            return
        px, py = self._target_pos[moving, 0], self._target_pos[moving, 1]
        cum = self._cum_weights[moving, :, px, py]  # (m, 8)
        u = rng.random((moving.size, 1))
        direction = np.minimum((u > cum).sum(axis=1), 7)
        new = self._target_pos[moving] + DIRECTIONS[direction]
        self._target_pos[moving] = new
        off = (new < 0).any(axis=1) | (new >= cfg.grid_size).any(axis=1)
        self._active[moving[off]] = False
        self._escaped[moving[off]] = True

    def _observe(self, prior: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Sensor readings of every footprint cell for every target, and the Bayes update.

        :return: the posterior and, per target, the index of the UAV that confirmed it (-1: none)
        """
        cfg = self.config
        g = cfg.grid_size
        n_t = cfg.n_targets
        cells = (self._uav_pos[:, None, :] + self._footprint[None]).reshape(-1, 2)  # (n_uav*k, 2)
        pd, owner = self._obs_pd, self._obs_owner
        inside = ((cells >= 0) & (cells < g)).all(axis=1)
        if not inside.all():
            cells, pd, owner = cells[inside], pd[inside], owner[inside]
        lin = cells[:, 0] * g + cells[:, 1]  # flat cell index of each reading
        tlin = self._target_pos[:, 0] * g + self._target_pos[:, 1]
        # present[j, o]: target j (still active) is in the cell of reading o
        present = self._active[:, None] & (tlin[:, None] == lin[None])
        p_z = np.where(present, pd[None], cfg.p_fa)
        z = rng.random(p_z.shape) < p_z
        unfound = ~self._found
        posterior, post_at = belief.observe(prior, lin, z, pd, cfg.p_fa, unfound)
        confirmed = z & (post_at >= cfg.eta_exist) & unfound[:, None]
        true_conf = confirmed & present
        self._false_confirmations += int((confirmed & ~present).sum())
        finder = np.full(n_t, -1, dtype=np.int64)
        hit = true_conf.any(axis=1)
        if hit.any():
            first = np.argmax(true_conf, axis=1)  # first UAV (in index order) with a true detection
            finder[hit] = owner[first[hit]]
        return posterior, finder

    def _state_vector(self) -> np.ndarray:
        return self.state_layout.encode(
            self._uav_pos, self._uav_heading, self._t / self.config.max_steps, self._found, self._beliefs
        )

    def _observations(self) -> ObsDict:
        cfg = self.config
        state = self._state_vector()
        local = self.local_layout.encode(
            self._uav_pos,
            self._uav_heading,
            self._t / cfg.max_steps,
            1.0 - self._found.sum() / cfg.n_targets,
            self._beliefs,
        )
        return {agent: {"local": local[i], "state": state} for i, agent in enumerate(self.possible_agents)}


def _readonly(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.flags.writeable = False
    return view


def parallel_env(
    scenario_or_config: str | SearchConfig = "4v6", render_mode: str | None = None, **overrides: Any
) -> UAVSearchEnv:
    """Build a :class:`UAVSearchEnv` from a scenario name or config, with any :class:`SearchConfig` field as override.

    >>> env = parallel_env("2v3", eta_exist=0.5, motion="uniform")
    """
    return UAVSearchEnv(make_config(scenario_or_config, **overrides), render_mode=render_mode)
