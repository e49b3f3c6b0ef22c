"""The model files of :class:`~sb3_mprs.MPRSPPO`: saved atomically, and told apart from other SB3 models on load.

- :func:`save_zip`: ``MPRSPPO.save`` to a path writes a temporary file beside the target, fsyncs it and moves it
  onto the target in one ``os.replace`` (:func:`~sb3_mprs._files.atomic_write`): a save that fails part-way (a
  full disk, a kill) leaves the previous file as it was and no temporary file behind.  The target is named
  as SB3 names it (:func:`zip_path`: ``".zip"`` appended to a name without a suffix).
- :func:`check_saved_by_mprs_ppo`: ``MPRSPPO.load`` refuses, in one line, a zip that SB3 could load but that
  another algorithm saved (a plain ``PPO`` trained on the same world loads without an error, and would fly
  as an MPRSPPO).  An MPRSPPO zip is told by what only MPRSPPO saves, :data:`MPRSPPO_KEYS`, read from the
  JSON of the zip's ``data`` entry without unpickling anything.
- :func:`weights_mismatch`: ``MPRSPPO.load`` loads the weights strictly (:data:`STRICT_WEIGHTS`): a
  ``policy.pth`` whose tensors do not fit the policy is a :class:`ModelWeightsError` naming what is missing,
  unexpected or of another shape.  SB3's own load retries such a file without ``exact_match`` (a patch for
  zips of SB3 < 1.7) after a warning, and the model flies on its initial, untrained weights.

No torch import at module level; Stable-Baselines3's ``json_to_data`` only to name the policy class of a refused zip.
"""

from __future__ import annotations

import io
import json
import pathlib
import warnings
import zipfile
from collections.abc import Callable, Mapping
from contextvars import ContextVar
from typing import Any

from sb3_mprs._files import atomic_write

MPRSPPO_KEYS = ("shaping", "fusion_state")
"""Attributes every MPRSPPO zip holds in its ``data`` (the shaping config and the fusion weights' state), and no
other algorithm's: how :func:`check_saved_by_mprs_ppo` tells an MPRSPPO zip."""

PathOrFile = str | pathlib.Path | io.BufferedIOBase


def zip_path(path: str | pathlib.Path) -> pathlib.Path:
    """The file SB3's ``save(path)`` writes: ``path``, with ``".zip"`` appended when it has no suffix.

    A target that is a folder is an error (SB3's ``open_path`` saves to ``<target>_2`` instead, with a warning,
    so a caller that then reads ``<target>`` finds no model, or an old one).

    :raises ValueError: an empty path (``''``, which is ``'.'`` as a path: SB3 wrote ``..zip``)
    :raises IsADirectoryError: the target is a folder, naming it
    """
    if isinstance(path, str) and not path.strip():
        raise ValueError(f"cannot save the model to {path!r}: the path is empty; give a file path (model.zip)")
    target = pathlib.Path(path)
    if target.name in ("", ".", ".."):  # '.', '/', '..': SB3 would write '..zip' or '...zip' inside it
        raise IsADirectoryError(f"cannot save the model to {str(path)!r}: it is a folder; give a file path")
    if target.suffix == "":
        target = pathlib.Path(f"{target}.zip")
    if target.is_dir():
        raise IsADirectoryError(
            f"cannot save the model to {target}: it is a folder; give a file path (SB3 would save to {target}_2)"
        )
    return target


def save_zip(save: Callable[[Any], None], path: PathOrFile) -> None:
    """``save(path)`` (SB3's ``save``), atomically when ``path`` is a file path.

    :param save: writes the model to the path or file object it is given
    :param path: a file path (``str`` or ``pathlib.Path``; see :func:`zip_path`) or an open binary file object,
        which ``save`` writes into as SB3 does (the caller owns it: e.g. the checkpoints' in-memory copy)
    """
    if isinstance(path, (str, pathlib.Path)):
        # the temporary name ends in ".tmp": SB3 appends no ".zip" to it
        atomic_write(zip_path(path), save)
    else:
        save(path)


