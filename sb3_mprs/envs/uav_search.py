"""``UAVSearchEnv``: multi-UAV dynamic target search with Bayesian belief maps (PettingZoo ParallelEnv).

Env card
--------

The card names the :class:`~sb3_mprs.envs.SearchConfig` fields, not their values: the defaults are the
config's own (the env page's parameter table is generated from it), so the card cannot drift from them.

=====================  ======================================================================
Agents                 ``uav_0 .. uav_{n_uavs-1}``, all present until the episode ends
Action space           ``Discrete(5)``: straight, left 45, left 90, right 45, right 90, then one
                       cell forward (diagonals too); see :mod:`sb3_mprs.envs.kinematics` for the
                       rule at the map's edge
Observation space      ``Dict({"local": Box, "state": Box})``, float32
``"local"``            what the UAV's actor may act on (``local_obs``).  ``"rich"``: own
                       ``(x, y)`` / (G-1), own heading one-hot (8), own index one-hot (N),
                       step / max_steps, fraction of targets not yet found, a per-action
                       lookahead (for each of the 5 actions: the coverage of the cell it leads
                       to and the coverage mass around that cell weighted by 1/(1+d)^2, as a
                       fraction of all mass), teammates' ``(x, y)`` / (G-1) in index order (if
                       ``share_positions``), and the fused coverage map ``C(g) = sum_j b_j(g)``
                       (G*G, row-major in x).  ``"paper"`` (Hong et al. 2025, Sec. 3.2): own
                       ``(x, y)`` / (G-1), own heading one-hot (8) and every target's belief map
                       (n_targets*G*G), nothing else.  :class:`~sb3_mprs.envs.state.LocalLayout`
                       names the blocks
``"state"``            the critic's input (``critic_state``): the global state (below), alone
                       (``"global"``), followed by the UAV's index one-hot (``"agent_id"``),
                       or by the one-hot and the UAV's own ``"local"`` (``"agent_local"``,
                       the "AS" state of Yu et al. 2022);
                       :class:`~sb3_mprs.envs.state.StateLayout` reads its global part
Global state           ``env.state()`` / ``state_space``: every UAV's ``(x, y)`` / (G-1) and
                       heading one-hot, step / max_steps, each target's found flag, and every
                       target's belief map (n_targets*G*G)
Reward (per UAV)       ``find_reward`` per target this UAV finds this step, plus
                       ``prior_reward_scale * C(q_uav)`` (the coverage of the visited cell,
                       read from the predicted belief, *before* this step's Bayes update);
                       with ``shared_reward`` every UAV gets the team sum
Termination            every target found or escaped
Truncation             ``max_steps`` reached (never reported as termination)
Info at episode end    ``info[agent]["search"]``: ``detection_rate``, ``global_return`` (sum of
                       all UAVs' base rewards), ``episode_length``, ``first_detection_steps``
                       (step of each target's find, -1 if never found), ``false_confirmations``,
                       ``n_found``, ``n_escaped``
Target motion          moves a cell with probability ``target_speed / uav_speed``, to a
                       neighbour of the kernel ``(1 - b)/8 + b * outward`` with the outward bias
                       ``b = outward_bias`` (0: the paper's uniform equation, 1: never towards
                       its start); the belief filter predicts with the same kernel
Sensor                 ``pD(d) = p_max exp(-d / sensor_lambda)``, ``d`` in cells, on the cells
                       with ``pD >= p_min`` (the footprint), false alarms ``p_fa`` in every
                       cell read; a find is confirmed at posterior ``eta_exist``
Calibration            ``outward_bias``, ``eta_exist`` and the footprint, which the paper leaves
                       open, were fitted to its random / Scanline detection and return and its
                       Table 6 episode lengths (``benchmarks/calibrate.py``, the docs' env page);
                       the first, harder world is ``make_config(..., **HARD_WORLD)``
Parameters             the fields of :class:`~sb3_mprs.envs.SearchConfig`; scenarios ``"2v3"``,
                       ``"4v6"``, ``"6v9"``, ``"field"``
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

The rules live in :class:`~sb3_mprs.envs.engine.SearchEngine`; this env is its ``B = 1`` view (or
the view of one copy of a batched engine, as :class:`~sb3_mprs.vec_env.UAVSearchVecEnv`
hands out through ``get_attr`` / ``env_method``).
"""

