"""Checks of a saved model file before it is loaded: that it reads, and that it fits the world it is to fly.

:func:`~sb3_mprs.experiments.methods.load_model` calls :func:`check_model` first, so a truncated or foreign
``model.zip``, a model of another algorithm or policy, or a model trained on another scenario, is a
:class:`ModelFileError` that says what is wrong and what to do rather than an error deep inside
Stable-Baselines3 (or, worse, no error and figures that mean nothing):

- a file that is not a complete zip archive (a partly copied model), a zip that is not an SB3 model, an entry
  that fails its checksum, a ``data`` entry without a readable observation/action space;
- an SB3 model that MPRSPPO did not save (a plain ``PPO`` trained on the same world: SB3 loads it as an
  MPRSPPO without a word), or an MPRSPPO model whose policy is not a
  :class:`~sb3_mprs.policies.CentralisedCriticPolicy` (the evaluations fly a model on ``obs["local"]`` with
  ``obs["state"]`` zeroed, which only that policy's actor is made for);
- a model whose observation or action space differs from the world's, named with what it was trained on: the
  ``spec.json`` beside it (``sb3-mprs train`` and ``reproduce`` write one), else the scenarios whose sizes
  match its saved observation space.

Only the ``data`` entry is read (its spaces, its policy class, which attributes it holds); it is
cloudpickled, so reading it unpickles it, as loading does (check only files you trust).  The command line
(:mod:`sb3_mprs.cli`) reports a :class:`ModelFileError` as a usage error.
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
    saved = read_model_data(path)
    return saved["observation_space"], saved["action_space"]


def read_model_data(path: Path) -> dict[str, Any]:
    """The ``data`` entry of an SB3 model zip, decoded, with its spaces (:class:`ModelFileError` for a bad file).

    :param path: the model zip
    :return: the saved attributes (``observation_space``, ``action_space``, ``policy_class``...)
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
        if not {"observation_space", "action_space"} <= saved.keys():
            raise KeyError("no 'observation_space' and 'action_space'")
        return saved
    except Exception as err:  # noqa: BLE001 - a corrupt or foreign 'data' entry
        raise ModelFileError(
            f"{path} has no readable observation/action space ({type(err).__name__}: {err}); give the "
            f"model.zip that sb3-mprs train or reproduce wrote"
        ) from err


def _recorded_world(path: Path) -> tuple[str, SearchConfig] | None:
    """The world the ``spec.json`` beside a model records (train and reproduce write one): its command-line text
    (``"2v3 --env grid_size=6"``) and its config; ``None`` when there is none, or it does not read as a spec."""
    from sb3_mprs.envs import make_config

    try:
        spec = json.loads((path.parent / "spec.json").read_text())
        text = str(spec["scenario"])
        overrides = spec.get("env_overrides") or {}
        config = make_config(text, **overrides)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if overrides:
        text += " --env " + " ".join(f"{k}={json.dumps(v)}" for k, v in sorted(overrides.items()))
    return text, config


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


def check_algorithm(path: Path, saved: dict[str, Any]) -> None:
    """:class:`ModelFileError` unless the decoded ``data`` of the zip at ``path`` is an MPRSPPO model with a
    :class:`~sb3_mprs.policies.CentralisedCriticPolicy` (or a subclass): what the evaluations fly.

    :param path: the model zip, for the message
    :param saved: its ``data`` (:func:`read_model_data`)
    """
    from sb3_mprs.mprs_ppo import saving
    from sb3_mprs.policies import CentralisedCriticPolicy

    policy = saved.get("policy_class")
    name = policy.__qualname__ if isinstance(policy, type) else "none readable"
    what = saving.not_mprs_ppo(saved, name)
    if what is not None:
        raise ModelFileError(
            f"{path} is not an MPRSPPO model: it is {what}; expected an MPRSPPO model with a CentralisedCriticPolicy "
            f"(what sb3-mprs train writes): train one, or score this one with the class that saved it"
        )
    if not (isinstance(policy, type) and issubclass(policy, CentralisedCriticPolicy)):
        module = policy.__module__ if isinstance(policy, type) else "?"
        raise ModelFileError(
            f"{path} is an MPRSPPO model with policy {name} (module {module}), not a CentralisedCriticPolicy: the "
            f"evaluations give a model the UAVs' local observations alone (obs['state'] zeroed), which only a "
            f"CentralisedCriticPolicy's actor is made for; train it with MPRSPPO('MlpPolicy', ...) as sb3-mprs "
            f"train does"
        )


def check_model(path: str | Path, config: SearchConfig | None = None, world: str = "the given config") -> None:
    """:class:`ModelFileError` unless the SB3 model at ``path`` reads, is an MPRSPPO model with a
    :class:`~sb3_mprs.policies.CentralisedCriticPolicy` (:func:`check_algorithm`) and (given ``config``) fits
    the world ``config``.

    :param path: the model zip
    :param config: the world it is to fly in (``None``: check only that the file reads)
    :param world: how the message names that world (the command line: ``"scenario 2v3 --env grid_size=6"``)
    """
    path = Path(path)
    saved = read_model_data(path)
    check_algorithm(path, saved)
    obs_space, action_space = saved["observation_space"], saved["action_space"]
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
    found = _recorded_world(path)
    recorded = None
    if found is not None and world not in (found[0], f"scenario {found[0]}"):
        rec_local, rec_state = _sizes(model_spaces(found[1])[0])
        if local == rec_local and (state is None or state == rec_state):  # else another run's spec.json, or edited
            recorded = found[0]
    if recorded is not None:
        raise ModelFileError(
            f"{path} was trained on {recorded} (its {path.parent / 'spec.json'}) with {what}; run it "
            f"with --scenario {recorded}"
        )
    candidates = _matching_worlds(local, state)
    spec_file = path.parent / "spec.json"
    why = "no spec.json beside it" if not spec_file.exists() else f"{spec_file} does not record this model's world"
    if candidates:
        hint = (
            f"its sizes match {' or '.join(candidates)} (inferred from the model's observation space: {why}); run "
            f"it with --scenario {candidates[0]}"
        )
    else:
        hint = (
            f"no scenario matches those sizes (its world is not recorded: {why}); give the --scenario and --env it "
            f"was trained with"
        )
    raise ModelFileError(f"{path} does not fit: it has {what}; {hint}")


def _size(shape: Any) -> str:
    return "x".join(str(n) for n in shape) if isinstance(shape, tuple) else str(shape)
