"""``FusionShapingCallback``: fusion reward shaping and adaptive Dirichlet weights as an SB3 callback.

Where it hooks into SB3's ``OnPolicyAlgorithm.collect_rollouts``:

- ``on_step`` runs right after ``env.step`` and *before* the timeout bootstrap and
  ``rollout_buffer.add``; it adds the shaping term to ``locals["rewards"]`` in place, so the
  buffer stores ``R_base + F``.  The potential of every state is computed once, when the state
  is visited, and cached (dynamic PBRS, Devlin & Kudenko 2012): a state's fused potential is
  never recomputed with newer weights.  ``phi(terminal) = 0`` on true termination; on
  truncation the potential of the ``terminal_observation`` is used (the state is not terminal).
- ``on_rollout_end`` runs after SB3 computed the GAE advantages; it correlates each field's
  potential ``phi_f(s_t)`` with the advantages ``A_t`` of the same buffer entries and updates
  the Dirichlet parameters.  Weights are frozen within a rollout.

It also reports the per-team search metrics (``search/*``) and the fusion state
(``shaping/*``) through SB3's logger.

Its collaborators come in ``__init__``, as SB3's ``EvalCallback(eval_env, ...)`` gets its env:
:meth:`sb3_mprs.MPRSPPO.learn` builds it with the model's shaping config and fusion state (which it
adapts in place), the env's state layout and the potentials cached by the previous ``learn()``.
It knows nothing of :class:`~sb3_mprs.MPRSPPO`; the model reads the potentials back through
:meth:`FusionShapingCallback.potential_cache`.  Of the model it reads SB3's public
``get_vec_normalize_env()`` and, in :meth:`FusionShapingCallback._current_obs` only, SB3's
``_last_obs``; the rollout buffer and the step's values come from ``self.locals``.
"""

from __future__ import annotations

import copy
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback

from sb3_mprs.envs.state import StateLayout
from sb3_mprs.shaping import fusion
from sb3_mprs.shaping.config import ShapingConfig
from sb3_mprs.shaping.fields import Potential, field_kernel, search_potentials, state_potentials

__all__ = ["FusionShapingCallback", "FusionState", "PotentialCache", "state_potentials", "unnormalized"]

SEARCH_METRICS = ("detection_rate", "global_return", "episode_length", "false_confirmations")


@dataclass
class FusionState:
    """Everything the adaptive fusion has learned; saved and loaded with the model.

    :param fields: the names of the fused potentials, in order (``ShapingConfig.names``)
    :param alpha: Dirichlet parameters, one per field
    :param rollouts: rollouts collected so far (warm-up ones included)
    :param updates: rollouts whose correlations moved the weights (not those with every rho <= 0)
    :param last_rho: the raw Pearson correlations of the last update
    """

    fields: tuple[str, ...]
    alpha: np.ndarray
    rollouts: int = 0
    updates: int = 0
    last_rho: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def initial(cls, config: ShapingConfig) -> FusionState:
        """The state before any rollout: ``alpha_init`` for every potential of ``config``."""
        n = len(config.names)
        return cls(fields=config.names, alpha=np.full(n, float(config.alpha_init)), last_rho=np.zeros(n))

    @property
    def weights(self) -> np.ndarray:
        """Dirichlet mean ``alpha / sum(alpha)``."""
        return fusion.dirichlet_mean(self.alpha) if len(self.alpha) else np.zeros(0)

    def warmup_done(self, config: ShapingConfig) -> bool:
        """Whether the warm-up rollouts of ``config`` are all collected (the next rollout is shaped)."""
        return self.rollouts >= config.warmup_rollouts


@dataclass
class PotentialCache:
    """The fused potential of each env copy's current state, carried from one ``learn()`` call to the next.

    Dynamic PBRS computes a state's fused potential once, with the weights in force when the state
    is reached.  ``learn()`` builds a new callback each call, so the potentials of the states a run
    stopped in are kept on the model (:meth:`FusionShapingCallback.potential_cache` at the end of the
    run, handed to the next call's callback as ``cache``).  They
    belong to one observation object, SB3's ``_last_obs`` at the end of the run: after an env reset
    (``reset_num_timesteps=True``, ``set_env``, ``load``) the model's observation is another object
    and the cache does not apply.  Not saved with the model (its observation is not restored).

    :param obs: the observation whose states the potentials are of (compared by identity)
    :param fused: ``(n_copies,)``, the fused potential ``sum_f w_f phi_f(s)`` of each copy's state
        (0 for a state reached during the warm-up)
    """

    obs: dict[str, np.ndarray]
    fused: np.ndarray

    def fused_for(self, obs: dict[str, np.ndarray]) -> np.ndarray | None:
        """The cached potentials if ``obs`` is the very observation they were computed for, else ``None``."""
        return self.fused if obs is self.obs else None


