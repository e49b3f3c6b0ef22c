"""Checks of a saved model file before it is loaded: that it reads, and that it fits the world it is to fly.

:func:`~sb3_mprs.experiments.methods.load_model` calls :func:`check_model` first, so a truncated or foreign
``model.zip``, or a model trained on another scenario, is a :class:`ModelFileError` that says what is wrong
and what to do rather than an error deep inside Stable-Baselines3:

- a file that is not a complete zip archive (a partly copied model), a zip that is not an SB3 model, an entry
  that fails its checksum, a ``data`` entry without a readable observation/action space;
- a model whose observation or action space differs from the world's, named with what it was trained on: the
  ``spec.json`` beside it (``sb3-mprs train`` and ``reproduce`` write one), else the scenarios whose sizes
  match its saved observation space.

Only the ``data`` entry is read, and of it the spaces; they are cloudpickled, so reading them unpickles
them, as loading does (check only files you trust).  The command line (:mod:`sb3_mprs.cli`) reports a
:class:`ModelFileError` as a usage error.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

from sb3_mprs.envs.config import SearchConfig


class ModelFileError(ValueError):
    """A model file that cannot be read as an SB3 model, or whose spaces do not fit the world asked for."""


def model_spaces(config: SearchConfig) -> tuple[Any, Any]:
    """The observation and action space of one UAV of ``config`` (what a model of that world was trained on)."""
    from sb3_mprs.envs import UAVSearchEnv

    env = UAVSearchEnv(config)
    agent = env.possible_agents[0]
    return env.observation_space(agent), env.action_space(agent)


def _sizes(space: Any) -> tuple[Any, Any]:
    """``(local size, state size)`` of an observation space (a Box counts as its local part only)."""
    if hasattr(space, "spaces") and "local" in space.spaces:
        state = space.spaces.get("state")
        return space.spaces["local"].shape, None if state is None else state.shape
    return getattr(space, "shape", None), None


def read_model_spaces(path: Path) -> tuple[Any, Any]:
    """The observation and action spaces saved in an SB3 model zip (:class:`ModelFileError` for a bad file).

    :param path: the model zip
    :return: ``(observation_space, action_space)``
    """
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            # the archive found starts after leading bytes: its end was cut off, and what zipfile found is
            # the archive inside one of its entries (policy.pth is a zip too)
            if "data" not in names and min((i.header_offset for i in archive.infolist()), default=0) > 0:
                raise zipfile.BadZipFile("its end is missing")
            damaged = archive.testzip()
            data = archive.read("data").decode() if "data" in names else None
    except (zipfile.BadZipFile, OSError, EOFError, UnicodeDecodeError) as err:
        raise ModelFileError(
            f"{path} is not a complete zip archive ({err}): a truncated or partly copied model? copy "
            f"it again, or retrain it (sb3-mprs train)"
        ) from err
    if data is None or "policy.pth" not in names:
        raise ModelFileError(
            f"{path} is a zip archive but not a Stable-Baselines3 model (it holds {names[:4]}, not 'data' "
            f"and 'policy.pth'); give the model.zip that sb3-mprs train or reproduce wrote"
        )
    if damaged is not None:
        raise ModelFileError(f"{path} is damaged: its entry {damaged!r} fails its checksum; copy it again")
    from stable_baselines3.common.save_util import json_to_data

    try:
        saved = json_to_data(data)
        return saved["observation_space"], saved["action_space"]
    except Exception as err:  # noqa: BLE001 - a corrupt or foreign 'data' entry
        raise ModelFileError(
            f"{path} has no readable observation/action space ({type(err).__name__}: {err}); give the "
            f"model.zip that sb3-mprs train or reproduce wrote"
        ) from err


def _recorded_world(path: Path) -> str | None:
    """``"2v3 --env grid_size=6"`` from the ``spec.json`` beside a model (train and reproduce write one)."""
    spec_file = path.parent / "spec.json"
    try:
        spec = json.loads(spec_file.read_text())
        text = str(spec["scenario"])
        overrides = spec.get("env_overrides") or {}
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if overrides:
        text += " --env " + " ".join(f"{k}={json.dumps(v)}" for k, v in sorted(overrides.items()))
    return text


def _matching_worlds(local: Any, state: Any) -> list[str]:
    """The scenarios (with a ``grid_size``, when the default does not fit) whose UAVs see ``local``/``state`` sizes."""
    from sb3_mprs.envs import SCENARIOS, make_config

    found = []
    for name in SCENARIOS:
        default = make_config(name)
        for grid in [default.grid_size, *(g for g in range(3, 65) if g != default.grid_size)]:
            config = default if grid == default.grid_size else make_config(name, grid_size=grid)
            sizes = _sizes(model_spaces(config)[0])
            if sizes[0] == local and (state is None or sizes[1] == state):
                found.append(name if grid == default.grid_size else f"{name} --env grid_size={grid}")
                break
    return found


def check_model(path: str | Path, config: SearchConfig | None = None, world: str = "the given config") -> None:
    """:class:`ModelFileError` unless the SB3 model at ``path`` reads and (given ``config``) fits the world ``config``.

    :param path: the model zip
    :param config: the world it is to fly in (``None``: check only that the file reads)
    :param world: how the message names that world (the command line: ``"scenario 2v3 --env grid_size=6"``)
    """
    path = Path(path)
    obs_space, action_space = read_model_spaces(path)
    if config is None:
        return
    want_obs, want_action = model_spaces(config)
    local, state = _sizes(obs_space)
    need_local, need_state = _sizes(want_obs)
    if local == need_local and (state is None or state == need_state) and action_space == want_action:
        return
    if local != need_local or (state is not None and state != need_state):
        have = f"{_size(local)}" + ("" if state is None else f" (state {_size(state)})")
        need = f"{_size(need_local)}" + ("" if state is None else f" (state {_size(need_state)})")
        what = f"local observation size {have}; {world} needs {need}"
    else:
        what = f"action space {action_space}; {world} needs {want_action}"
    recorded = _recorded_world(path)
    if recorded is not None:
        raise ModelFileError(
            f"{path} was trained on {recorded} (its {path.parent / 'spec.json'}) with {what}; run it "
            f"with --scenario {recorded}"
        )
    candidates = _matching_worlds(local, state)
    if candidates:
        hint = (
            f"its sizes match {' or '.join(candidates)} (inferred from the model's observation space: no "
            f"spec.json beside it); run it with --scenario {candidates[0]}"
        )
    else:
        hint = (
            "no scenario matches those sizes (its world is not recorded: no spec.json beside it); give the "
            "--scenario and --env it was trained with"
        )
    raise ModelFileError(f"{path} does not fit: it has {what}; {hint}")


def _size(shape: Any) -> str:
    return "x".join(str(n) for n in shape) if isinstance(shape, tuple) else str(shape)
