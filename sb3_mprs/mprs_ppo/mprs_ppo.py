"""MPRSPPO: MAPPO with multi-potential-field fusion reward shaping, as an SB3 ``PPO``."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_mprs._validation import check_bool
from sb3_mprs.envs.config import SCENARIOS
from sb3_mprs.policies import CentralisedCriticPolicy, PopArtValueHead
from sb3_mprs.shaping.callback import FusionShapingCallback, FusionState, PotentialCache
from sb3_mprs.shaping.config import ShapingConfig, resolve_preset
from sb3_mprs.shaping.potentials import FIELDS

SelfMPRSPPO = TypeVar("SelfMPRSPPO", bound="MPRSPPO")


class MPRSPPO(PPO):
    """Multi-Potential-Field Fusion Reward Shaping MAPPO (MPRS-MAPPO).

    Paper: Hong, Wang, Wang, Xue, Gao, "Multi-UAV Dynamic Target Search Based on
    Multi-Potential-Field Fusion Reward Shaping MAPPO", Drones 2025, 9(11), 770.

    SB3's PPO with parameter sharing (one policy over every UAV slot of
    :func:`~sb3_mprs.make_vec_env`), a centralised critic (``"MlpPolicy"`` is
    :class:`~sb3_mprs.policies.CentralisedCriticPolicy`: actor on ``obs["local"]``, critic on
    ``obs["state"]``) and fusion reward shaping with adaptive Dirichlet weights, done by
    :class:`~sb3_mprs.shaping.callback.FusionShapingCallback`, which ``learn()`` installs beside
    the user's callbacks.  Every ablation of the paper's Table 4 is a ``shaping`` preset of this
    one class; ``"none"`` is MAPPO and ``"ippo"`` is IPPO (critic on ``obs["local"]``).

    :param policy: ``"MlpPolicy"`` (centralised critic) or a policy class
    :param env: a VecEnv from :func:`~sb3_mprs.make_vec_env`, or a scenario name (``"4v6"``...),
        which builds one with 8 copies
    :param shaping: a preset (``"mprs"``, ``"no_warmup"``, ``"fixed"``, ``"edge"``, ``"pmax"``,
        ``"pcov"``, ``"none"``, ``"ippo"``) or a :class:`~sb3_mprs.ShapingConfig`
    :param centralised_critic: critic on ``"state"`` (True, MAPPO) or on ``"local"`` (False,
        IPPO); default: the preset's (True for a ``ShapingConfig``)
    :param learning_rate: see SB3 PPO
    :param n_steps: steps per slot per rollout (a rollout holds ``n_steps * n_envs`` agent-steps)
    :param batch_size: minibatch size
    :param n_epochs: epochs per rollout
    :param ent_coef: entropy coefficient
    :param value_norm: normalise the critic's targets by running return statistics (PopArt, as the
        reference MAPPO's value normalisation); sets the policy's ``value_normalization``
    :param kwargs: any other argument of SB3's ``PPO`` (``gamma``, ``gae_lambda``,
        ``clip_range``, ``normalize_advantage``, ``seed``, ``tensorboard_log``, ``verbose``...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": CentralisedCriticPolicy,
        "MultiInputPolicy": CentralisedCriticPolicy,
        "CentralisedCriticPolicy": CentralisedCriticPolicy,
    }

    def __init__(
        self,
        policy: str | type[CentralisedCriticPolicy],
        env: GymEnv | str | None,
        shaping: str | ShapingConfig | None = "mprs",
        centralised_critic: bool | None = None,
        learning_rate: float = 5e-4,
        n_steps: int = 128,
        batch_size: int = 512,
        n_epochs: int = 5,
        ent_coef: float = 0.01,
        value_norm: bool = False,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        self.shaping, preset_critic = resolve_preset(shaping)
        if centralised_critic is None:
            centralised_critic = True if preset_critic is None else preset_critic
        self.centralised_critic = check_bool("centralised_critic", centralised_critic)
        value_norm = check_bool("value_norm", value_norm)
        if isinstance(env, str) and env in SCENARIOS:
            from sb3_mprs.vec_env import make_vec_env

            env = make_vec_env(env, n_envs=8, seed=kwargs.get("seed"))
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        policy_class = self.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
        if isinstance(policy_class, type) and issubclass(policy_class, CentralisedCriticPolicy):
            policy_kwargs.setdefault("critic_key", "state" if centralised_critic else "local")
            policy_kwargs.setdefault("value_normalization", value_norm)
        elif value_norm:
            raise ValueError("value_norm=True needs a CentralisedCriticPolicy (the 'MlpPolicy' of MPRSPPO)")
        self.fusion_state = FusionState.initial(self.shaping)
        self._shaping_cache: PotentialCache | None = None  # the callback's potentials of the current states
        self._shaping_callback: FusionShapingCallback | None = None  # the one shaping the running learn()
        super().__init__(
            # pass the class: SB3 rejects the *name* "MlpPolicy" with a Dict observation space
            policy_class,  # type: ignore[arg-type]
            env,  # type: ignore[arg-type]
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            ent_coef=ent_coef,
            policy_kwargs=policy_kwargs,
            _init_setup_model=_init_setup_model,
            **kwargs,
        )
        # (on load, SB3 builds the model with the default preset before restoring the saved one)
        needs_config = _init_setup_model and self.env is not None and self.shaping.enabled
        if needs_config and getattr(self.env, "config", None) is None:
            raise ValueError(
                "MPRSPPO with shaping needs the env from sb3_mprs.make_vec_env (it decodes the global "
                "state with env.config); pass shaping='none' for other envs"
            )

    def train(self) -> None:
        """SB3's PPO update; with value normalisation, on normalised value targets.

        The rollout's returns update the PopArt statistics (outputs preserved), the buffer's returns
        and old values are re-expressed in normalised units, and the head returns normalised values
        for the duration of SB3's update, so the value loss (and its share of the clipped gradient
        norm) does not grow with the return's scale.
        """
        head = getattr(self.policy, "value_net", None)
        if not isinstance(head, PopArtValueHead):
            super().train()
            return
        buffer = self.rollout_buffer
        head.update(th.as_tensor(buffer.returns, device=self.device))
        buffer.returns = head.normalize(buffer.returns).astype(np.float32)
        buffer.values = head.normalize(buffer.values).astype(np.float32)
        head.normalized_output = True
        try:
            super().train()
        finally:
            head.normalized_output = False

    def learn(
        self: SelfMPRSPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MPRSPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMPRSPPO:
        """SB3's ``learn`` with the fusion shaping callback installed before the user's ``callback``."""
        shaping = FusionShapingCallback(verbose=self.verbose)
        callbacks: list[BaseCallback] = [shaping]
        if isinstance(callback, list):
            callbacks.extend(callback)
        elif isinstance(callback, BaseCallback):
            callbacks.append(callback)
        elif callback is not None:  # a plain function (locals, globals) -> bool, as SB3 accepts
            callbacks.append(ConvertCallback(callback))
        self._shaping_callback = shaping
        try:
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callbacks,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        finally:
            self._shaping_callback = None

    def potential_cache(self) -> PotentialCache | None:
        """The shaping potentials of the current states (``_last_obs``), wherever they are now.

        Inside ``learn()`` (e.g. from a callback that checkpoints the run), the running shaping
        callback holds them; between ``learn()`` calls, ``_shaping_cache`` does.  A run restored from
        a checkpoint puts them back as ``_shaping_cache`` against its restored ``_last_obs``, so its
        next ``learn(reset_num_timesteps=False)`` shapes as the uninterrupted run would have.

        :return: the potentials and the observation they belong to, or ``None`` before the first
            ``learn()`` (and inside one, before its first step is prepared)
        """
        running = self._shaping_callback
        if running is None:
            return self._shaping_cache
        fused = getattr(running, "_fused", None)  # set by the callback's on_training_start
        if fused is None or not isinstance(self._last_obs, dict):
            return None
        return PotentialCache(obs=self._last_obs, fused=np.array(fused, copy=True))

    def _excluded_save_params(self) -> list[str]:
        # the shaping callback's potentials of the current states belong to _last_obs, which load() discards
        return [*super()._excluded_save_params(), "_shaping_cache", "_shaping_callback"]

    def fusion_weights(self) -> dict[str, float]:
        """Current fusion weights of the three fields (0 for a field not fused)."""
        weights = dict.fromkeys(FIELDS, 0.0)
        for name, w in zip(self.fusion_state.fields, self.fusion_state.weights, strict=True):
            weights[name] = float(w)
        return weights
