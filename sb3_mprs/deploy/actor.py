"""Loading and running an exported actor: :func:`load_actor` and :class:`ExportedActor` (no torch for ONNX).

An actor written by :func:`sb3_mprs.deploy.export_actor` is a small module
``local (B, L) float32 -> logits (B, n_actions)`` holding a JSON record (:data:`METADATA_KEY`):
the observation size, the number of actions and, when given, the
:class:`~sb3_mprs.envs.SearchConfig` it was trained on.  :func:`load_actor` reads either format
back as an :class:`ExportedActor`, a :class:`~sb3_mprs.rollout.Policy` (SB3's ``predict``), so it
drops in wherever a model did (:func:`sb3_mprs.evaluate`, :class:`~sb3_mprs.deploy.SearchMission`).

This module imports NumPy only: an ONNX actor runs with ``onnxruntime`` alone, on a machine
without torch; a TorchScript actor imports torch when it is loaded.
"""

from __future__ import annotations

import importlib.util
import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mprs._validation import check_choice, check_int
from sb3_mprs.envs.config import SearchConfig

__all__ = [
    "FORMATS",
    "INPUT_NAME",
    "METADATA_KEY",
    "METADATA_VERSION",
    "OUTPUT_NAME",
    "ExportedActor",
    "argmax_actions",
    "load_actor",
]

FORMATS = ("torchscript", "onnx")
METADATA_KEY = "sb3_mprs_actor"
"""Name of the JSON record in an exported file (TorchScript extra file / ONNX metadata property)."""
METADATA_VERSION = 1
INPUT_NAME = "local"
OUTPUT_NAME = "logits"


def argmax_actions(logits: Any) -> np.ndarray:
    """Deterministic actions from logits: the index of the largest logit (the first one on ties).

    :param logits: ``(B, n_actions)`` (or ``(n_actions,)``), a NumPy array or a torch tensor
    :return: int64 ``(B,)`` (or a 0-d array)
    """
    if hasattr(logits, "detach"):  # a torch tensor, without importing torch
        logits = logits.detach().cpu().numpy()
    return np.asarray(logits).argmax(axis=-1).astype(np.int64)


class ExportedActor:
    """A loaded actor with SB3's ``predict`` (a :class:`~sb3_mprs.rollout.Policy`): local observations to actions.

    Built by :func:`load_actor`.  Inputs are local observations ``(B, L)`` or one ``(L,)`` (any
    float dtype; cast to float32), or a dict with a ``"local"`` entry (other entries, such as the
    zeroed ``"state"`` of :func:`sb3_mprs.rollout.policy_observation`, are ignored).

    :param run: the backend: float32 ``(B, L)`` -> logits ``(B, n_actions)``
    :param metadata: the file's :data:`METADATA_KEY` record
    :param path: where it was loaded from
    """

    def __init__(self, run: Callable[[np.ndarray], np.ndarray], metadata: dict[str, Any], path: Path) -> None:
        self._run = run
        self.metadata = metadata
        self.path = path
        self.format: str = metadata["format"]
        self.obs_size: int = int(metadata["obs_size"])
        self.n_actions: int = int(metadata["n_actions"])

    @property
    def config(self) -> SearchConfig | None:
        """The :class:`~sb3_mprs.envs.SearchConfig` recorded at export, if any."""
        cfg = self.metadata.get("config")
        return None if cfg is None else SearchConfig.from_dict(cfg)

    def logits(self, local: np.ndarray | dict[str, np.ndarray]) -> np.ndarray:
        """Logits ``(B, n_actions)`` float32 for a batch ``(B, L)`` (``(1, n_actions)`` for one ``(L,)``)."""
        batch, _ = self._batch(local)
        return self._run(batch)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray | int, Any]:
        """SB3's ``predict``: greedy actions (``deterministic`` must be True) and ``state`` unchanged.

        :return: int64 ``(B,)`` for a batch, a Python ``int`` for one observation; ``state``
        :raises ValueError: ``deterministic=False`` (the actor has no sampling), a wrong shape, or NaN / inf in an
            observation (naming the rows)
        :raises KeyError: a dict without ``"local"``
        """
        if not deterministic:
            raise ValueError("ExportedActor.predict supports deterministic=True only (the greedy action of the logits)")
        batch, single = self._batch(observation)
        actions = argmax_actions(self._run(batch))
        return (int(actions[0]) if single else actions), state

    def __call__(self, local: np.ndarray | dict[str, np.ndarray]) -> np.ndarray:
        """Thin alias of :meth:`predict` kept for scripts: int64 ``(B,)`` for a batch, ``(1,)`` for one ``(L,)``."""
        batch, _ = self._batch(local)
        actions, _ = self.predict(batch)
        return np.asarray(actions)

    def _batch(self, local: np.ndarray | dict[str, np.ndarray]) -> tuple[np.ndarray, bool]:
        if isinstance(local, dict):
            if INPUT_NAME not in local:
                raise KeyError(f"observation dict needs a {INPUT_NAME!r} entry, got keys {sorted(local)}")
            local = local[INPUT_NAME]
        array = np.asarray(local)
        if array.ndim not in (1, 2) or array.shape[-1] != self.obs_size:
            raise ValueError(
                f"local observations must have shape ({self.obs_size},) or (B, {self.obs_size}), got {array.shape}"
            )
        single = array.ndim == 1
        batch = np.ascontiguousarray(array.reshape(-1, self.obs_size), dtype=np.float32)
        if not np.isfinite(batch).all():  # the argmax of NaN logits is action 0, taken without a word
            rows = np.flatnonzero(~np.isfinite(batch).all(axis=1)).tolist()
            more = " ..." if len(rows) > 10 else ""
            where = "it holds" if single else f"row(s) {rows[:10]}{more} of {len(batch)} hold"
            raise ValueError(
                f"local observations must be finite: {where} NaN or inf (the actor would act on them without a word)"
            )
        return batch, single

    def __repr__(self) -> str:
        return (
            f"ExportedActor(format={self.format!r}, obs_size={self.obs_size}, n_actions={self.n_actions}, "
            f"path={str(self.path)!r})"
        )