def _load_path(path: str | pathlib.Path) -> pathlib.Path:
    """The file SB3's ``load(path)`` reads: ``path``, else ``path + ".zip"`` when only that exists."""
    target = pathlib.Path(path)
    with_suffix = pathlib.Path(f"{target}.zip")
    return with_suffix if not target.exists() and with_suffix.exists() else target


def read_data_json(path: PathOrFile) -> dict[str, Any] | None:
    """The JSON object of an SB3 zip's ``data`` entry, nothing unpickled; ``None`` when there is none to read.

    A file object is read from where it stands and left there.

    :param path: the zip (a path, as SB3's ``load`` takes it, or a binary file object)
    :return: the top-level mapping (pickled values stay base64 text), or ``None`` for a file that is not a zip,
        has no ``data`` entry or whose ``data`` is not a JSON object (SB3's own load then says what is wrong)
    """
    try:
        if isinstance(path, (str, pathlib.Path)):
            with zipfile.ZipFile(_load_path(path)) as archive:
                text = archive.read("data")
        else:
            start = path.tell()
            try:
                with zipfile.ZipFile(path) as archive:
                    text = archive.read("data")
            finally:
                path.seek(start)
        data = json.loads(text)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError):
        return None
    return data if isinstance(data, dict) else None


def policy_name(data: dict[str, Any]) -> str:
    """The policy class a zip's ``data`` JSON names (``"MultiInputActorCriticPolicy"``), unpickled to name it.

    :param data: from :func:`read_data_json`
    :return: the class's name, or its module and ``"(does not import here)"`` when it cannot be unpickled
    """
    entry = data.get("policy_class")
    if not isinstance(entry, dict):
        return "none recorded"
    from stable_baselines3.common.save_util import json_to_data

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SB3 warns for an object it cannot unpickle
            policy = json_to_data(json.dumps({"policy_class": entry})).get("policy_class")
    except Exception:  # noqa: BLE001 - a class that no longer imports, a damaged pickle
        policy = None
    if isinstance(policy, type):
        return policy.__qualname__
    return f"a class of module {entry.get('__module__', '?')!r} (does not import here)"


def algorithm_guess(data: dict[str, Any]) -> str:
    """Which SB3 algorithm saved a zip, judged by the attributes only it saves (SB3 records no algorithm name)."""
    if all(key in data for key in MPRSPPO_KEYS):
        return "MPRSPPO"
    if "clip_range" in data:
        return "PPO"
    if "buffer_size" in data or "replay_buffer_class" in data:
        return "an off-policy algorithm (DQN, SAC, TD3, ...)"
    if "n_steps" in data:
        return "A2C"
    return "another algorithm"


def not_mprs_ppo(data: dict[str, Any], policy: str | None = None) -> str | None:
    """What a zip whose ``data`` is ``data`` is, when MPRSPPO did not save it (``None`` when it did).

    :param data: the zip's ``data``, as JSON (:func:`read_data_json`) or decoded (its keys are the same)
    :param policy: the policy class's name (default: :func:`policy_name` of the JSON)
    """
    if all(key in data for key in MPRSPPO_KEYS):
        return None
    return (
        f"a Stable-Baselines3 model of {algorithm_guess(data)} with policy {policy or policy_name(data)} (its "
        f"data has no {' or '.join(repr(k) for k in MPRSPPO_KEYS)}, which every MPRSPPO model saves)"
    )


