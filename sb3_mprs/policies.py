"""``CentralisedCriticPolicy``: an SB3 actor-critic whose actor reads ``obs["local"]`` and critic ``obs["state"]``.

Centralised training with decentralised execution (CTDE) in SB3 terms: the features extractor
is *not* shared (``share_features_extractor=False``); the actor's extractor flattens only the
actor key, the critic's only the critic key.  Acting (``predict``, ``get_distribution``) never
touches the critic key, so changing ``"state"`` can never change an action distribution.

Only two of SB3's hooks are overridden: ``_build`` (to give the critic its own extractor, and the
optional residual action prior and PopArt heads) and ``_build_mlp_extractor`` (actor and critic MLPs
take inputs of different sizes).  The extractors themselves are in :mod:`sb3_mprs.torch_layers`.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium
import numpy as np
import torch as th
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_mprs._validation import check_bool, check_real
from sb3_mprs.torch_layers import KeyFlattenExtractor, MapEncoderExtractor

__all__ = [
    "CentralisedCriticPolicy",
    "CentralisedMlpExtractor",
    "KeyFlattenExtractor",
    "PopArtValueHead",
    "PriorPassthrough",
    "ResidualPriorHead",
]


class CentralisedMlpExtractor(nn.Module):
    """Actor and critic MLPs over inputs of different sizes (SB3's ``MlpExtractor`` assumes one size).

    :param actor_dim: size of the actor's features
    :param critic_dim: size of the critic's features
    :param net_arch: SB3 ``net_arch`` (a list, or ``dict(pi=[...], vf=[...])``)
    :param activation_fn: activation
    :param device: torch device
    """

    def __init__(
        self,
        actor_dim: int,
        critic_dim: int,
        net_arch: list[int] | dict[str, list[int]],
        activation_fn: type[nn.Module],
        device: th.device | str = "auto",
    ) -> None:
        super().__init__()
        pi_arch = net_arch.get("pi", []) if isinstance(net_arch, dict) else list(net_arch)
        vf_arch = net_arch.get("vf", []) if isinstance(net_arch, dict) else list(net_arch)
        actor = MlpExtractor(actor_dim, dict(pi=pi_arch, vf=[]), activation_fn, device)
        critic = MlpExtractor(critic_dim, dict(pi=[], vf=vf_arch), activation_fn, device)
        self.policy_net = actor.policy_net
        self.value_net = critic.value_net
        self.latent_dim_pi = actor.latent_dim_pi
        self.latent_dim_vf = critic.latent_dim_vf

    def forward(self, features: tuple[th.Tensor, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
        pi_features, vf_features = features
        return self.forward_actor(pi_features), self.forward_critic(vf_features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class PopArtValueHead(nn.Module):
    """A linear value head whose output is de-normalised by running return statistics (PopArt).

    ``V(s) = sigma * (w . h + b) + mu``.  :meth:`update` moves ``(mu, sigma)`` towards the
    statistics of new value targets and rescales ``w, b`` so that every output is unchanged
    ("preserving outputs precisely", van Hasselt et al. 2016).  While :attr:`normalized_output`
    is set (:meth:`MPRSPPO.train <sb3_mprs.MPRSPPO.train>` sets it, together with normalising the
    buffer's returns and values), the head returns ``w . h + b``, so SB3's value loss is computed
    on targets of unit scale; everywhere else the values SB3 reads stay in the return's units.
    This is the value normalisation of the reference MAPPO (Yu et al. 2022), which SB3 lacks.

    :param linear: the head SB3 built (``nn.Linear(latent_dim_vf, 1)``)
    :param beta: weight of the old statistics in each update (exponential moving average)
    """

    mu: th.Tensor
    sigma: th.Tensor
    first_moment: th.Tensor
    second_moment: th.Tensor
    debias: th.Tensor

    def __init__(self, linear: nn.Linear, beta: float = 0.9) -> None:
        super().__init__()
        if not 0.0 <= beta < 1.0:
            raise ValueError(f"PopArtValueHead beta must be in [0, 1), got {beta!r}")
        self.linear = linear
        self.beta = beta
        self.register_buffer("mu", th.zeros(1))
        self.register_buffer("sigma", th.ones(1))
        self.register_buffer("first_moment", th.zeros(1))
        self.register_buffer("second_moment", th.zeros(1))
        self.register_buffer("debias", th.zeros(1))
        self.normalized_output = False

    def forward(self, latent: th.Tensor) -> th.Tensor:
        out = self.linear(latent)
        return out if self.normalized_output else out * self.sigma + self.mu

    def normalize(self, values: np.ndarray) -> np.ndarray:
        """Express values in the head's normalised units, ``(v - mu) / sigma``."""
        return (values - float(self.mu)) / float(self.sigma)

    @th.no_grad()
    def update(self, targets: th.Tensor) -> None:
        """Fold a batch of value targets into the statistics, preserving every output."""
        targets = targets.reshape(-1).to(self.mu.dtype)
        if targets.numel() == 0 or not th.isfinite(targets).all():
            raise ValueError("PopArtValueHead.update needs a non-empty batch of finite targets")
        old_mu, old_sigma = self.mu.clone(), self.sigma.clone()
        # exponential moving averages of the first two moments, debiased as in Adam
        self.debias.mul_(self.beta).add_(1.0 - self.beta)
        self.first_moment.mul_(self.beta).add_((1.0 - self.beta) * targets.mean())
        self.second_moment.mul_(self.beta).add_((1.0 - self.beta) * (targets**2).mean())
        mean = self.first_moment / self.debias
        var = (self.second_moment / self.debias - mean**2).clamp_min(1e-4)
        self.mu.copy_(mean)
        self.sigma.copy_(var.sqrt())
        self.linear.weight.mul_(old_sigma / self.sigma)
        self.linear.bias.mul_(old_sigma).add_(old_mu - self.mu).div_(self.sigma)


class PriorPassthrough(nn.Module):
    """The actor MLP over all features but the last ``n_prior`` (the prior scores), which it passes on.

    ``forward(f) = [mlp(f[:, :-n_prior]) | f[:, -n_prior:]]``, read by :class:`ResidualPriorHead`.

    :param mlp: the actor MLP
    :param n_prior: number of prior scores at the end of the features
    """

    def __init__(self, mlp: nn.Module, n_prior: int) -> None:
        super().__init__()
        self.mlp = mlp
        self.n_prior = n_prior

    def forward(self, features: th.Tensor) -> th.Tensor:
        k = self.n_prior
        return th.cat([self.mlp(features[:, :-k]), features[:, -k:]], dim=1)


class ResidualPriorHead(nn.Module):
    """Logits = the network's head + ``beta`` x the prior scores: ``linear(latent) + beta * scores``.

    A residual policy over a fixed one-step rule: with the head initialised at zero (done by
    :class:`CentralisedCriticPolicy`), the untrained policy is ``softmax(beta * scores)``, and PPO
    learns what to change.

    :param linear: the head SB3 built (``nn.Linear(latent_dim_pi, n_actions)``)
    :param beta: weight of the prior scores (> 0)
    """

    def __init__(self, linear: nn.Linear, beta: float) -> None:
        super().__init__()
        self.linear = linear
        self.n_prior = linear.out_features
        self.beta = float(beta)

    def forward(self, latent: th.Tensor) -> th.Tensor:
        k = self.n_prior
        return self.linear(latent[:, :-k]) + self.beta * latent[:, -k:]


class CentralisedCriticPolicy(MultiInputActorCriticPolicy):
    """Actor on ``obs[actor_key]``, critic on ``obs[critic_key]`` (the ``"MlpPolicy"`` of :class:`~sb3_mprs.MPRSPPO`).

    Takes every argument of SB3's ``MultiInputActorCriticPolicy`` plus:

    :param actor_key: observation entry the actor reads (default ``"local"``)
    :param critic_key: observation entry the critic reads (default ``"state"``: a centralised
        critic, MAPPO, whose input is agent-specific when the env's ``SearchConfig.critic_state`` is
        ``"agent_id"`` or ``"agent_local"``; ``"local"`` gives IPPO)
    :param value_normalization: de-normalise the value head by running return statistics
        (:class:`PopArtValueHead`; :class:`~sb3_mprs.MPRSPPO` updates them before each ``train()``)
    :param feature_norm: normalise the inputs of the actor and the critic by running per-feature
        statistics (:class:`~sb3_mprs.torch_layers.RunningNormalizer`, the ``normalize`` of this
        package's extractors; :meth:`update_statistics` folds in a rollout)
    :param action_prior: ``beta`` of a residual action prior (0: none): the logits get ``beta`` x the
        z-scores of ``prior_block`` of the actor's entry, one value per action
        (:class:`ResidualPriorHead`), and the network's head starts at zero
    :param prior_block: ``(start, stop)`` of the prior's block in the actor's flat entry (needed when
        ``action_prior > 0``; :class:`~sb3_mprs.MPRSPPO` fills it from the env)

    The actor's extractor is ``features_extractor_class`` (default
    :class:`~sb3_mprs.torch_layers.KeyFlattenExtractor`); the critic's is a ``KeyFlattenExtractor``
    of ``critic_key`` while the actor's is one of this package's, else the same class with the same
    keyword arguments.

    Trained by another algorithm than :class:`~sb3_mprs.MPRSPPO` (SB3's ``PPO.load`` of an MPRSPPO zip, then
    ``learn()``), it warns once, at its first update: the fusion shaping, the warm start and the updates of
    the input statistics run in MPRSPPO only.
    """

    trained_by_mprs_ppo: bool = False
    """Set on its policy by :class:`~sb3_mprs.MPRSPPO` (not saved: each algorithm that builds the policy says)."""

    def __init__(
        self,
        observation_space: gymnasium.spaces.Dict,
        action_space: gymnasium.spaces.Space,
        lr_schedule: Schedule,
        *args: Any,
        actor_key: str = "local",
        critic_key: str = "state",
        value_normalization: bool = False,
        feature_norm: bool = False,
        action_prior: float = 0.0,
        prior_block: tuple[int, int] | None = None,
        **kwargs: Any,
    ) -> None:
        for name, key in (("actor_key", actor_key), ("critic_key", critic_key)):
            if not isinstance(observation_space, gymnasium.spaces.Dict) or key not in observation_space.spaces:
                keys = list(observation_space.spaces) if isinstance(observation_space, gymnasium.spaces.Dict) else None
                raise ValueError(
                    f"CentralisedCriticPolicy.{name}={key!r} must be a key of the Dict observation space "
                    f"(keys: {keys}); build the env with sb3_mprs.make_vec_env"
                )
        if kwargs.get("share_features_extractor", False):
            raise ValueError(
                "CentralisedCriticPolicy needs share_features_extractor=False (actor and critic read different keys)"
            )
        feature_norm = check_bool("CentralisedCriticPolicy.feature_norm", feature_norm)
        beta = check_real("CentralisedCriticPolicy.action_prior", action_prior, 0.0)
        if beta and prior_block is None:
            raise ValueError(
                f"CentralisedCriticPolicy.action_prior={action_prior!r} needs prior_block=(start, stop), the actions' "
                "scores in the actor's entry (MPRSPPO fills it from the env's lookahead block)"
            )
        kwargs["share_features_extractor"] = False
        kwargs.setdefault("features_extractor_class", KeyFlattenExtractor)
        extractor_kwargs = dict(kwargs.get("features_extractor_kwargs") or {})
        if kwargs["features_extractor_class"] in (KeyFlattenExtractor, MapEncoderExtractor):
            extractor_kwargs.setdefault("key", actor_key)
            extractor_kwargs.setdefault("normalize", feature_norm)
            if beta:
                extractor_kwargs["prior_block"] = tuple(prior_block)  # type: ignore[arg-type]
        kwargs["features_extractor_kwargs"] = extractor_kwargs
        self.actor_key = actor_key
        self.critic_key = critic_key
        self.value_normalization = value_normalization
        self.feature_norm = feature_norm
        self.action_prior = float(beta)  # type: ignore[arg-type]
        self.prior_block = None if prior_block is None else tuple(prior_block)
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def set_training_mode(self, mode: bool) -> None:
        """SB3's ``set_training_mode``; the first switch to training outside MPRSPPO warns (class docstring)."""
        if mode and not self.trained_by_mprs_ppo and not getattr(self, "_warned_trainer", False):
            self._warned_trainer = True
            warnings.warn(
                "a CentralisedCriticPolicy is being trained by an algorithm other than sb3_mprs.MPRSPPO (e.g. SB3's "
                "PPO.load of an MPRSPPO zip, then learn()): MPRSPPO's fusion shaping, warm start and input-statistics "
                "updates (feature_norm) do not run. Load the zip with sb3_mprs.MPRSPPO.load to continue training it",
                UserWarning,
                stacklevel=2,
            )
        super().set_training_mode(mode)

    @property
    def _n_prior(self) -> int:
        return int(getattr(self.pi_features_extractor, "n_prior", 0)) if self.action_prior else 0

    def _build(self, lr_schedule: Schedule) -> None:
        # SB3 made both extractors from features_extractor_kwargs (the actor's); the critic gets its own key.
        if self.features_extractor_class in (KeyFlattenExtractor, MapEncoderExtractor):
            self.vf_features_extractor = KeyFlattenExtractor(
                self.observation_space,  # type: ignore[arg-type]
                key=self.critic_key,
                normalize=self.feature_norm,
            )
        else:
            self.vf_features_extractor = self.features_extractor_class(
                self.observation_space, **self.features_extractor_kwargs
            )
        if self.action_prior and self._n_prior != self.action_space.n:  # type: ignore[attr-defined]
            raise ValueError(
                f"CentralisedCriticPolicy.prior_block {self.prior_block} holds {self._n_prior} scores, but there are "
                f"{getattr(self.action_space, 'n', None)} actions; the prior needs one score per action"
            )
        super()._build(lr_schedule)
        if self.action_prior:
            head = ResidualPriorHead(self.action_net, self.action_prior)  # type: ignore[arg-type]
            with th.no_grad():  # the untrained policy is the prior alone
                head.linear.weight.zero_()
                head.linear.bias.zero_()
            self.action_net = head
        if self.value_normalization:
            # wraps the Linear the optimizer already holds: same parameters, de-normalised output
            self.value_net = PopArtValueHead(self.value_net)  # type: ignore[assignment]

    def _build_mlp_extractor(self) -> None:
        n_prior = self._n_prior
        self.mlp_extractor = CentralisedMlpExtractor(  # type: ignore[assignment]
            self.pi_features_extractor.features_dim - n_prior,
            self.vf_features_extractor.features_dim,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            device=self.device,
        )
        if n_prior:
            self.mlp_extractor.policy_net = PriorPassthrough(self.mlp_extractor.policy_net, n_prior)  # type: ignore[assignment]

    @th.no_grad()
    def update_statistics(self, observations: dict[str, th.Tensor]) -> None:
        """Fold a batch of observations (``{key: (M, ...)}``) into the extractors' running normalisers.

        :class:`~sb3_mprs.MPRSPPO` calls it with each rollout after the PPO update; a policy without
        ``feature_norm`` (and an extractor without ``update_statistics``) is left unchanged.
        """
        for extractor in (self.pi_features_extractor, self.vf_features_extractor):
            update = getattr(extractor, "update_statistics", None)
            if update is not None:
                update(observations)

    def predict(
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``, for the dict observation this policy reads (a list or an array is a ``TypeError``
        naming the keys, where SB3 failed with a bare ``IndexError``; a dict with keys of no observation space, or
        without the actor's key, a ``ValueError`` naming them, where SB3 failed with a bare ``KeyError``).  The
        critic's key may be left out: acting never reads it (decentralised execution)."""
        keys = list(self.observation_space.spaces) if isinstance(self.observation_space, gymnasium.spaces.Dict) else []
        if not isinstance(observation, dict):
            raise TypeError(
                f"observation must be a dict observation with keys {keys} (e.g. {{'local': ..., 'state': ...}}, as the "
                f"env of sb3_mprs.make_vec_env gives), got {type(observation).__name__}"
            )
        needed = {self.actor_key} & set(keys)
        if keys and (not set(observation) <= set(keys) or not needed <= set(observation)):
            extra, missing = sorted(set(observation) - set(keys), key=str), sorted(needed - set(observation))
            raise ValueError(
                f"observation must be a dict with the keys {keys} of the observation space, got keys "
                f"{list(observation)} ({'unexpected: ' + str(extra) if extra else ''}"
                f"{'; ' if extra and missing else ''}{'missing: ' + str(missing) if missing else ''})"
            )
        return super().predict(observation, state, episode_start, deterministic)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            actor_key=self.actor_key,
            critic_key=self.critic_key,
            value_normalization=self.value_normalization,
            feature_norm=self.feature_norm,
            action_prior=self.action_prior,
            prior_block=self.prior_block,
        )
        return data
