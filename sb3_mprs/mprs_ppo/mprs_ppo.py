"""MPRSPPO: MAPPO with multi-potential-field fusion reward shaping, as an SB3 ``PPO``."""

from __future__ import annotations

import io
import pathlib
from collections.abc import Iterable
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_mprs._validation import check_bool, check_int
from sb3_mprs.envs.config import SCENARIOS
from sb3_mprs.envs.state import StateLayout
from sb3_mprs.mprs_ppo import arguments, layout, saving
from sb3_mprs.mprs_ppo import warm_start as warm
from sb3_mprs.mprs_ppo.defaults import LEGACY, learner_defaults
from sb3_mprs.policies import CentralisedCriticPolicy, PopArtValueHead
from sb3_mprs.shaping.callback import FusionShapingCallback, FusionState, PotentialCache
from sb3_mprs.shaping.config import ShapingConfig, resolve_preset
from sb3_mprs.shaping.potentials import FIELDS
from sb3_mprs.torch_layers import features_extractor_class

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
    :param feature_norm: normalise the actor's and the critic's inputs per feature by running statistics
        kept in the policy (saved with it, exported with the actor), updated with each rollout after the
        PPO update; sets the policy's ``feature_norm``. ``None``: on, except for the flat MLP over
        ``local_obs="paper"`` (:func:`~sb3_mprs.mprs_ppo.defaults.learner_defaults`)
    :param features_extractor: the actor's reader of ``obs["local"]``: ``"flatten"`` (an MLP over the
        flat vector) or ``"map"`` (:class:`~sb3_mprs.torch_layers.MapEncoderExtractor`: a CNN over the
        observation's maps in an egocentric window, beside the vector part; its layout is read from the
        env's ``SearchConfig``, or given in ``policy_kwargs["features_extractor_kwargs"]``)
    :param action_prior: ``beta`` of a residual prior on the logits (0: none): ``beta`` x the z-scores of
        the lookahead's coverage mass around the cell each action leads to (a one-step rule), with the
        network's head starting at zero (:class:`~sb3_mprs.policies.ResidualPriorHead`); needs ``local_obs="rich"``.
        ``None``: 2.0 where the env's observation has the lookahead (``local_obs="rich"``), else 0
    :param warm_start: ``None``, or a planner (a :class:`~sb3_mprs.rollout.Policy` over raw local
        observations, e.g. ``GreedyBeliefPolicy(config)``) to start from: behaviour cloning before the
        first rollout, the critic trained alone for a few updates, then a decaying imitation term
        (:mod:`sb3_mprs.mprs_ppo.warm_start`); its demonstrations count in the budget
    :param warm_start_kwargs: fields of :class:`~sb3_mprs.mprs_ppo.warm_start.WarmStartConfig`
        (``steps``, ``epochs``, ``critic_rollouts``, ``bc_coef``, ``decay_steps``...)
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
        feature_norm: bool | None = None,
        features_extractor: str = "flatten",
        action_prior: float | None = None,
        warm_start: Any = None,
        warm_start_kwargs: dict[str, Any] | None = None,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        arguments.check_ppo_arguments(
            dict(
                kwargs,
                learning_rate=learning_rate,
                n_steps=n_steps,
                batch_size=batch_size,
                n_epochs=n_epochs,
                ent_coef=ent_coef,
            )
        )
        self.shaping, preset_critic = resolve_preset(shaping)
        if centralised_critic is None:
            centralised_critic = True if preset_critic is None else preset_critic
        self.centralised_critic = check_bool("centralised_critic", centralised_critic)
        value_norm = check_bool("value_norm", value_norm)
        if isinstance(env, str) and env not in SCENARIOS and env not in _gym_registry():
            raise ValueError(
                f"env must be an env, a VecEnv, a scenario name in {sorted(SCENARIOS)} or a registered gymnasium id, "
                f"got {env!r}"
            )
        if isinstance(env, str) and env in SCENARIOS:
            from sb3_mprs.vec_env import make_vec_env

            env = make_vec_env(env, n_envs=8, seed=kwargs.get("seed"))
        policy_kwargs = kwargs.pop("policy_kwargs", None) or {}
        policy_class = self.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
        extractor = features_extractor_class(features_extractor)
        custom_policy = not (isinstance(policy_class, type) and issubclass(policy_class, CentralisedCriticPolicy))
        if custom_policy:
            arguments.check_net_arch(policy_kwargs)
        else:
            layout.check_policy_kwargs(policy_kwargs, extractor, features_extractor, env, policy_class)
        policy_kwargs = dict(policy_kwargs)
        if _init_setup_model and env is not None and hasattr(env, "num_envs"):
            arguments.check_rollout_memory(n_steps, env.num_envs, getattr(env, "observation_space", None))
        self.features_extractor = features_extractor
        if custom_policy or not _init_setup_model:
            # the options need a CentralisedCriticPolicy (their default is off without one); on load, a zip saved
            # before they existed is the learner without them, and a newer zip restores its own values
            feature_norm = LEGACY["feature_norm"] if feature_norm is None else feature_norm
            action_prior = LEGACY["action_prior"] if action_prior is None else action_prior
        config = getattr(env, "config", None) if _init_setup_model else None
        self.feature_norm, self.action_prior = learner_defaults(feature_norm, action_prior, features_extractor, config)
        if not custom_policy:
            policy_kwargs.setdefault("critic_key", "state" if centralised_critic else "local")
            policy_kwargs.setdefault("value_normalization", value_norm)
            policy_kwargs.setdefault("feature_norm", self.feature_norm)
            policy_kwargs.setdefault("action_prior", self.action_prior)
            if features_extractor != "flatten" or self.action_prior:
                layout.layout_kwargs(policy_kwargs, extractor, features_extractor, self.action_prior, config)
        else:
            layout.check_custom_policy(policy, value_norm, self.feature_norm, features_extractor, self.action_prior)
        if warm_start is not None and not callable(getattr(warm_start, "predict", None)):
            raise TypeError(
                f"warm_start must be None or a planner with SB3's predict (e.g. GreedyBeliefPolicy(config)), got "
                f"{warm_start!r}"
            )
        self.warm_start = warm_start
        self.warm_start_config = warm.WarmStartConfig.build(warm_start_kwargs)
        self._warm_started = False  # the demonstrations and behaviour cloning are done
        self._warm_start_end = 0  # num_timesteps when they were
        self._critic_only_left = 0  # PPO updates still to train the critic alone
        self.fusion_state = FusionState.initial(self.shaping)
        self._shaping_cache: PotentialCache | None = None  # the potentials of the current states, between learn()s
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
        needs_config = _init_setup_model and self.env is not None and self.shaping.enabled and self.shaping.fields
        if needs_config and getattr(self.env, "config", None) is None:
            raise ValueError(
                f"the search fields {list(self.shaping.fields)} read the search world's global "
                f"state (an env from sb3_mprs.make_vec_env of a scenario or SearchConfig); on another env fuse "
                f"potentials of your own, shaping=ShapingConfig(potentials=[Potential(name, fn), ...]), or pass "
                f"shaping='none' (MAPPO)"
            )

    def _setup_model(self) -> None:
        """SB3's set-up; the policy is told that MPRSPPO trains it (a plain PPO training it warns)."""
        super()._setup_model()
        if isinstance(self.policy, CentralisedCriticPolicy):
            self.policy.trained_by_mprs_ppo = True

    def _setup_learn(self, *args: Any, **kwargs: Any) -> tuple[int, BaseCallback]:
        """SB3's set-up, then the warm start once, on a fresh model with a planner (``warm_start``)."""
        total_timesteps, callback = super()._setup_learn(*args, **kwargs)
        if self.warm_start is not None and not self._warm_started:
            steps = self.warm_start_config.steps
            if steps >= total_timesteps - self.num_timesteps:
                raise ValueError(
                    f"warm_start_kwargs['steps']={steps} agent-steps of demonstrations count in the budget, which is "
                    f"{total_timesteps - self.num_timesteps}: learn() longer, or fewer demonstration steps"
                )
            self._run_warm_start()
        return total_timesteps, callback

    def _run_warm_start(self) -> None:
        """Demonstrations by the planner (in the budget), behaviour cloning, then a fresh start of the env."""
        if self.env is None:
            raise RuntimeError("the warm start needs the model's env (MPRSPPO.load(..., env=...) to continue training)")
        config = self.warm_start_config
        obs, actions, steps = warm.collect_demonstrations(self.env, self.warm_start, config.steps)
        stats = warm.behaviour_clone(self.policy, obs, actions, config, seed=self.seed)
        self.num_timesteps += steps
        self._warm_started = True
        self._warm_start_end = self.num_timesteps
        self._critic_only_left = config.critic_rollouts
        self._last_obs = self.env.reset()  # type: ignore[assignment]
        self._last_episode_starts = np.ones((self.env.num_envs,), dtype=bool)
        for key, value in stats.items():
            self.logger.record(key, value)
        self.logger.record("bc/demonstration_steps", steps)

    def train(self) -> None:
        """SB3's PPO update, with the warm start's critic-only updates and imitation term around it.

        :raises ValueError: a ``clip_range`` / ``clip_range_vf`` schedule returns other than a finite number > 0
        """
        progress = self._current_progress_remaining
        arguments.check_schedule_value("clip_range", self.clip_range(progress), progress)  # type: ignore[operator]
        if self.clip_range_vf is not None:
            arguments.check_schedule_value("clip_range_vf", self.clip_range_vf(progress), progress)  # type: ignore[operator]
        actor = warm.actor_parameters(self.policy) if self._critic_only_left > 0 else []
        flags = [p.requires_grad for p in actor]
        for p in actor:
            p.requires_grad_(False)
        try:
            self._ppo_update()
        finally:
            for p, flag in zip(actor, flags, strict=True):
                p.requires_grad_(flag)
        if actor:
            self._critic_only_left -= 1
        elif self.warm_start is not None and self._warm_started:
            warm.imitation_update(self)
        self._update_input_statistics()

    def _update_learning_rate(self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer) -> None:
        """SB3's, with the rate the schedule returns checked each time it is applied (a NaN spoils the weights)."""
        progress = self._current_progress_remaining
        arguments.check_schedule_value("learning_rate", self.lr_schedule(progress), progress)
        super()._update_learning_rate(optimizers)

    def _ppo_update(self) -> None:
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

    def _update_input_statistics(self) -> None:
        """Fold the rollout's observations into the policy's input normalisers (``feature_norm``).

        After the PPO update, so that one rollout is collected and trained on with the same statistics.
        """
        update = getattr(self.policy, "update_statistics", None)
        if update is None or not getattr(self.policy, "feature_norm", False):
            return
        observations = self.rollout_buffer.observations
        if not isinstance(observations, dict):
            return
        n = self.rollout_buffer.buffer_size * self.rollout_buffer.n_envs
        batch = {k: th.as_tensor(v.reshape(n, -1), device=self.device).float() for k, v in observations.items()}
        update(batch)

    def learn(
        self: SelfMPRSPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MPRSPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMPRSPPO:
        """SB3's ``learn`` with the fusion shaping callback installed before the user's ``callback``.

        The callback gets its collaborators here: the shaping config, the fusion state (adapted in
        place), the env's state layout and UAV slots, and the potentials the last ``learn()`` ended with;
        the potentials this one ends with are kept for the next (:meth:`potential_cache`).

        :raises TypeError: ``total_timesteps`` is not an int
        :raises ValueError: ``total_timesteps < 1`` (SB3 would return at once, having trained nothing), or
            ``log_interval`` not ``None`` or an int >= 1
        """
        total_timesteps = arguments.check_total_timesteps(total_timesteps)
        log_interval = check_int("log_interval", log_interval, 1, allow_none=True)  # type: ignore[assignment]
        if self.env is None:  # SB3 would stop at an empty AssertionError
            raise ValueError(
                "MPRSPPO.learn needs an env: build the model with one, MPRSPPO.load(path, env=...), or set_env(env)"
            )
        shaping = self._new_shaping_callback()
        callbacks: list[BaseCallback] = [shaping]
        if isinstance(callback, list):
            callbacks.extend(callback)
        elif isinstance(callback, BaseCallback):
            callbacks.append(callback)
        elif callback is not None:  # a plain function (locals, globals) -> bool, as SB3 accepts
            callbacks.append(ConvertCallback(callback))
        self._shaping_callback = shaping
        try:
            super().learn(
                total_timesteps=total_timesteps,
                callback=callbacks,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        finally:
            self._shaping_callback = None
        self._shaping_cache = shaping.potential_cache()  # (not after a failed run: the last cache stays)
        return self

    def _new_shaping_callback(self) -> FusionShapingCallback:
        """The shaping callback of one ``learn()`` call, with what it needs of the model and its env."""
        config = getattr(self.env, "config", None)  # a VecEnv from make_vec_env (VecEnvWrappers forward it)
        return FusionShapingCallback(
            self.shaping,
            self.fusion_state,
            gamma=self.gamma,
            layout=StateLayout.from_config(config) if config is not None else None,
            n_agents=int(getattr(self.env, "n_agents", 1)),
            state_size=getattr(self.env, "state_size", None),
            cache=self._shaping_cache,
            verbose=self.verbose,
        )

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
        return self._shaping_cache if running is None else running.potential_cache()

    def set_potential_cache(self, cache: PotentialCache | None) -> None:
        """Put back the shaping potentials of the current states, as :meth:`potential_cache` returned them.

        For a run restored from a checkpoint (:mod:`sb3_mprs.experiments.checkpoint`): ``cache.obs``
        must be the restored ``_last_obs`` for the next ``learn(reset_num_timesteps=False)`` to use them.

        :param cache: the potentials, or ``None`` (the next ``learn()`` computes them afresh)
        :raises RuntimeError: called inside ``learn()``, whose shaping callback holds the potentials
        """
        if self._shaping_callback is not None:
            raise RuntimeError(
                "set_potential_cache sets the potentials the next learn() starts from; inside learn() the running "
                "shaping callback holds them: call it before learn()"
            )
        self._shaping_cache = cache

    def _excluded_save_params(self) -> list[str]:
        # the shaping callback's potentials of the current states belong to _last_obs, which load() discards
        return [*super()._excluded_save_params(), "_shaping_cache", "_shaping_callback"]

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save``; to a file path, atomically (:func:`~sb3_mprs.mprs_ppo.saving.save_zip`).

        The zip is written to a temporary file beside the target, fsynced and moved onto it in one rename, so a
        save that fails part-way (a full disk, a kill) leaves the previous file whole and no temporary file.
        As with SB3, ``".zip"`` is appended to a path without a suffix and missing folders are created.

        :param path: a file path, or a binary file object (written into, as SB3 does)
        :param exclude: attributes not to save, beside SB3's and MPRSPPO's own exclusions
        :param include: attributes to save even though excluded
        """
        save = super().save
        saving.save_zip(lambda target: save(target, exclude=exclude, include=include), path)

    @classmethod
    def load(
        cls: type[SelfMPRSPPO],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfMPRSPPO:
        """SB3's ``load``, for a zip that MPRSPPO saved (:func:`~sb3_mprs.mprs_ppo.saving.check_saved_by_mprs_ppo`).

        A zip of another algorithm (e.g. a plain SB3 ``PPO`` trained on the same world, which SB3 would load
        as an MPRSPPO without a word) is refused before anything in it is unpickled.

        :raises ValueError: the zip was saved by another algorithm, naming the file, what it holds and what to do
        :raises ~sb3_mprs.mprs_ppo.saving.ModelWeightsError: its weights do not fit its policy (missing, unexpected
            or of another shape: SB3 would load what fits after a warning, the rest untrained)
        """
        saving.check_saved_by_mprs_ppo(path)
        token = saving.STRICT_WEIGHTS.set(True)
        try:
            return super().load(
                path,
                env=env,
                device=device,
                custom_objects=custom_objects,
                print_system_info=print_system_info,
                force_reset=force_reset,
                **kwargs,
            )
        except saving.WeightsMismatch as err:
            name = path if isinstance(path, (str, pathlib.Path)) else f"the {type(path).__name__} given"
            raise saving.ModelWeightsError(
                f"{name}'s weights do not fit its policy ({err}): its policy.pth was saved from another network or "
                f"edited; give a model.zip that MPRSPPO.save wrote"
            ) from None
        finally:
            saving.STRICT_WEIGHTS.reset(token)

    def set_parameters(
        self, load_path_or_dict: Any, exact_match: bool = True, device: th.device | str = "auto"
    ) -> None:
        """SB3's ``set_parameters``; inside ``MPRSPPO.load``, strict whatever ``exact_match`` (no untrained policy
        loaded from a ``policy.pth`` that does not fit)."""
        if saving.STRICT_WEIGHTS.get() and isinstance(load_path_or_dict, dict):
            mismatch = saving.weights_mismatch(self, load_path_or_dict)
            if mismatch is not None:
                raise saving.WeightsMismatch(mismatch)
        super().set_parameters(load_path_or_dict, exact_match=exact_match, device=device)

    def fusion_weights(self) -> dict[str, float]:
        """Current fusion weights by potential name: the fused ones, and the three search fields (0 if not fused)
        unless the model fuses user potentials only."""
        searched = bool(self.shaping.fields) or not self.shaping.potentials
        weights = dict.fromkeys(FIELDS, 0.0) if searched else {}
        for name, w in zip(self.fusion_state.fields, self.fusion_state.weights, strict=True):
            weights[name] = float(w)
        return weights


def _gym_registry() -> Any:
    """gymnasium's registered env ids (SB3 makes an env of a string with ``gym.make``)."""
    import gymnasium

    return gymnasium.registry
