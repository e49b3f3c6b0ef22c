"""The search world as a batched TorchRL env: :class:`SearchTorchEnv`, ``B`` copies of :class:`SearchEngine` in one.

BenchMARL's fast path (as for VMAS): an env whose ``batch_size`` is ``[B]`` is used as it is, with no
``SerialEnv`` of ``B`` one-copy PettingZoo wrappers around it, so one collection step is one call of the
batched engine (:class:`~sb3_mprs.envs.engine.SearchEngine`) for all copies. It imports TorchRL and
TensorDict at its top (without them, an ``ImportError`` that says how to install the extra); only
:mod:`~sb3_mprs.baselines.benchmarl_bridge.backend` and the functions of
:mod:`~sb3_mprs.baselines.benchmarl_bridge.api` import it.

Its keys are those of TorchRL's ``PettingZooWrapper(categorical_actions=True,
group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)`` over
:class:`~sb3_mprs.baselines.benchmarl_bridge.env.LocalObservationEnv` (the one-copy path it replaces), each
with the leading copy dimension ``B``:

=============================================  ===============================================================
``("agents", "observation")``                  ``(B, N, L)`` float32: each UAV's ``obs["local"]``
``"state"``                                    ``(B, S)`` float32: what the centralised parts read
                                               (:func:`~sb3_mprs.baselines.benchmarl_bridge.env.critic_state_of`;
                                               absent with ``critic_input="observations"``)
``("agents", "action")``                       ``(B, N)`` int64 in ``0..4`` (categorical, as QMIX and MASAC take)
``("agents", "reward")``                       ``(B, N, 1)`` float32: per-UAV base rewards times ``reward_scale``
``done`` / ``terminated`` / ``truncated``      ``(B, 1)`` bool, and ``(B, N, 1)`` under ``"agents"``
=============================================  ===============================================================

**Resets.** :meth:`~torchrl.envs.EnvBase.reset` without a ``"_reset"`` entry starts every copy; with one
(``(B, 1)`` bool, at the root or under ``"agents"``, as TorchRL's ``step_and_maybe_reset`` writes it for
the copies whose episode ended) it starts those copies only and returns the others' current observations.
A copy whose episode has ended must be reset before it is stepped again (a ``RuntimeError`` otherwise).

**Seeds.** :meth:`~torchrl.envs.EnvBase.set_seed` ``(s)`` gives copy ``k`` the generator of
:func:`~sb3_mprs.baselines.benchmarl_bridge.env.env_seeds` ``(s, B)[k]`` (as
:class:`~sb3_mprs.envs.UAVSearchEnv` ``.reset(seed=...)`` makes it), which the next reset of that copy
draws from; later resets continue each copy's generator. So copy ``k`` plays, step for step, the
episodes of a :class:`~sb3_mprs.envs.UAVSearchEnv` reset once with that seed and then without (tested).
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium
import numpy as np
import torch

from sb3_mprs._validation import check_int
from sb3_mprs.baselines.benchmarl_bridge.availability import missing_extra_message
from sb3_mprs.baselines.benchmarl_bridge.env import (
    GROUP,
    LocalObservationEnv,
    critic_state_of,
    critic_state_size,
    env_seeds,
)
from sb3_mprs.baselines.benchmarl_bridge.options import check_critic_input, check_env_backend, check_reward_scale
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.engine import SearchEngine
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.observations import spaces
from sb3_mprs.envs.uav_search import UAVSearchEnv

try:
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase, PettingZooWrapper
    from torchrl.envs.utils import MarlGroupMapType
except Exception as err:  # an ImportError, or e.g. a torchvision built for another torch
    raise ImportError(missing_extra_message(f"{type(err).__name__}: {err}")) from err

__all__ = ["BatchedTaskSpecs", "SearchTorchEnv", "build_pettingzoo_env", "build_torchrl_env"]


def build_pettingzoo_env(
    config: SearchConfig,
    seed: int | None = None,
    device: Any = "cpu",
    reward_scale: float = 1.0,
    critic_input: str = "state",
) -> PettingZooWrapper:
    """One copy of the search world as a TorchRL env: ``PettingZooWrapper`` over :class:`LocalObservationEnv`.

    The first path of the bridge (``env_backend="pettingzoo"``), which BenchMARL puts in a ``SerialEnv``.

    :param config: the world
    :param seed: seed of the first reset (later resets continue the env's generator)
    :param device: TorchRL device
    :param reward_scale: factor on every UAV's reward (:class:`LocalObservationEnv`)
    :param critic_input: what the ``"state"`` entry holds (``"observations"``: no ``"state"``)
    :return: a ``PettingZooWrapper`` with one group ``"agents"`` (and a ``"state"`` entry unless
        ``critic_input="observations"``)
    """
    return PettingZooWrapper(
        env=LocalObservationEnv(UAVSearchEnv(config), reward_scale=reward_scale, critic_input=critic_input),
        categorical_actions=True,
        return_state=check_critic_input(critic_input) != "observations",
        group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
        seed=seed,
        device=device,
    )


class SearchTorchEnv(EnvBase):
    """``n_copies`` copies of the search world as one TorchRL env of ``batch_size=[n_copies]`` (module docstring).

    :param config: the world: a :class:`~sb3_mprs.envs.SearchConfig` or a scenario name
    :param n_copies: copies ``B`` stepped together (>= 1)
    :param seed: if given, :meth:`set_seed` ``(seed)`` before the first reset
    :param device: TorchRL device of the tensors
    :param reward_scale: factor on every UAV's reward (a finite number > 0), for training
    :param critic_input: what the centralised parts read
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`): ``"state"``, ``"augmented"``
        (both reported as ``"state"``) or ``"observations"`` (no ``"state"``)
    :raises TypeError: ``config`` is not a world of this package, or an argument of the wrong type
    :raises ValueError: an argument out of its range
    """

    batch_locked = True

    def __init__(
        self,
        config: SearchConfig | str = "4v6",
        n_copies: int = 10,
        seed: int | None = None,
        device: Any = "cpu",
        reward_scale: float = 1.0,
        critic_input: str = "state",
    ) -> None:
        if not isinstance(config, (SearchConfig, str)):
            raise TypeError(
                f"SearchTorchEnv: config must be the search world's SearchConfig or a scenario name, got "
                f"{type(config).__name__}; other envs go through TorchRL's own wrappers"
            )
        b = int(cast(int, check_int("SearchTorchEnv.n_copies", n_copies, 1)))  # not None: allow_none is off
        self.config: SearchConfig = make_config(config)
        """The world of every copy."""
        self.reward_scale = check_reward_scale(reward_scale)
        """The factor on every UAV's reward."""
        self.critic_input = check_critic_input(critic_input)
        """What ``"state"`` holds (``"observations"``: no ``"state"``)."""
        super().__init__(device=device, batch_size=torch.Size([b]))
        self.engine = SearchEngine(self.config, b)
        """The batched world."""
        self.n_copies = b
        self.group_map = {GROUP: [f"uav_{i}" for i in range(self.config.n_uavs)]}
        """TorchRL's group map, as ``PettingZooWrapper`` with ``ALL_IN_ONE_GROUP`` has it: all UAVs in :data:`GROUP`."""
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        b, n = self.n_copies, self.config.n_uavs
        obs_space, state_box, _ = spaces(self.config)
        local = cast(gymnasium.spaces.Box, obs_space["local"])
        state_space = cast(gymnasium.spaces.Box, state_box)
        low = torch.as_tensor(np.broadcast_to(local.low, (b, n, *local.shape)).copy())
        high = torch.as_tensor(np.broadcast_to(local.high, (b, n, *local.shape)).copy())
        group_obs = Composite(
            {"observation": Bounded(low=low, high=high, shape=low.shape, dtype=torch.float32, device=self.device)},
            shape=(b, n),
            device=self.device,
        )
        observation = Composite({GROUP: group_obs}, shape=(b,), device=self.device)
        if self.critic_input != "observations":
            size = critic_state_size(self.critic_input, state_space.shape[0], n, local.shape[0])
            if self.critic_input == "state":
                s_low, s_high = state_space.low, state_space.high
            else:  # the global state's bounds, then each UAV's local bounds in index order
                s_low = np.concatenate([state_space.low, np.tile(local.low, n)])
                s_high = np.concatenate([state_space.high, np.tile(local.high, n)])
            observation["state"] = Bounded(
                low=torch.as_tensor(np.broadcast_to(s_low, (b, size)).copy()),
                high=torch.as_tensor(np.broadcast_to(s_high, (b, size)).copy()),
                shape=(b, size),
                dtype=torch.float32,
                device=self.device,
            )
        self.observation_spec = observation
        self.action_spec = Composite(
            {
                GROUP: Composite(
                    {"action": Categorical(n=N_ACTIONS, shape=(b, n), dtype=torch.int64, device=self.device)},
                    shape=(b, n),
                    device=self.device,
                )
            },
            shape=(b,),
            device=self.device,
        )
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded(shape=(b, n, 1), device=self.device)}, shape=(b, n))},
            shape=(b,),
            device=self.device,
        )
        flags = ("done", "terminated", "truncated")
        done = Composite(
            {k: Categorical(n=2, shape=(b, 1), dtype=torch.bool, device=self.device) for k in flags},
            shape=(b,),
            device=self.device,
        )
        done[GROUP] = Composite(
            {k: Categorical(n=2, shape=(b, n, 1), dtype=torch.bool, device=self.device) for k in flags},
            shape=(b, n),
            device=self.device,
        )
        self.done_spec = done

    # ------------------------------------------------------------------ TorchRL's hooks
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            return
        check_int("seed", seed, 0)
        self.engine.seed(range(self.n_copies), env_seeds(int(seed), self.n_copies))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            mask = tensordict.get("_reset", None)
            if mask is None:
                group_mask = tensordict.get((GROUP, "_reset"), None)
                if group_mask is not None:
                    mask = group_mask.reshape(self.n_copies, -1).any(-1)
        if mask is None:
            self.engine.reset()
        else:
            copies = np.flatnonzero(mask.reshape(self.n_copies, -1).any(-1).cpu().numpy())
            if len(copies):
                self.engine.reset(copies)
        # two arrays: the root "terminated" and "truncated" tensors must not share memory
        return self._output(np.zeros(self.n_copies, dtype=bool), np.zeros(self.n_copies, dtype=bool))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        engine = self.engine
        if not engine.running.all():
            stale = np.flatnonzero(~engine.running).tolist()
            raise RuntimeError(
                f"SearchTorchEnv: copies {stale} finished their episode and were not reset; reset them "
                f"(env.reset with a '_reset' mask, or step_and_maybe_reset) before stepping"
            )
        actions = tensordict.get((GROUP, "action"))
        if actions.ndim == 3:  # one-hot actions: the index of the 1
            actions = actions.argmax(-1)
        act = actions.reshape(self.n_copies, self.config.n_uavs).to(torch.int64).cpu().numpy()
        if act.min() < 0 or act.max() >= N_ACTIONS:
            raise ValueError(f"SearchTorchEnv: actions must be in [0, {N_ACTIONS - 1}], got {act.tolist()}")
        result = engine.step(act)
        rewards = (result.rewards * self.reward_scale).astype(np.float32)
        out = self._output(result.terminated, result.truncated)
        out.set((GROUP, "reward"), torch.from_numpy(rewards[..., None]).to(self.device))
        return out

    def _output(self, terminated: np.ndarray, truncated: np.ndarray) -> TensorDict:
        """Observations (and state) of every copy, with the given ``(B,)`` end flags."""
        b, n = self.n_copies, self.config.n_uavs
        local = self.engine.local_observations()
        term = torch.from_numpy(np.ascontiguousarray(terminated, dtype=bool)).reshape(b, 1)
        trunc = torch.from_numpy(np.ascontiguousarray(truncated, dtype=bool)).reshape(b, 1)
        done = term | trunc
        group = {
            "observation": torch.from_numpy(local),
            "done": done[:, None].expand(b, n, 1).clone(),
            "terminated": term[:, None].expand(b, n, 1).clone(),
            "truncated": trunc[:, None].expand(b, n, 1).clone(),
        }
        fields: dict[str, Any] = {
            GROUP: TensorDict(group, batch_size=(b, n)),
            "done": done,
            "terminated": term,
            "truncated": trunc,
        }
        if self.critic_input != "observations":
            fields["state"] = torch.from_numpy(critic_state_of(self.critic_input, self.engine.states(), local))
        return TensorDict(fields, batch_size=(b,), device=self.device)


def build_torchrl_env(
    config: SearchConfig,
    seed: int | None = None,
    device: Any = "cpu",
    reward_scale: float = 1.0,
    *,
    env_backend: str = "pettingzoo",
    n_copies: int = 1,
    critic_input: str = "state",
) -> EnvBase:
    """The search world as a TorchRL env, on either backend (``env_backend``).

    :param config: the world
    :param seed: seed of the first reset (later resets continue each copy's generator)
    :param device: TorchRL device
    :param reward_scale: factor on every UAV's reward
    :param env_backend: ``"pettingzoo"``: one copy, ``PettingZooWrapper`` over :class:`LocalObservationEnv`
        (:func:`build_pettingzoo_env`; ``n_copies`` must be 1); ``"batched"``: a
        :class:`SearchTorchEnv` of ``n_copies`` copies
    :param n_copies: copies of the batched env (>= 1)
    :param critic_input: what the ``"state"`` entry holds
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`)
    :return: a TorchRL env with one group ``"agents"``
    :raises ValueError: an unknown backend, or ``n_copies`` other than 1 on the PettingZoo path
    """
    if check_env_backend(env_backend) == "batched":
        return SearchTorchEnv(config, n_copies, seed, device, reward_scale, critic_input)
    if n_copies != 1:
        raise ValueError(f"env_backend='pettingzoo' builds one copy, got n_copies={n_copies!r}; use 'batched'")
    return build_pettingzoo_env(config, seed, device, reward_scale, critic_input)


class BatchedTaskSpecs:
    """The spec methods of a BenchMARL task, for an env with a batch (``batch_size != ()``), as ``VmasClass`` has them.

    BenchMARL's ``PettingZooClass`` reads ``env.observation_spec`` and ``env.full_action_spec``, which carry the
    env's batch; its models expect one world's specs (``*_spec_unbatched``, as BenchMARL's VMAS task reads them).
    A task class lists this mixin before its BenchMARL base: for an env without a batch (the one-copy PettingZoo
    path) every method defers to the base, unchanged.
    """

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        """The env's group map (every UAV in :data:`GROUP`)."""
        return env.group_map  # type: ignore[no-any-return]

    def observation_spec(self, env: EnvBase) -> Composite:
        """One world's observation spec without the state."""
        if env.batch_size == ():
            return super().observation_spec(env)  # type: ignore[misc, no-any-return]
        spec = env.full_observation_spec_unbatched.clone()
        if "state" in spec.keys():
            del spec["state"]
        return spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        """One world's ``"state"`` spec, ``None`` when the env reports no state."""
        if env.batch_size == ():
            return super().state_spec(env)  # type: ignore[misc, no-any-return]
        spec = env.full_observation_spec_unbatched
        return Composite({"state": spec["state"].clone()}) if "state" in spec.keys() else None

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        """``None``: every action is always allowed."""
        if env.batch_size == ():
            return super().action_mask_spec(env)  # type: ignore[misc, no-any-return]
        return None

    def info_spec(self, env: EnvBase) -> Composite | None:
        """``None``: the batched env reports no per-agent infos."""
        if env.batch_size == ():
            return super().info_spec(env)  # type: ignore[misc, no-any-return]
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        """One world's action spec."""
        if env.batch_size == ():
            return super().action_spec(env)  # type: ignore[misc, no-any-return]
        return env.full_action_spec_unbatched