def unnormalized(vec_normalize: Any, key: str, values: np.ndarray) -> np.ndarray:
    """Entry ``key`` of observations as the env made them, from what SB3's ``VecNormalize`` made of them.

    Undone with the wrapper's running statistics, so exact unless a normalised value was clipped at
    ``clip_obs``; ``values`` as they are when there is no ``VecNormalize`` or it leaves ``key`` alone.

    :param vec_normalize: the model's ``get_vec_normalize_env()`` (``None`` without one)
    """
    keys = getattr(vec_normalize, "norm_obs_keys", None) or [key]
    if vec_normalize is None or not vec_normalize.norm_obs or key not in keys:
        return values
    rms = vec_normalize.obs_rms[key]
    return values * np.sqrt(rms.var + vec_normalize.epsilon) + rms.mean


class FusionShapingCallback(BaseCallback):
    """Shapes the rewards of an :class:`~sb3_mprs.MPRSPPO` run and adapts the fusion weights.

    :meth:`sb3_mprs.MPRSPPO.learn` builds it with the model's collaborators and installs it before the
    user's callbacks.  The model must hold ``state`` as its ``fusion_state`` (it saves it with itself).

    :param shaping: the shaping configuration (potentials, warm-up, scale, adaptation)
    :param state: the fusion state to adapt, in place (the model's ``fusion_state``)
    :param gamma: the discount of the shaping term (the model's ``gamma``)
    :param layout: the search world's state layout (``None``: a foreign env, which may fuse only user
        potentials, ``shaping.potentials``)
    :param n_agents: agent slots per env copy (the VecEnv's ``n_agents``; one reward per copy is shaped)
    :param state_size: a foreign env's global-state width at the front of ``obs["state"]`` (the VecEnv's
        ``state_size``; ``None``: all of it); the search world's comes from ``layout``
    :param cache: the potentials of the current states from the previous ``learn()`` call (reused if
        they belong to the model's current observation)
    :param verbose: verbosity
    :raises ValueError: search fields to fuse without a ``layout`` (an env that is not the search world)
    """

    def __init__(
        self,
        shaping: ShapingConfig,
        state: FusionState,
        gamma: float,
        layout: StateLayout | None = None,
        n_agents: int = 1,
        state_size: int | None = None,
        cache: PotentialCache | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if shaping.enabled and shaping.fields and layout is None:
            raise ValueError(
                f"the search fields {list(shaping.fields)} read the search world's global state (an env from "
                f"sb3_mprs.make_vec_env of a scenario or SearchConfig); for another env fuse potentials of your own, "
                f"ShapingConfig(potentials=[Potential(name, fn), ...]), or pass shaping='none'"
            )
        self.shaping = shaping
        self.state = state
        self.gamma = float(gamma)
        self.n_agents = int(n_agents)
        self._layout = layout
        self._state_size = state_size
        self._cache = cache
        self.potentials: tuple[Potential, ...] = ()
        """The fused potentials, in the order of ``shaping.names``: the search fields, then the user's."""
        if shaping.enabled:
            fields = search_potentials(layout, shaping, field_kernel()) if layout is not None else ()
            self.potentials = (*fields, *shaping.potentials)
        self._search_buffer: deque[dict[str, float]] = deque(maxlen=100)
        self._rollout_phi: list[np.ndarray] = []
        self._rollout_shaping: list[np.ndarray] = []
        self._active = False
        self._fused = np.zeros(0)  # Phi(s) of each copy's current state, set in on_training_start
        self._started = False  # on_training_start has set _fused

    # ------------------------------------------------------------------ set-up
    def _init_callback(self) -> None:
        if getattr(self.model, "fusion_state", None) is not self.state:
            raise TypeError(
                f"FusionShapingCallback shapes the rewards of an MPRSPPO model (the fusion state it adapts must be "
                f"the model's fusion_state, saved with the model), got {type(self.model).__name__}"
            )

    def potential_cache(self) -> PotentialCache | None:
        """The fused potentials of the copies' current states (the model's current observation).

        :return: the potentials and the observation they belong to, or ``None`` before
            ``on_training_start`` (they are computed there)
        """
        if not self._started:
            return None
        return PotentialCache(obs=self._current_obs(), fused=np.array(self._fused, copy=True))

    def _current_obs(self) -> dict[str, np.ndarray]:
        """The observation the next env step starts from: SB3's ``_last_obs``, the one private read of the model.

        SB3 has no public accessor for it: ``learn()`` sets ``_last_obs`` by resetting the env (unless
        continuing) and ``collect_rollouts`` replaces it after every step; it is the only source of
        the states whose potentials the next shaping term needs (in ``on_training_start``, where
        ``self.locals`` does not hold it yet) and the key of :meth:`potential_cache`.  Read here only.
        """
        obs = self.model._last_obs
        if not isinstance(obs, dict):
            raise TypeError(
                f"MPRSPPO needs Dict observations with a 'state' entry, the model's current observation is "
                f"{type(obs).__name__}"
            )
        return obs

    def _raw_states(self, obs: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """The global states, one per env copy, of the current observation (or of the step's ``new_obs``).

        Under SB3's ``VecNormalize`` the observations SB3 holds are normalised; the potentials are
        functions of the raw state, which ``VecNormalize.get_original_obs()`` returns (for the current
        observation, which is also the last step's new one).
        """
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            obs = vec_normalize.get_original_obs()  # type: ignore[assignment]
        elif obs is None:
            obs = self._current_obs()
        return obs["state"][:: self.n_agents]  # type: ignore[index]

    def _raw_terminal_states(self, finals: np.ndarray) -> np.ndarray:
        """Terminal observations' states as the env made them (``VecNormalize`` normalises them in ``infos``)."""
        return unnormalized(self.model.get_vec_normalize_env(), "state", finals)

    def _on_training_start(self) -> None:
        # The fused potential of each copy's current state, computed when the state was visited (0
        # during the warm-up); taken from the cache of the last learn() when this run continues it.
        last_obs = self._current_obs()
        cache = self._cache
        cached = cache.fused_for(last_obs) if cache is not None else None
        if cached is not None:
            self._fused = cached
        elif self.shaping.enabled and self.state.warmup_done(self.shaping):
            phi = self._fields_of(self._raw_states())
            self._fused = fusion.fused_potential(phi, self.state.weights)
        else:
            self._fused = np.zeros(len(last_obs["state"]) // self.n_agents)
        self._started = True

    def _on_rollout_start(self) -> None:
        self._active = self.shaping.enabled and self.state.warmup_done(self.shaping)
        weights = self.state.weights.copy() if self._active else np.zeros(len(self.shaping.names))
        self._weights = fusion.check_weights(weights)  # fused in each step as phi @ weights
        self._rollout_phi = []
        self._rollout_shaping = []
        if self._active:  # the field values (weight-free) of the copies' current states
            self._phi = self._fields_of(self._raw_states())

    # --------------------------------------------------------------- each step
    def _fields_of(self, states: np.ndarray) -> np.ndarray:
        """Potentials ``(B, n_potentials)`` of ``B`` states (one per env copy, ``obs["state"]`` rows).

        Every potential gets the same global states: the rows without their agent-specific suffix.
        """
        if self._layout is not None:
            states = self._layout.split(states)[0]
        elif self._state_size is not None:
            states = states[:, : self._state_size]
        return np.stack([potential(states) for potential in self.potentials], axis=1)

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        n = self.n_agents
        for info in infos[::n]:
            if "search" in info:
                self._search_buffer.append({k: float(info["search"][k]) for k in SEARCH_METRICS})
        if not self._active:  # no shaping (preset "none", or the warm-up): rewards untouched
            return True
        new_obs, dones = self.locals["new_obs"], self.locals["dones"]
        phi_next = self._fields_of(self._raw_states(new_obs))  # next states (reset states for finished copies)
        fused_next = phi_next @ self._weights  # fusion.fused_potential, with the weights checked at rollout start
        phi_target = phi_next  # each field's potential of s' in the shaping term
        done = np.flatnonzero(dones[::n])
        if done.size:
            phi_target = phi_next.copy()
            truncated = np.array([infos[c * n].get("TimeLimit.truncated", False) for c in done], dtype=bool)
            phi_target[done[~truncated]] = 0.0  # true termination: phi(terminal) = 0
            if truncated.any():  # truncation: s' is the terminal observation, not a terminal state
                finals = np.stack([infos[c * n]["terminal_observation"]["state"] for c in done[truncated]])
                phi_target[done[truncated]] = self._fields_of(self._raw_terminal_states(finals))
        fused_target = phi_target @ self._weights
        # F = k (gamma Phi(s') - Phi(s)) on fused potentials: Phi(s) is the one cached when s was reached
        term = fusion.shaping_reward(
            self._fused, fused_target, weights=None, gamma=self.gamma, scale=self.shaping.scale
        )
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None and vec_normalize.norm_reward:  # the buffer holds VecNormalize's scaled rewards
            term = term / np.sqrt(vec_normalize.ret_rms.var + vec_normalize.epsilon)
        rewards = self.locals["rewards"]
        rewards += np.repeat(term.astype(rewards.dtype), n)
        self._fused = fused_next
        if self.shaping.correlate == "potential":  # the paper's: phi_f(s_t) against A_t
            self._rollout_phi.append(self._phi)
        else:  # each field's own shaping term gamma phi_f(s') - phi_f(s) against A_t
            self._rollout_phi.append(self.gamma * phi_target - self._phi)
        self._rollout_shaping.append(term)
        self._phi = phi_next
        return True

    # ------------------------------------------------------------- rollout end
    def _on_rollout_end(self) -> None:
        if self._search_buffer:
            for key in SEARCH_METRICS:
                self.logger.record(f"search/{key}", float(np.mean([m[key] for m in self._search_buffer])))
        if self.shaping.enabled:
            self._update_weights()
            shaping = np.asarray(self._rollout_shaping)
            self.logger.record("shaping/reward_mean", float(shaping.mean()) if shaping.size else 0.0)
            self.logger.record("shaping/active", float(self._active))
            self.logger.record("shaping/updates", self.state.updates)
            for name, w, a, r in zip(
                self.shaping.names, self.state.weights, self.state.alpha, self.state.last_rho, strict=True
            ):
                self.logger.record(f"shaping/weight_{name}", float(w))
                self.logger.record(f"shaping/alpha_{name}", float(a))
                if len(self.shaping.names) > 1:  # one field: nothing to fuse, no correlation computed
                    self.logger.record(f"shaping/rho_{name}", float(r))
        self.state.rollouts += 1

    def _update_weights(self) -> None:
        if not (self.shaping.adaptive and self._active and len(self.shaping.names) > 1 and self._rollout_phi):
            return
        buffer: RolloutBuffer = self.locals["rollout_buffer"]  # collect_rollouts' own, its advantages computed
        phi = np.repeat(np.asarray(self._rollout_phi), self.n_agents, axis=1)  # (n_steps, n_envs, F)
        advantages = self._advantages(buffer)
        new_alpha, rho = fusion.fusion_update(
            self.state.alpha, phi.reshape(-1, phi.shape[-1]), advantages.reshape(-1), self.shaping.eta
        )
        if not np.array_equal(new_alpha, self.state.alpha):  # all rho <= 0: Algorithm 1 skips the update
            self.state.updates += 1
        self.state.alpha, self.state.last_rho = new_alpha, rho

    def _advantages(self, buffer: RolloutBuffer) -> np.ndarray:
        if self.shaping.advantage == "shaped":
            return buffer.advantages
        # GAE of the base reward: the buffer's rewards less the shaping term, same values and bootstraps
        base = copy.copy(buffer)
        base.rewards = buffer.rewards - np.repeat(np.asarray(self._rollout_shaping), self.n_agents, axis=1)
        base.advantages = np.zeros_like(buffer.advantages)
        base.compute_returns_and_advantage(last_values=self.locals["values"], dones=self.locals["dones"])
        return base.advantages
