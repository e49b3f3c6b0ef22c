"""Export the actor of a trained :class:`~sb3_mprs.MPRSPPO` alone, for onboard execution.

Centralised training, decentralised execution: a UAV needs only the actor, and the actor reads
only ``obs["local"]``.  :func:`export_actor` cuts it out of the policy as a small module
``local (B, L) float32 -> logits (B, n_actions)`` (:class:`LocalActor`) and writes it as

- ``"torchscript"``: ``torch.jit.trace``, saved with ``torch.jit.save`` (loads with ``torch`` only);
- ``"onnx"``: ``torch.onnx.export`` with a dynamic batch axis (input ``"local"``, output
  ``"logits"``), run by ``onnxruntime`` (no ``torch`` needed onboard).

Either file holds a small JSON record (:data:`METADATA_KEY`): the observation size, the number
of actions and, when given, the :class:`~sb3_mprs.envs.SearchConfig` the actor was trained on.
:func:`load_actor` (in :mod:`sb3_mprs.deploy.actor`, which does not import torch; re-exported
here) reads either format back as an :class:`ExportedActor`, with SB3's ``predict``, so it drops
in wherever a model did.  This module needs torch: it is the training side of the deployment.

Files are written atomically (a temporary file beside the target, then ``os.replace``): a reader
never sees a half-written actor.

.. note::
   With ``torch >= 2.9`` ``torch.onnx.export`` defaults to the ``torch.export`` ("dynamo")
   exporter, which needs the ``onnxscript`` package; without it the legacy TorchScript-based
   exporter (``dynamo=False``, deprecated by PyTorch) is used.  TorchScript itself is deprecated
   in recent PyTorch (``torch.jit.*`` emit ``DeprecationWarning``) but still works.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import importlib.util
import io
import json
import os
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch as th
from torch import nn

from sb3_mprs._files import atomic_write
from sb3_mprs._validation import check_choice
from sb3_mprs.deploy.actor import (
    FORMATS,
    INPUT_NAME,
    METADATA_KEY,
    METADATA_VERSION,
    OUTPUT_NAME,
    ExportedActor,
    argmax_actions,
    load_actor,
)
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.state import LocalLayout
from sb3_mprs.policies import CentralisedCriticPolicy
from sb3_mprs.torch_layers import KeyFlattenExtractor, MapEncoderExtractor

_EXPORTABLE = (KeyFlattenExtractor, MapEncoderExtractor)

__all__ = [
    "FORMATS",
    "METADATA_KEY",
    "ExportedActor",
    "LocalActor",
    "argmax_actions",
    "export_actor",
    "load_actor",
]


class LocalActor(nn.Module):
    """The actor of a :class:`~sb3_mprs.policies.CentralisedCriticPolicy`, alone: local observations to logits.

    The same computation as the policy's own acting path (``pi_features_extractor.encode`` of
    ``obs["local"]``, with its input normaliser and prior scores, ``mlp_extractor.forward_actor``,
    ``action_net``), on copies of its weights and statistics (on the CPU, float32, in eval mode,
    without gradients): later training does not change it.

    :param encoder: the actor's features extractor (:mod:`sb3_mprs.torch_layers`)
    :param policy_net: the actor MLP (``policy.mlp_extractor.policy_net``)
    :param action_net: the logits head (``policy.action_net``)
    """

    def __init__(self, encoder: nn.Module, policy_net: nn.Module, action_net: nn.Module) -> None:
        super().__init__()
        self.encoder = encoder
        self.policy_net = policy_net
        self.action_net = action_net

    def forward(self, local: th.Tensor) -> th.Tensor:
        """:param local: ``(B, L)`` float32
        :return: logits ``(B, n_actions)`` (unnormalised; the action distribution is their softmax)
        """
        return self.action_net(self.policy_net(self.encoder.encode(local)))  # type: ignore[operator]

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray | int, Any]:
        """SB3's ``predict``: greedy actions for numpy local observations ``(B, L)``, one ``(L,)``, or a dict.

        :return: int64 ``(B,)`` for a batch, a Python ``int`` for one observation; ``state``
        """
        if not deterministic:
            raise ValueError("LocalActor.predict supports deterministic=True only (the greedy action of the logits)")
        local = observation[INPUT_NAME] if isinstance(observation, dict) else observation
        batch = th.as_tensor(np.asarray(local, dtype=np.float32))
        single = batch.ndim == 1
        with th.inference_mode():
            actions = argmax_actions(self(batch.reshape(1, -1) if single else batch))
        return (int(actions[0]) if single else actions), state

    @classmethod
    def from_model(cls, model: Any) -> LocalActor:
        """Cut the actor out of an :class:`~sb3_mprs.MPRSPPO` model (or its policy).

        Checks, on a probe batch, that the result gives the policy's own action distribution.

        :param model: an SB3 algorithm whose ``policy`` is a
            :class:`~sb3_mprs.policies.CentralisedCriticPolicy`, or such a policy
        :raises TypeError: if the policy is not a ``CentralisedCriticPolicy`` or its action space
            is not ``Discrete``
        :raises ValueError: if the actor reads an observation entry other than ``"local"``
        """
        policy = _centralised_policy(model)
        obs_size, _ = _actor_dims(policy)
        actor = cls(
            copy.deepcopy(policy.pi_features_extractor),
            copy.deepcopy(policy.mlp_extractor.policy_net),
            copy.deepcopy(policy.action_net),
        )
        actor = actor.to("cpu", th.float32).eval().requires_grad_(False)
        _check_same_distribution(actor, policy, obs_size)
        return actor


def export_actor(
    model: Any,
    path: str | os.PathLike[str],
    format: str = "torchscript",
    *,
    config: SearchConfig | str | None = None,
    dynamo: bool | None = None,
    opset_version: int | None = None,
) -> Path:
    """Write the actor of ``model`` alone to ``path`` (atomically), as TorchScript or ONNX.

    >>> export_actor(model, "actor.onnx", format="onnx", config="field")
    >>> act = load_actor("actor.onnx")
    >>> act(local_batch)            # (B,) int64 actions

    :param model: an :class:`~sb3_mprs.MPRSPPO` (any SB3 algorithm whose policy is a
        :class:`~sb3_mprs.policies.CentralisedCriticPolicy`) or such a policy
    :param path: the file to write; its folder must exist; an existing file is replaced
    :param format: ``"torchscript"`` or ``"onnx"``
    :param config: the scenario (name or :class:`~sb3_mprs.envs.SearchConfig`) the actor was
        trained on, stored in the file so that a loader can check its observation layout; its
        local-observation size must match the policy's
    :param dynamo: ONNX only: use PyTorch's ``torch.export``-based exporter (True, needs
        ``onnxscript``) or the legacy TorchScript-based one (False); ``None``: the first if
        ``onnxscript`` is installed
    :param opset_version: ONNX only: the opset (``None``: the exporter's default)
    :return: ``path`` as a :class:`~pathlib.Path`
    :raises TypeError: see :meth:`LocalActor.from_model`
    :raises ValueError: an unknown ``format``, or a ``config`` whose layout does not fit the policy
    :raises ImportError: ONNX requested without the ``onnx`` package (``pip install sb3_mprs[deploy]``)
    """
    check_choice("format", format, FORMATS)
    obs_size, n_actions = _actor_dims(_centralised_policy(model))
    actor = LocalActor.from_model(model)
    metadata: dict[str, Any] = {
        "version": METADATA_VERSION,
        "format": format,
        "obs_size": obs_size,
        "n_actions": n_actions,
        "actor_key": "local",
        "config": None,
    }
    if config is not None:
        from sb3_mprs.envs.config import make_config

        cfg = make_config(config)
        expected = LocalLayout.from_config(cfg).size
        if expected != obs_size:
            raise ValueError(
                f"config ({cfg.n_uavs} UAVs, {cfg.grid_size}x{cfg.grid_size} cells, share_positions="
                f"{cfg.share_positions}, local_obs={cfg.local_obs!r}) has local observations of size {expected}, "
                f"but the policy's actor reads {obs_size} values; pass the scenario the model was trained on"
            )
        metadata["config"] = dataclasses.asdict(cfg)
    path = Path(path)
    example = th.zeros(2, obs_size, dtype=th.float32)
    if format == "torchscript":
        atomic_write(path, lambda tmp: _save_torchscript(actor, example, metadata, Path(tmp)), create_parents=False)
    else:
        atomic_write(
            path,
            lambda tmp: _save_onnx(actor, example, metadata, Path(tmp), dynamo, opset_version),
            create_parents=False,
        )
    return path


# ---------------------------------------------------------------------------- private
def _centralised_policy(model: Any) -> CentralisedCriticPolicy:
    policy = getattr(model, "policy", model)
    if not isinstance(policy, CentralisedCriticPolicy):
        raise TypeError(
            "export_actor needs an MPRSPPO model (or another SB3 algorithm) whose policy is a "
            f"CentralisedCriticPolicy, whose actor reads obs['local'] alone; got a policy of type "
            f"{type(policy).__name__}"
        )
    return policy


def _actor_dims(policy: CentralisedCriticPolicy) -> tuple[int, int]:
    """``(L, n_actions)`` after checking the actor reads ``"local"`` only and acts on ``Discrete``."""
    extractor = policy.pi_features_extractor
    if policy.actor_key != INPUT_NAME or not isinstance(extractor, _EXPORTABLE) or extractor.key != INPUT_NAME:
        key = getattr(extractor, "key", None)
        raise ValueError(
            f"export_actor exports actors that read obs[{INPUT_NAME!r}] alone, but this policy has "
            f"actor_key={policy.actor_key!r} and an actor extractor {type(extractor).__name__} (key={key!r}); "
            "train with actor_key='local' and one of sb3_mprs.torch_layers' extractors (KeyFlattenExtractor, "
            "MapEncoderExtractor)"
        )
    if not isinstance(policy.action_space, gymnasium.spaces.Discrete):
        raise TypeError(f"export_actor needs a Discrete action space, got {policy.action_space}")
    space = policy.observation_space[INPUT_NAME]  # type: ignore[index]
    return int(gymnasium.spaces.flatdim(space)), int(policy.action_space.n)


def _check_same_distribution(actor: LocalActor, policy: CentralisedCriticPolicy, obs_size: int) -> None:
    """The cut-out actor must give the policy's own action distribution (guards overridden hooks)."""
    probe = th.as_tensor(np.random.default_rng(0).random((8, obs_size), dtype=np.float32))
    with th.no_grad():
        mine = th.log_softmax(actor(probe), dim=-1)
        dist = policy.get_distribution({INPUT_NAME: probe.to(policy.device)})
        theirs = dist.distribution.logits.float().cpu()  # type: ignore[union-attr]
    if not th.allclose(mine, theirs, atol=1e-5, rtol=1e-5):
        raise RuntimeError(
            f"the actor cut out of {type(policy).__name__} does not reproduce its action distribution "
            f"(max |dlog p| = {float((mine - theirs).abs().max()):.3g}); was forward_actor or the action "
            "head overridden?"
        )


def _save_torchscript(actor: LocalActor, example: th.Tensor, metadata: dict[str, Any], tmp: Path) -> None:
    with th.no_grad():
        traced = th.jit.trace(actor, example)
    th.jit.save(traced, str(tmp), _extra_files={f"{METADATA_KEY}.json": json.dumps(metadata)})


def _save_onnx(
    actor: LocalActor,
    example: th.Tensor,
    metadata: dict[str, Any],
    tmp: Path,
    dynamo: bool | None,
    opset_version: int | None,
) -> None:
    if importlib.util.find_spec("onnx") is None:
        raise ImportError("ONNX export needs the 'onnx' package: pip install 'sb3_mprs[deploy]'")
    import onnx

    if dynamo is None:
        dynamo = importlib.util.find_spec("onnxscript") is not None
    kwargs: dict[str, Any] = {"input_names": [INPUT_NAME], "output_names": [OUTPUT_NAME], "dynamo": dynamo}
    if opset_version is not None:
        kwargs["opset_version"] = opset_version
    if dynamo:
        # one self-contained file (external data would be named after the temporary file)
        kwargs.update(
            dynamic_shapes={INPUT_NAME: {0: th.export.Dim("batch", min=1)}}, external_data=False, verbose=False
        )
    else:
        kwargs["dynamic_axes"] = {INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}}
    buffer = io.StringIO()
    with th.no_grad(), contextlib.redirect_stdout(buffer):  # the exporter prints its progress
        th.onnx.export(actor, (example,), str(tmp), **kwargs)
    proto = onnx.load(str(tmp))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(metadata)
    onnx.checker.check_model(proto)
    onnx.save(proto, str(tmp))