from __future__ import annotations

import operator
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from sb3_mprs._arrays import readonly
from sb3_mprs._validation import NUMPY_SEED_MAX, check_int
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.engine import SearchEngine
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.observations import spaces

ObsDict = dict[str, dict[str, np.ndarray]]


def check_reset_options(options: Any, owner: str) -> None:
    """``TypeError`` unless ``options`` is ``None`` or a dict.

    The env reads none of its keys, and takes any: PettingZoo's API tests (``parallel_api_test``, ``api_test``)
    call ``reset(seed=0, options={"options": 1})`` and expect it to be taken, so a key is not refused.
    """
    if options is not None and not isinstance(options, dict):
        raise TypeError(f"{owner}: options must be None or a dict, got {options!r} ({type(options).__name__})")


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
        cfg = make_config(config if config is not None else "4v6")
        self._bind(SearchEngine(cfg, 1, track_trajectories=True), 0, render_mode)

    @classmethod
    def view_of(cls, engine: SearchEngine, copy: int, render_mode: str | None = None) -> UAVSearchEnv:
        """The env that reads copy ``copy`` of ``engine`` (reset works; stepping is the engine owner's job
        when the engine holds several copies)."""
        env = cls.__new__(cls)
        env._bind(engine, copy, render_mode)
        return env

    def _bind(self, engine: SearchEngine, copy: int, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.engine = engine
        """The :class:`~sb3_mprs.envs.engine.SearchEngine` this env is a view of."""
        self.copy = copy
        """Which copy of :attr:`engine` this env reads."""
        self.config = cfg = engine.config
        self.possible_agents = [f"uav_{i}" for i in range(cfg.n_uavs)]
        self.local_layout = engine.local_layout
        self.state_layout = engine.state_layout
        obs_space, self.state_space, action_space = spaces(cfg)
        self._observation_spaces = {a: obs_space for a in self.possible_agents}
        self._action_spaces = {a: action_space for a in self.possible_agents}
        self._renderer: Any = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> gymnasium.spaces.Dict:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ the copy's generator and agents
    @property
    def np_random(self) -> np.random.Generator:
        """This copy's generator (the engine's ``rngs[copy]``); ``reset(seed=...)`` replaces it."""
        return self.engine.rngs[self.copy]

    @np_random.setter
    def np_random(self, rng: np.random.Generator) -> None:
        self.engine.rngs[self.copy] = rng

    @property
    def _np_random_seed(self) -> int | None:
        return self.engine.rng_seeds[self.copy]

    @property
    def agents(self) -> list[str]:
        """Every UAV while an episode runs, else ``[]``."""
        return list(self.possible_agents) if self.engine.running[self.copy] else []

    # --------------------------------------------------------- read-only views
    @property
    def beliefs(self) -> np.ndarray:
        """Posterior ``(n_targets, G, G)`` over each target's current cell, indexed ``[j, x, y]``."""
        return readonly(self.engine.beliefs[self.copy])

    @property
    def target_positions(self) -> np.ndarray:
        """True cells ``(n_targets, 2)``; an escaped target keeps the off-map cell it stepped to."""
        return readonly(self.engine.target_positions[self.copy])

    @property
    def target_active(self) -> np.ndarray:
        """``(n_targets,)`` bool: neither found nor escaped."""
        return readonly(self.engine.active[self.copy])

    @property
    def target_found(self) -> np.ndarray:
        """``(n_targets,)`` bool: confirmed found."""
        return readonly(self.engine.found[self.copy])

    @property
    def target_starts(self) -> np.ndarray:
        """Known start cells ``(n_targets, 2)``."""
        return readonly(self.engine.target_starts[self.copy])

    @property
    def uav_positions(self) -> np.ndarray:
        """UAV cells ``(n_uavs, 2)``."""
        return readonly(self.engine.uav_positions[self.copy])

    @property
    def uav_headings(self) -> np.ndarray:
        """UAV headings ``(n_uavs,)`` in ``0..7`` (multiples of 45 deg counter-clockwise from +x)."""
        return readonly(self.engine.uav_headings[self.copy])

    @property
    def coverage(self) -> np.ndarray:
        """Coverage map ``C(g) = sum_j b_j(g)`` over unfound targets, ``(G, G)``."""
        return self.engine.beliefs[self.copy].sum(axis=0)

    @property
    def trajectories(self) -> np.ndarray:
        """UAV cells visited so far, ``(t + 1, n_uavs, 2)``."""
        return self.engine.trajectories(self.copy)

    @property
    def num_steps(self) -> int:
        """Steps taken in the current episode."""
        return int(self.engine.steps[self.copy])

    # -------------------------------------------------------------- PettingZoo
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[ObsDict, dict]:
        """A new episode; ``seed`` (an int, NumPy's included, in ``[0, 2**32 - 1]``) reseeds the world first.

        ``options`` (``None`` or a dict) are not read: the world is the config's (see
        :func:`check_reset_options` for why a key is taken all the same).

        :raises TypeError: ``seed`` is not an int, or ``options`` not ``None`` or a dict
        :raises ValueError: ``seed`` out of range
        """
        seed = check_int("seed", seed, 0, NUMPY_SEED_MAX, allow_none=True)
        check_reset_options(options, f"{type(self).__name__}.reset")
        if seed is not None:
            self.engine.seed([self.copy], [seed])
        self.engine.reset([self.copy])
        if self.render_mode == "human":
            self.render()
        return self._observations(), {a: {} for a in self.possible_agents}

    def step(self, actions: dict[str, int]) -> tuple[ObsDict, dict, dict, dict, dict]:
        if not self.engine.running[self.copy]:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        if self.engine.n_copies != 1:
            raise RuntimeError(
                f"this env is copy {self.copy} of a SearchEngine with {self.engine.n_copies} copies, which its "
                f"owner (e.g. UAVSearchVecEnv) steps together; build a UAVSearchEnv to step one world alone"
            )
        agents = self.possible_agents
        try:
            act = np.array([operator.index(actions[a]) for a in agents], dtype=np.int64)
        except KeyError as err:
            raise KeyError(f"step() needs an action for every agent {agents}; missing {err}") from None
        except TypeError:
            raise ValueError(
                f"actions must be integers in [0, {N_ACTIONS - 1}], got {[actions[a] for a in agents]}"
            ) from None
        if act.min() < 0 or act.max() >= N_ACTIONS:
            raise ValueError(f"actions must be in [0, {N_ACTIONS - 1}], got {act.tolist()}")
        if len(actions) != len(agents):
            raise ValueError(f"step() got actions for unknown agents {sorted(set(actions) - set(agents))}")
        result = self.engine.step(act[None])
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        obs = self._observations()
        reward_d = {a: float(r) for a, r in zip(agents, result.rewards[0], strict=True)}
        term_d = {a: terminated for a in agents}
        trunc_d = {a: truncated for a in agents}
        if terminated or truncated:
            metrics = self.episode_metrics()
            infos: dict[str, dict] = {a: {"search": metrics} for a in agents}
        else:
            infos = {a: {} for a in agents}
        if self.render_mode == "human":
            self.render()
        return obs, reward_d, term_d, trunc_d, infos

    def state(self) -> np.ndarray:
        """The global state: PettingZoo's ``state()``, whatever ``config.critic_state`` is (with ``"global"``
        it is also the ``"state"`` entry of every observation; otherwise that entry begins with it)."""
        return self.engine.states(np.array([self.copy]))[0]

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
        return self.engine.episode_metrics(self.copy)

    # ----------------------------------------------------------------- private
    def _observations(self) -> ObsDict:
        local, state = self.engine.slot_observations(np.array([self.copy]))
        return {agent: {"local": local[i], "state": state[i]} for i, agent in enumerate(self.possible_agents)}


def parallel_env(
    scenario_or_config: str | SearchConfig = "4v6", render_mode: str | None = None, **overrides: Any
) -> UAVSearchEnv:
    """Build a :class:`UAVSearchEnv` from a scenario name or config, with any :class:`SearchConfig` field as override.

    >>> env = parallel_env("2v3", eta_exist=0.5, motion="uniform")
    """
    return UAVSearchEnv(make_config(scenario_or_config, **overrides), render_mode=render_mode)
