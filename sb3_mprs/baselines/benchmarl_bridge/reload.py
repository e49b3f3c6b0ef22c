"""Reloading a ``train_benchmarl`` run's actor from its BenchMARL experiment folder: the body of ``load_benchmarl``.

Imports BenchMARL at its top, as :mod:`~sb3_mprs.baselines.benchmarl_bridge.backend` does (whose task and callback
classes BenchMARL unpickles from the run's ``config.pkl``).
"""

from __future__ import annotations

import contextlib
import copy
import io
import random
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch

from sb3_mprs.baselines.benchmarl_bridge.backend import Experiment, act
from sb3_mprs.baselines.benchmarl_bridge.budget import FrameBudget
from sb3_mprs.baselines.benchmarl_bridge.options import ALGORITHM_CONFIGS
from sb3_mprs.baselines.benchmarl_bridge.policy import BenchMARLPolicy
from sb3_mprs.envs.config import SearchConfig

_RELOAD_PATCH = {
    "sampling_device": "cpu",
    "train_device": "cpu",
    "buffer_device": "cpu",
    "restore_map_location": "cpu",
    "parallel_collection": False,
    "loggers": [],
    "create_json": False,
}


def _experiment_folder(save_dir: Path) -> Path:
    if (save_dir / "config.pkl").is_file():
        return save_dir
    inner = sorted(p.parent for p in save_dir.glob("*/config.pkl"))
    if len(inner) != 1:
        raise FileNotFoundError(
            f"{save_dir} is not a BenchMARL experiment folder (no config.pkl) and holds {len(inner)} of them, "
            f"expected exactly one; pass the experiment folder itself"
        )
    return inner[0]


def load(save_dir: Path) -> BenchMARLPolicy:
    """Reload the actor of a ``train_benchmarl`` run: the body of ``load_benchmarl``.

    BenchMARL rewrites ``config.pkl`` and opens its loggers in the experiment folder it reloads:
    this is done in a copy, so reloading leaves the run's files as they are (and works from a
    moved folder); the checkpoint is linked, not copied. BenchMARL also seeds torch, numpy and
    ``random`` globally, and builds env copies and a collector: the caller's random state is
    restored and the experiment closed.

    :param save_dir: the experiment folder, or a folder holding exactly one
    :return: the ``BenchMARLPolicy``, in eval mode
    :raises FileNotFoundError: no experiment folder or no checkpoint
    :raises ValueError: the run is of an algorithm the bridge does not run
    """
    folder = _experiment_folder(save_dir)
    checkpoints = sorted(folder.glob("checkpoints/checkpoint_*.pt"), key=lambda p: int(p.stem.split("_")[-1]))
    if not checkpoints:
        raise FileNotFoundError(f"no checkpoints/checkpoint_*.pt under {folder}: the run saved no checkpoint")
    # the legacy global generator is what BenchMARL's seed_everything reseeds
    numpy_state, python_state = np.random.get_state(), random.getstate()  # noqa: NPY002
    with tempfile.TemporaryDirectory(prefix="sb3_mprs_benchmarl_reload_") as tmp, torch.random.fork_rng():
        copy_dir = Path(tmp) / folder.name
        (copy_dir / "checkpoints").mkdir(parents=True)
        shutil.copy2(folder / "config.pkl", copy_dir / "config.pkl")
        restore = copy_dir / "checkpoints" / checkpoints[-1].name
        restore.symlink_to(checkpoints[-1].resolve())
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # its "Reloaded experiment ..." line
                experiment = Experiment.reload_from_file(
                    str(restore), experiment_patch={**_RELOAD_PATCH, "save_folder": tmp}
                )
            try:
                module = copy.deepcopy(experiment.policy).eval()
                total_frames = int(experiment.total_frames)
                on_policy = experiment.on_policy
                per_batch = int(experiment.config.collected_frames_per_batch(on_policy))
                n_envs = int(experiment.config.n_envs_per_worker(on_policy))
                config: SearchConfig = experiment.task.config["search"]
                algorithm_config = type(experiment.algorithm_config).__name__
            finally:
                experiment.close()
        finally:
            np.random.set_state(numpy_state)  # noqa: NPY002
            random.setstate(python_state)
    algorithms = {v: k for k, v in ALGORITHM_CONFIGS.items()}
    if algorithm_config not in algorithms:
        raise ValueError(
            f"{folder} holds a BenchMARL {algorithm_config} run; load_benchmarl reloads {sorted(algorithms)} only"
        )
    budget = FrameBudget(  # the requested count is not stored: the collected one stands in for it
        requested_agent_steps=total_frames * config.n_uavs,
        n_agents=config.n_uavs,
        frames_per_batch=per_batch,
        n_iters=total_frames // per_batch,
        n_envs=n_envs,
    )
    return BenchMARLPolicy(module, algorithms[algorithm_config], config, budget, save_dir=folder, act=act)
