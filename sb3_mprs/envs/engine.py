"""The search world for ``B`` copies at once: :class:`SearchEngine`.

Every rule of the world lives here once; the views read and drive it:

- :class:`~sb3_mprs.envs.UAVSearchEnv` (PettingZoo ``ParallelEnv``) is the ``B = 1`` view;
- :class:`~sb3_mprs.vec_env.UAVSearchVecEnv` (SB3 ``VecEnv``) steps ``B`` copies, slot
  ``copy * N + agent``.

The engine's belief filter is a :class:`~sb3_mprs.envs.tracker.BeliefTracker` (:mod:`sb3_mprs.envs.tracker`,
also usable alone, for a caller that brings its own sensor readings), and what the views read (the
spaces, the global states, the local observations and each slot's rows) is encoded by a
:class:`~sb3_mprs.envs.observations.SlotEncoder` (:mod:`sb3_mprs.envs.observations`).

**Arrays** (``B`` copies, ``N`` UAVs, ``n_t`` targets, ``G x G`` cells): UAV cells ``(B, N, 2)`` and
headings ``(B, N)``; target starts and cells ``(B, n_t, 2)``, ``active`` / ``found`` / ``escaped``
``(B, n_t)``; beliefs ``(B, n_t, G, G)`` (stored padded, see the tracker); the kernel's per-cell move
probabilities ``(9, B, n_t, (G+2)^2)``; step counts, returns and false confirmations ``(B,)``.

**One step** is the env card's: (1) UAVs turn and move; (2) targets move; (3) beliefs are predicted;
(4) base rewards are read from the prediction; (5) footprint readings and the exact Bayes update;
(6) confirmations.  Every operation runs on all copies at once, in numpy with no loop over copies,
UAVs or cells, except the random draws: copy ``c`` has its own ``np.random.Generator``
(:attr:`SearchEngine.rngs`), called exactly as a lone copy calls it (per step: the move flags of its
active targets, the moving targets' directions, the sensor noise of every reading), so copy ``c`` of a
batch and a ``B = 1`` engine with the same seed run the same episode bit for bit.  The filter's
arithmetic is that of :mod:`sb3_mprs.envs.belief` (the same products, the same sums in the same
order, numpy's pairwise summation where numpy sums a contiguous axis), which the tests pin.

**Compiled path.** With numba installed, steps (2)-(6) and the slot observations run as compiled
kernels (:mod:`sb3_mprs.envs._kernels`) that do the same floating-point operations in the same order,
so results are bit-identical to the numpy path (``accelerate=False`` or ``SB3_MPRS_NUMBA=0`` forces
numpy).  How fast either path steps is on the env page (``benchmarks/env_throughput.py``).

Memory: nearly all of a copy's bytes are the kernel's move probabilities (``9 x n_t x (G+2)^2`` float64)
and the padded beliefs (``n_t x (G+2)^2`` float64); the numpy path adds a scratch array the size of the
move probabilities.  :meth:`SearchEngine.nbytes_per_copy` counts them (the env page gives 4v6's).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from gymnasium.utils import seeding

from sb3_mprs._validation import check_int
from sb3_mprs.envs import belief
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.kinematics import DIRECTIONS, N_ACTIONS, N_HEADINGS, TURN_TABLE, edge_classes
from sb3_mprs.envs.observations import SlotEncoder
from sb3_mprs.envs.observations import spaces as spaces  # the old import path
from sb3_mprs.envs.tracker import BeliefTracker as BeliefTracker  # the old import path

__all__ = ["SearchEngine", "StepResult"]


def _load_kernels(accelerate: bool | None) -> bool:
    """Whether the compiled kernels will run (they need numba)."""
    if accelerate is False or (accelerate is None and os.environ.get("SB3_MPRS_NUMBA", "1") == "0"):
        return False
    try:
        from sb3_mprs.envs import _kernels  # noqa: F401
    except ImportError:
        if accelerate:
            raise ImportError("SearchEngine(accelerate=True) needs numba: pip install numba") from None
        return False
    return True


def _compiled() -> Any:
    from sb3_mprs.envs import _kernels

    return _kernels


_UNIFORM_CUM = np.cumsum(np.full(len(DIRECTIONS), 1.0 / len(DIRECTIONS)))


class StepResult:
    """What :meth:`SearchEngine.step` returns for the ``B`` copies."""

    __slots__ = ("rewards", "terminated", "truncated")

    def __init__(self, rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> None:
        self.rewards = rewards
        """``(B, N)`` float64 per-UAV rewards (the team sum for every UAV with ``shared_reward``)."""
        self.terminated = terminated
        """``(B,)`` bool: every target found or escaped."""
        self.truncated = truncated
        """``(B,)`` bool: ``max_steps`` reached and not terminated."""


class SearchEngine:
    """``B`` copies of the search world, stepped together (see the module docstring).

    :param config: a :class:`~sb3_mprs.envs.SearchConfig` or a scenario name
    :param n_copies: number of copies ``B``
    :param track_trajectories: keep every copy's UAV cells of the current episode (for rendering)
    :param accelerate: run the step and the slot encodings as compiled numba kernels (bit-identical to
        the numpy path); ``None``: when numba is installed and ``SB3_MPRS_NUMBA`` is not ``"0"``
    """

    def __init__(
        self,
        config: SearchConfig | str = "4v6",
        n_copies: int = 1,
        track_trajectories: bool = False,
        accelerate: bool | None = None,
    ) -> None:
        self.config = cfg = make_config(config)
        self.accelerated = _load_kernels(accelerate)
        """Whether :meth:`step` and :meth:`slot_observations` run the compiled kernels."""
        self.n_copies = b = cast(int, check_int("n_copies", n_copies, 1))
        self.track_trajectories = bool(track_trajectories)
        n, nt, g = cfg.n_uavs, cfg.n_targets, cfg.grid_size
        footprint, footprint_pd = belief.sensor_footprint(cfg.sensor_lambda, cfg.p_max, cfg.p_min)
        self._footprint = footprint
        self._reading_pd = np.tile(footprint_pd, n)  # (R,): reading r = uav r // K, footprint cell r % K
        self._reading_owner = np.repeat(np.arange(n), len(footprint))
        self._own_cell_only = len(footprint) == 1
        n_readings = n * len(footprint)
        self._all_valid = np.ones((b, n_readings), dtype=bool)
        self._n_readings = np.full(b, n_readings, dtype=np.int64)
        self._copy_column = np.arange(b)[:, None]
        self._cell_class = edge_classes(g)
        self._turn_table = TURN_TABLE.reshape(9, N_HEADINGS, N_ACTIONS)
        self.rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(b)]
        """One generator per copy."""
        self.rng_seeds: list[int | None] = [None] * b
        """The seed each copy's generator was last made from (``None``: fresh entropy)."""
        self.tracker = BeliefTracker(cfg, b)
        """The worlds' belief filter."""
        self.encoder = SlotEncoder(cfg, self.tracker, self.accelerated)
        """The encodings of :meth:`states`, :meth:`local_observations` and :meth:`slot_observations`."""
        self.local_layout = self.encoder.local_layout
        self.state_layout = self.encoder.state_layout
        self._shift_move = np.array([m for m, _ in self.tracker._shifts], dtype=np.int64)
        self._shift_offset = np.array([off for _, off in self.tracker._shifts], dtype=np.int64)
        self.uav_positions = np.zeros((b, n, 2), dtype=np.int64)
        """``(B, N, 2)`` UAV cells (a new array every step)."""
        self.uav_headings = np.zeros((b, n), dtype=np.int64)
        """``(B, N)`` headings in ``0..7`` (a new array every step)."""
        self.target_positions = np.zeros((b, nt, 2), dtype=np.int64)
        """``(B, n_targets, 2)`` true target cells; an escaped target keeps the off-map cell it stepped to."""
        self.active = np.ones((b, nt), dtype=bool)
        """``(B, n_targets)``: neither found nor escaped."""
        self.escaped = np.zeros((b, nt), dtype=bool)
        """``(B, n_targets)``: stepped off the map."""
        self.first_detection = np.full((b, nt), -1, dtype=np.int64)
        """``(B, n_targets)`` step of each find, -1 if not found."""
        self.steps = np.zeros(b, dtype=np.int64)
        """``(B,)`` steps taken in the current episode."""
        self.global_return = np.zeros(b, dtype=np.float64)
        """``(B,)`` sum of every UAV's base rewards in the current episode."""
        self.false_confirmations = np.zeros(b, dtype=np.int64)
        """``(B,)`` false alarms whose posterior reached ``eta_exist`` in the current episode."""
        self.running = np.zeros(b, dtype=bool)
        """``(B,)`` bool: the copy has been reset and its episode has not ended."""
        self._trail = np.zeros((b, 1 + min(cfg.max_steps, 255), n, 2), dtype=np.int16) if track_trajectories else None

    # ------------------------------------------------------------------ read-only world
    @property
    def beliefs(self) -> np.ndarray:
        """``(B, n_targets, G, G)`` beliefs."""
        return self.tracker.beliefs

    @property
    def found(self) -> np.ndarray:
        """``(B, n_targets)`` confirmed finds."""
        return self.tracker.found

    @property
    def target_starts(self) -> np.ndarray:
        """``(B, n_targets, 2)`` known start cells."""
        return self.tracker.starts

    def trajectories(self, copy: int) -> np.ndarray:
        """UAV cells of copy ``copy`` visited in this episode, ``(t + 1, N, 2)`` int64."""
        if self._trail is None:
            raise RuntimeError("this SearchEngine does not track trajectories (track_trajectories=False)")
        return self._trail[copy, : int(self.steps[copy]) + 1].astype(np.int64)

    def nbytes_per_copy(self, stepped: bool = False) -> int:
        """Bytes of world state one copy holds (arrays with a leading copy axis).

        :param stepped: count what the first :meth:`step` adds too (the numpy path's prediction scratch), so that
            an engine not yet stepped reports what it will hold (:func:`~sb3_mprs.vec_env.memory.estimate_nbytes`)
        """
        arrays = [
            self.uav_positions, self.uav_headings, self.target_positions, self.active, self.escaped,
            self.first_detection, self.steps, self.global_return, self.false_confirmations, self.running,
        ]  # fmt: skip
        if self._trail is not None:
            arrays.append(self._trail)
        scratch = stepped and not self.accelerated  # the compiled kernels predict without the scratch
        return self.tracker.nbytes_per_copy(with_scratch=scratch) + sum(a.nbytes for a in arrays) // self.n_copies

    # ------------------------------------------------------------------ seeding and reset
    def seed(self, copies: Sequence[int], seeds: Sequence[int | None]) -> None:
        """New generators for ``copies``, made as gymnasium makes them (``seeding.np_random``)."""
        for c, s in zip(copies, seeds, strict=True):
            self.rngs[c], self.rng_seeds[c] = seeding.np_random(s)

    def reset(self, copies: np.ndarray | Sequence[int] | None = None) -> np.ndarray:
        """Start a new episode in ``copies`` (default: all), drawing from each copy's generator.

        :return: the reset copies' indices
        """
        idx = np.arange(self.n_copies) if copies is None else np.asarray(copies, dtype=np.int64).reshape(-1)
        cfg = self.config
        g, n, nt = cfg.grid_size, cfg.n_uavs, cfg.n_targets
        starts = np.empty((len(idx), nt, 2), dtype=np.int64)
        for k, c in enumerate(idx.tolist()):  # per-copy draws, in the order of UAVSearchEnv.reset
            rng = self.rngs[c]
            starts[k] = rng.integers(0, g, size=(nt, 2))
            self.uav_positions[c] = rng.integers(0, g, size=(n, 2))
            self.uav_headings[c] = rng.integers(0, N_HEADINGS, size=n)
        self.tracker.reset(starts, idx)
        self.target_positions[idx] = starts
        self.active[idx] = True
        self.escaped[idx] = False
        self.first_detection[idx] = -1
        self.steps[idx] = 0
        self.global_return[idx] = 0.0
        self.false_confirmations[idx] = 0
        self.running[idx] = True
        if self._trail is not None:
            self._trail[idx, 0] = self.uav_positions[idx]
        return idx

    # ------------------------------------------------------------------ stepping
    def step(self, actions: np.ndarray) -> StepResult:
        """One step of every copy.

        :param actions: int ``(B, N)`` in ``0..4`` (not checked here: the views check them)
        :return: rewards, terminations and truncations; finished copies stop :attr:`running`
        """
        cfg = self.config
        tracker = self.tracker
        g, nt = cfg.grid_size, cfg.n_targets
        # (1) UAVs
        pos = self.uav_positions
        cls = self._cell_class[pos[..., 0], pos[..., 1]]
        self.uav_headings = self._turn_table[cls, self.uav_headings, actions]
        self.uav_positions = pos = pos + DIRECTIONS[self.uav_headings]
        # readings: every footprint cell of every UAV (reading r: UAV r // K, footprint cell r % K)
        if self._own_cell_only:  # the UAVs never leave the map: every reading is taken
            valid = self._all_valid
            lin = tracker.cell_index(pos)
            n_valid = self._n_readings
        else:
            cells_xy = (pos[:, :, None, :] + self._footprint[None, None]).reshape(self.n_copies, -1, 2)
            valid = ((cells_xy >= 0) & (cells_xy < g)).all(axis=2)
            lin = tracker.cell_index(np.where(valid[..., None], cells_xy, 0))
            n_valid = valid.sum(axis=1)
        # (2) targets move.  The per-copy draws, the calls of a lone copy in its order: the move flags
        # of the active targets, the moving targets' directions, every sensor reading's noise
        rngs = self.rngs
        moving = np.zeros((self.n_copies, nt), dtype=bool)
        n_active = self.active.sum(axis=1)
        if cfg.move_prob > 0.0 and n_active.any():
            flags = np.empty(int(n_active.sum()))
            start = 0
            for c, m in enumerate(n_active.tolist()):
                if m:
                    rngs[c].random(out=flags[start : start + m])
                    start += m
            moving[self.active] = flags < cfg.move_prob
        n_moving = moving.sum(axis=1)
        directions_u = np.empty(int(n_moving.sum()))
        noise = np.empty((self.n_copies, nt, valid.shape[1]))
        start = 0
        for c, m in enumerate(n_moving.tolist()):
            rng = rngs[c]
            if m:
                rng.random(out=directions_u[start : start + m])
                start += m
            if self._own_cell_only:
                rng.random(out=noise[c])  # (n_t, R): one reading per (target, UAV)
            else:
                noise[c][:, valid[c]] = rng.random((nt, int(n_valid[c])))
        if self.accelerated:
            return self._step_compiled(moving, directions_u, noise, lin, valid, pos)
        if start:
            mc, mj = np.nonzero(moving)
            here = self.target_positions[mc, mj]
            cum = self._cumulative_weights(mc, mj, here)
            direction = np.minimum((directions_u[:, None] > cum).sum(axis=1), len(DIRECTIONS) - 1)
            new = here + DIRECTIONS[direction]
            self.target_positions[mc, mj] = new
            off = ((new < 0) | (new >= g)).any(axis=1)
            if off.any():
                self.active[mc[off], mj[off]] = False
                self.escaped[mc[off], mj[off]] = True
        # (3) predict
        prior = tracker.predict()
        # (4) base reward from the predicted coverage of each UAV's cell, gathered (B, N, n_t) and
        # summed over the contiguous target axis (numpy's pairwise sum, as UAVSearchEnv does)
        at_uav = prior[self._copy_column, :, lin if self._own_cell_only else tracker.cell_index(pos)]
        rewards = cfg.prior_reward_scale * at_uav.sum(axis=2)
        # (5) readings and the Bayes update
        tlin = tracker.cell_index(self.target_positions)  # escaped targets are never compared (not active)
        present = (tlin[:, :, None] == lin[:, None, :]) & self.active[:, :, None]
        if not self._own_cell_only:
            present &= valid[:, None, :]
        z = noise < np.where(present, self._reading_pd, cfg.p_fa)
        if not self._own_cell_only:
            z &= valid[:, None, :]
        post_at = tracker.observe(lin, valid, z, self._reading_pd)
        confirmed = tracker.confirmable(z, post_at)
        true_conf = confirmed & present
        if confirmed.any():
            self.false_confirmations += (confirmed & ~present).sum(axis=(1, 2))
        # (6) confirmations
        self.steps += 1
        hit = true_conf.any(axis=2)
        if hit.any():
            hc, hj = np.nonzero(hit)
            finder = self._reading_owner[np.argmax(true_conf[hc, hj], axis=1)]  # first reading in UAV order
            tracker.mark_found(hc, hj)
            self.active[hc, hj] = False
            self.first_detection[hc, hj] = self.steps[hc]
            np.add.at(rewards, (hc, finder), cfg.find_reward)
        team = rewards.sum(axis=1)
        self.global_return += team
        if cfg.shared_reward:
            rewards = np.repeat(team[:, None], cfg.n_uavs, axis=1)
        terminated = np.logical_not(self.active.any(axis=1))
        truncated = np.logical_and(~terminated, self.steps >= cfg.max_steps)
        self.running = self.running & ~(terminated | truncated)
        if self._trail is not None:
            self._record_trail()
        return StepResult(rewards, terminated, truncated)

    def _step_compiled(
        self,
        moving: np.ndarray,
        directions_u: np.ndarray,
        noise: np.ndarray,
        lin: np.ndarray,
        valid: np.ndarray,
        pos: np.ndarray,
    ) -> StepResult:
        """Steps (2)-(6) in one compiled kernel (the same arithmetic as the numpy code of :meth:`step`)."""
        cfg, tracker = self.config, self.tracker
        b, n = self.n_copies, cfg.n_uavs
        out_maps = np.empty(tracker._maps.shape)
        rewards = np.empty((b, n))
        terminated = np.empty(b, dtype=bool)
        truncated = np.empty(b, dtype=bool)
        _compiled().step_kernel(
            moving,
            directions_u,
            noise,
            lin,
            valid,
            self._reading_pd,
            self._reading_owner,
            tracker.cell_index(pos),
            self.target_positions,
            tracker.starts,
            self.active,
            self.escaped,
            tracker.found,
            self.first_detection,
            _UNIFORM_CUM,
            cfg.outward_bias == 0.0,
            cfg.outward_bias,
            DIRECTIONS,
            tracker._maps,
            tracker._coefficients,
            self._shift_offset,
            self._shift_move,
            cfg.grid_size,
            tracker._side,
            cfg.move_prob,
            cfg.p_fa,
            cfg.eta_exist,
            cfg.prior_reward_scale,
            cfg.find_reward,
            cfg.shared_reward,
            cfg.max_steps,
            self.steps,
            self.global_return,
            self.false_confirmations,
            self.running,
            out_maps,
            rewards,
            terminated,
            truncated,
        )
        tracker._maps = out_maps
        if self._trail is not None:
            self._record_trail()
        return StepResult(rewards, terminated, truncated)

    def _cumulative_weights(self, copies: np.ndarray, targets: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """``(m, 8)`` cumulative direction weights of the kernel at ``cells`` (as ``np.cumsum(motion_weights)``)."""
        bias = self.config.outward_bias
        if bias == 0.0:
            return np.broadcast_to(_UNIFORM_CUM, (len(cells), len(DIRECTIONS)))
        offset = cells - self.tracker.starts[copies, targets]
        d2 = (offset**2).sum(axis=1)
        d2_next = ((offset[:, None, :] + DIRECTIONS[None]) ** 2).sum(axis=2)
        allowed = d2_next >= d2[:, None]
        weights = (1.0 - bias) * (1.0 / len(DIRECTIONS)) + bias * (allowed / allowed.sum(axis=1, keepdims=True))
        return np.cumsum(weights, axis=1)

    def _record_trail(self) -> None:
        trail = self._trail
        assert trail is not None
        need = int(self.steps.max()) + 1
        if need > trail.shape[1]:
            grown = np.zeros(
                (trail.shape[0], min(2 * trail.shape[1], self.config.max_steps + 1), *trail.shape[2:]), trail.dtype
            )
            grown[:, : trail.shape[1]] = trail
            self._trail = trail = grown
        trail[np.arange(self.n_copies), self.steps] = self.uav_positions

    # ------------------------------------------------------------------ encodings and metrics
    def states(self, copies: np.ndarray | None = None) -> np.ndarray:
        """Global states ``(len(copies), state_size)`` float32 (default: every copy)."""
        return self.encoder.states(self.uav_positions, self.uav_headings, self.steps, copies)

    def local_observations(self, copies: np.ndarray | None = None) -> np.ndarray:
        """Local observations ``(len(copies), N, local_size)`` float32 (default: every copy)."""
        return self.encoder.local_observations(self.uav_positions, self.uav_headings, self.steps, copies)

    def slot_observations(self, copies: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Each slot's ``"local"`` and ``"state"`` rows for ``copies`` (default: every copy): row ``k * N + i``
        is UAV ``i`` of ``copies[k]``; float32 ``(len * N, local_size)`` and ``(len * N, critic_size)`` (the
        global state, followed by the slot's agent-specific part of ``config.critic_state``)."""
        return self.encoder.slot_observations(self.uav_positions, self.uav_headings, self.steps, copies)

    def episode_metrics(self, copy: int) -> dict[str, Any]:
        """The ``info["search"]`` metrics of copy ``copy``'s episode so far."""
        found = self.tracker.found[copy]
        n_found = int(found.sum())
        return {
            "detection_rate": n_found / self.config.n_targets,
            "global_return": float(self.global_return[copy]),
            "episode_length": int(self.steps[copy]),
            "first_detection_steps": self.first_detection[copy].tolist(),
            "false_confirmations": int(self.false_confirmations[copy]),
            "n_found": n_found,
            "n_escaped": int(self.escaped[copy].sum()),
        }