def load_actor(
    path: str | os.PathLike[str], *, format: str | None = None, num_threads: int | None = None
) -> ExportedActor:
    """Load an actor written by :func:`~sb3_mprs.deploy.export_actor`.

    An ONNX file needs ``onnxruntime`` only (not torch); a TorchScript file needs torch.

    :param path: the file
    :param format: ``"torchscript"`` or ``"onnx"``; ``None``: detected from the content (a
        TorchScript file is a zip archive)
    :param num_threads: ONNX only: threads of the onnxruntime session (``None``: onnxruntime's
        default).  TorchScript runs on torch's process-wide pool: set ``torch.set_num_threads``
    :return: an :class:`ExportedActor`
    :raises FileNotFoundError: no such file
    :raises TypeError: a ``num_threads`` that is not an int
    :raises ValueError: an unknown ``format``, ``num_threads < 1``, a file without the
        :data:`METADATA_KEY` record, or a zip that is no TorchScript actor (an SB3 model zip, named as one)
    :raises ImportError: an ONNX file without ``onnxruntime`` installed (or TorchScript without torch)
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no exported actor at {str(path)!r}")
    is_zip = zipfile.is_zipfile(path)
    if is_zip:
        _check_not_a_model_zip(path)
    if format is None:
        format = "torchscript" if is_zip else "onnx"
    check_choice("format", format, FORMATS)
    check_int("num_threads", num_threads, 1, allow_none=True)
    if format == "torchscript":
        run, raw = _load_torchscript(path)
    else:
        run, raw = _load_onnx(path, num_threads)
    if raw is None:
        raise ValueError(f"{str(path)!r} has no {METADATA_KEY!r} record: it was not written by sb3_mprs export_actor")
    return ExportedActor(run, json.loads(raw), path)


def _check_not_a_model_zip(path: Path) -> None:
    """``ValueError`` for a zip that is a Stable-Baselines3 model (``data`` and ``policy.pth`` at its root), or any
    zip that is not TorchScript's (whose entries sit in one folder), where torch failed naming no file."""
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    if {"data", "policy.pth"} <= set(names):
        raise ValueError(
            f"{str(path)!r} is a Stable-Baselines3 model zip (MPRSPPO.save's), not an exported actor: load it with "
            f"MPRSPPO.load, or write an actor with sb3_mprs.deploy.export_actor(model, 'actor.onnx')"
        )
    if not names or any("/" not in name for name in names):
        raise ValueError(
            f"{str(path)!r} is a zip archive but not a TorchScript actor (entries {names[:5]}): give a file written "
            f"by sb3_mprs.deploy.export_actor"
        )


def _load_torchscript(path: Path) -> tuple[Callable[[np.ndarray], np.ndarray], str | None]:
    import torch as th

    extra = {f"{METADATA_KEY}.json": ""}
    module = th.jit.load(str(path), map_location="cpu", _extra_files=extra)
    module.eval()
    raw = extra[f"{METADATA_KEY}.json"]
    raw_text = raw.decode() if isinstance(raw, bytes) else raw

    def run(batch: np.ndarray) -> np.ndarray:
        with th.inference_mode():
            return module(th.from_numpy(batch)).numpy()

    return run, (raw_text or None)


def _load_onnx(path: Path, num_threads: int | None) -> tuple[Callable[[np.ndarray], np.ndarray], str | None]:
    if importlib.util.find_spec("onnxruntime") is None:
        raise ImportError(f"loading the ONNX actor {str(path)!r} needs onnxruntime: pip install 'sb3_mprs[deploy]'")
    import onnxruntime as ort

    options = ort.SessionOptions()
    if num_threads is not None:
        options.intra_op_num_threads = num_threads
        options.inter_op_num_threads = num_threads
    session = ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])
    raw = session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)

    def run(batch: np.ndarray) -> np.ndarray:
        return session.run([OUTPUT_NAME], {INPUT_NAME: batch})[0]

    return run, raw