def check_saved_by_mprs_ppo(path: PathOrFile) -> None:
    """``ValueError`` unless the SB3 zip at ``path`` was saved by MPRSPPO (a file SB3 cannot read passes: its
    ``load`` says why).

    :param path: the zip, as ``MPRSPPO.load`` takes it
    :raises ValueError: in one line: the file, what it is, what was expected and what to do
    """
    if isinstance(path, (str, pathlib.Path)) and _load_path(path).is_file():
        file = _load_path(path)
        if not zipfile.is_zipfile(file):  # SB3 would fail with a bare "No data found in the saved file"
            raise ValueError(
                f"{file} is not a complete zip archive ({file.stat().st_size} bytes: cut short, or another kind of "
                f"file); give a model.zip that MPRSPPO.save wrote"
            )
        with zipfile.ZipFile(file) as archive:
            if "data" not in archive.namelist():
                raise ValueError(
                    f"{file} is not a complete SB3 model zip: it has no 'data' entry (cut short, or another zip); "
                    f"give a model.zip that MPRSPPO.save wrote"
                )
    data = read_data_json(path)
    what = None if data is None else not_mprs_ppo(data)
    if what is None:
        return
    name = str(_load_path(path)) if isinstance(path, (str, pathlib.Path)) else f"the {type(path).__name__} given"
    raise ValueError(
        f"{name} was not saved by MPRSPPO: it is {what}; MPRSPPO.load expects a zip that MPRSPPO.save wrote. "
        f"Load it with the class that saved it (e.g. stable_baselines3.PPO.load), or train an MPRSPPO model"
    )


STRICT_WEIGHTS: ContextVar[bool] = ContextVar("sb3_mprs_strict_weights", default=False)
"""Set by ``MPRSPPO.load`` while SB3 loads a zip: ``MPRSPPO.set_parameters`` then checks that the weights fit
(:func:`weights_mismatch`) whatever ``exact_match`` it is given; a direct call keeps SB3's semantics."""


class ModelWeightsError(ValueError):
    """A model zip whose saved weights (``policy.pth``) do not fit its policy."""


class WeightsMismatch(Exception):  # noqa: N818 - internal: carries the text out of SB3's load
    """Raised inside SB3's ``load``: neither a ``RuntimeError`` nor a ``ValueError``, which that load catches
    to retry leniently; ``MPRSPPO.load`` turns it into a :class:`ModelWeightsError`."""


def _listed(names: list[str], limit: int = 4) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "") if names else "none"


def weights_mismatch(model: Any, params: Mapping[str, Any]) -> str | None:
    """How the saved ``params`` (SB3's ``{"policy": state_dict, "policy.optimizer": ...}``) do not fit ``model``.

    :param model: the SB3 model being loaded
    :param params: the state dicts read from its zip
    :return: ``"missing: ..., unexpected: ..."`` (and tensors of another shape), or ``None`` when they fit
    """
    import torch

    needed = list(model._get_torch_save_params()[0])
    missing = [f"{name} (all of it)" for name in needed if name not in params]
    unexpected: list[str] = []
    shapes: list[str] = []
    for name, state in params.items():
        attr: Any = model
        try:
            for part in name.split("."):
                attr = getattr(attr, part)
        except AttributeError:
            unexpected.append(f"{name} (all of it)")
            continue
        if not isinstance(attr, torch.nn.Module):
            continue  # an optimizer: SB3 cannot tell its keys either, and loads it as it is
        if not isinstance(state, Mapping):
            unexpected.append(f"{name} ({type(state).__name__}, not a state dict)")
            continue
        own = attr.state_dict()
        missing += [f"{name}.{key}" for key in own if key not in state]
        unexpected += [f"{name}.{key}" for key in state if key not in own]
        for key, value in state.items():
            have, want = tuple(getattr(value, "shape", ())), tuple(own[key].shape) if key in own else None
            if want is not None and have != want:
                shapes.append(f"{name}.{key} {list(have)} for {list(want)}")
    if not (missing or unexpected or shapes):
        return None
    text = f"missing: {_listed(missing)}, unexpected: {_listed(unexpected)}"
    return text + (f", of another shape: {_listed(shapes)}" if shapes else "")
