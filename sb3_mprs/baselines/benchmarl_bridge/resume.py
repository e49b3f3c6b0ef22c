"""Resuming a BenchMARL run from its last checkpoint, so that a run killed part-way goes on instead of starting again.

BenchMARL checkpoints an experiment every ``checkpoint_interval`` frames (``ExperimentConfig``): its counters, the
losses' networks and target networks, and the collector's policy (QMIX's epsilon with it) and frame count. It does
not keep what a run needs beyond that to go on as it would have; :class:`ResumeState`, a BenchMARL ``Callback``,
adds it to every checkpoint and puts it back:

- the replay buffer (BenchMARL's own copy of it stays out, ``exclude_buffer_from_checkpoint=True``: it would copy
  the whole buffer in memory first);
- the optimisers' state (Adam's moments and step counts);
- the env copies: the batched engine (every copy's world and random generator) and the collector's carrier, the
  observation the next step acts on (with BenchMARL's running episode rewards);
- the global random states (torch's: exploration and the replay buffer's minibatches; numpy's; Python's);
- the evaluation schedule of :class:`~sb3_mprs.baselines.benchmarl_bridge.backend.PeriodicEvaluation` and, through
  ``hooks`` (``get_state()`` / ``set_state(state)``), the caller's own (the runner's evaluation rows);
- the training seconds so far, the versions that wrote it.

A resumed run is the uninterrupted run on the batched engine, bit for bit on CPU with one thread (tested: the final
networks, the evaluations). The collector's trajectory ids start again from 0 (a counter BenchMARL does not store:
they label trajectories, and training does not read them). The one-copy PettingZoo env path is not resumable (its
copies' state lives in TorchRL's ``SerialEnv``): checkpointing is refused there.

The checkpoint is one ``torch.save`` file, ``checkpoints/checkpoint_<frames>.pt`` in the experiment folder; the one
before it is deleted when the next is written, so a kill while one is written leaves the one before. It holds the
replay buffer at its whole capacity (TorchRL allocates the storage at its full size at the first batch: for QMIX on
4v6 at 3M agent-steps 13.6 GiB, :func:`~sb3_mprs.baselines.benchmarl_bridge.api.benchmarl_replay_bytes`), on disk,
twice while the next is written; it is loaded memory-mapped (:class:`ResumableExperiment`), so resuming needs no
second copy of the buffer in memory. The checkpoint written at the end of training, which
:func:`~sb3_mprs.baselines.benchmarl_bridge.reload.load` reloads the actor from, holds neither the buffer nor this
callback's state.
"""

from __future__ import annotations

import pickle
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from sb3_mprs._rng import global_rng_state, set_global_rng_state
from sb3_mprs._test_hooks import kill_after_checkpoint
from sb3_mprs.baselines.benchmarl_bridge.availability import missing_extra_message
from sb3_mprs.baselines.benchmarl_bridge.torchrl_env import SearchTorchEnv

try:
    from benchmarl.experiment import Experiment
    from benchmarl.experiment.callback import Callback
except Exception as err:  # an ImportError, or e.g. a torchvision built for another torch
    raise ImportError(missing_extra_message(f"{type(err).__name__}: {err}")) from err

KEY = "sb3_mprs"
"""The entry :class:`ResumeState` adds to BenchMARL's checkpoint."""
FORMAT = 1


class Hooks(Protocol):
    """The caller's state that a resumed run gets back (the runner's evaluation rows)."""

    def get_state(self) -> Any: ...

    def set_state(self, state: Any) -> None: ...


def versions() -> dict[str, str]:
    """The versions a checkpoint is resumed with only when they are the same."""
    import benchmarl
    import tensordict
    import torchrl

    from sb3_mprs._version import __version__

    return {
        "sb3_mprs": str(__version__),
        "benchmarl": str(benchmarl.__version__),
        "torchrl": str(torchrl.__version__),
        "tensordict": str(tensordict.__version__),
        "torch": str(torch.__version__),
        "numpy": str(np.__version__),
    }


def _frames(path: Path) -> tuple[int, str]:
    return int(path.stem.rsplit("_", 1)[-1]), str(path)


def checkpoints(save_dir: Path) -> list[Path]:
    """BenchMARL's checkpoints under ``save_dir`` (its experiment folders' ``checkpoints/``), oldest first."""
    return sorted(Path(save_dir).glob("*/checkpoints/checkpoint_*.pt"), key=_frames)


def interval_frames(checkpoint_every: int, n_uavs: int, frames_per_batch: int) -> int:
    """BenchMARL's ``checkpoint_interval`` for a checkpoint every ``checkpoint_every`` agent-steps: the frames rounded
    up to a whole number of collected batches (BenchMARL's rule), at least one batch."""
    frames = -(-int(checkpoint_every) // n_uavs)
    return max(1, -(-frames // frames_per_batch)) * frames_per_batch


class ResumableExperiment(Experiment):
    """BenchMARL's ``Experiment``, loading its ``restore_file`` memory-mapped (no second copy of the replay buffer),
    and putting a checkpoint's random states back where training goes on: ``run`` reseeds every generator from the
    experiment's seed (``seed_everything``) just before the collection loop."""

    pending_rng: dict[str, Any] | None = None
    """The random states :class:`ResumeState` read from the checkpoint, set at the start of the collection loop."""

    def _load_experiment(self) -> Experiment:
        loaded = torch.load(
            self.config.restore_file, map_location=self.config.restore_map_location, mmap=True, weights_only=False
        )
        self.load_state_dict(loaded)
        return self

    def _collection_loop(self) -> None:
        rng, self.pending_rng = self.pending_rng, None
        if rng is not None:
            set_global_rng_state(rng)
        super()._collection_loop()


class ResumeState(Callback):
    """Adds what a run needs to go on to each of BenchMARL's checkpoints, and puts it back (see the module docs).

    :param evaluator: the run's evaluation callback (``None``: none), whose schedule is kept
    :param hooks: the caller's state (``None``: none)
    :param final_frames: the budget in frames: to the checkpoint written then (the end's, which is only reloaded)
        nothing is added

    Unpickled from a run's ``config.pkl`` (BenchMARL pickles its callbacks there) it is inert: it neither adds
    nor restores anything, so reloading the actor is unaffected.
    """

    def __init__(self, evaluator: Any, hooks: Hooks | None, final_frames: int) -> None:
        super().__init__()
        self.evaluator = evaluator
        self.hooks = hooks
        self.final_frames = int(final_frames)
        self.active = True
        self.resumed_from: int | None = None
        """Frames of the checkpoint this run resumed from (``None``: it started from zero)."""
        self.earlier_seconds = 0.0
        """Training seconds of the earlier attempts, up to that checkpoint."""
        self._started = time.perf_counter()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.update(experiment=None, evaluator=None, hooks=None, active=False)
        return state

    def seconds_so_far(self) -> float:
        return self.earlier_seconds + time.perf_counter() - self._started

    def _engine_env(self) -> SearchTorchEnv:
        env = self.experiment.collector.env
        base = getattr(env, "base_env", env)
        if not isinstance(base, SearchTorchEnv):
            raise TypeError(f"a resumable run collects from a SearchTorchEnv, this one from {type(base).__name__}")
        return base

    def on_batch_collected(self, batch: Any) -> None:
        # the tests' kill (BenchMARL writes its checkpoints after every callback): once one is on disk
        if self.active and any(Path(self.experiment.folder_name).glob("checkpoints/*.pt")):
            kill_after_checkpoint()

    def on_state_dict(self, state_dict: dict[str, Any]) -> None:
        if not self.active:
            return
        exp = self.experiment
        if exp.total_frames >= self.final_frames:
            # the end's checkpoint is only reloaded (BenchMARL's reload loads it weights-only): nothing added
            return
        state_dict[KEY] = {
            "format": FORMAT,
            "versions": versions(),
            "optimizers": {g: {k: o.state_dict() for k, o in d.items()} for g, d in exp.optimizers.items()},
            "engine": pickle.dumps(self._engine_env().engine, protocol=pickle.HIGHEST_PROTOCOL),
            "carrier": exp.collector._carrier.clone(),
            "buffers": {group: _buffer_state(buffer) for group, buffer in exp.replay_buffers.items()},
            "evaluator": None if self.evaluator is None else self.evaluator.get_state(),
            "caller": None if self.hooks is None else self.hooks.get_state(),
            "seconds": self.seconds_so_far(),
            "rng": global_rng_state(),
        }
        # the checkpoint about to be written keeps the newest one before it until it is whole: a kill while it is
        # written leaves a cut file (refused on resuming) and the one before (resumed)
        done = sorted(Path(exp.folder_name).glob("checkpoints/checkpoint_*.pt"), key=_frames)
        for old in done[:-1]:
            old.unlink(missing_ok=True)

    def on_load_state_dict(self, state_dict: dict[str, Any]) -> None:
        if not self.active:
            return
        extra = state_dict[KEY]
        exp = self.experiment
        for group, optimizers in extra["optimizers"].items():
            for name, optimizer_state in optimizers.items():
                exp.optimizers[group][name].load_state_dict(optimizer_state)
        for group, saved in extra["buffers"].items():
            _load_buffer(exp.replay_buffers[group], saved)
        self._engine_env().engine = pickle.loads(extra["engine"])
        exp.collector._carrier = extra["carrier"].clone()
        if self.evaluator is not None:
            self.evaluator.set_state(extra["evaluator"])
        if self.hooks is not None:
            self.hooks.set_state(extra["caller"])
        self.resumed_from = int(exp.total_frames)
        self.earlier_seconds = float(extra["seconds"])
        self._started = time.perf_counter()
        if isinstance(exp, ResumableExperiment):  # set when training goes on, after run's reseeding
            exp.pending_rng = extra["rng"]


def _buffer_state(buffer: Any) -> dict[str, Any] | None:
    """A replay buffer's state, its storage as the storage's own tensors (``None``: empty).

    Not ``buffer.state_dict()``, which BenchMARL's checkpoints call and which copies the whole storage in memory
    first (a 13.6 GiB buffer would need 13.6 GiB more at each checkpoint); ``torch.save`` writes these tensors
    from where they are."""
    storage = buffer._storage
    if not len(buffer):
        return None
    data = storage._storage
    return {
        "leaves": {key: tensor for key, tensor in data.items(include_nested=True, leaves_only=True)},
        "batch_size": tuple(data.batch_size),
        "len": int(storage._len),
        "writer": buffer._writer.state_dict(),
        "sampler": buffer._sampler.state_dict(),
    }


def _load_buffer(buffer: Any, saved: dict[str, Any] | None) -> None:
    """Put back a replay buffer :func:`_buffer_state` saved: its filled rows copied out of the (memory-mapped)
    checkpoint into a storage of its own, the rest left unwritten, as TorchRL's lazy storage leaves it."""
    if saved is None:
        return
    from tensordict import TensorDict

    n = saved["len"]
    data = TensorDict(batch_size=saved["batch_size"])
    for key, tensor in saved["leaves"].items():
        fresh = torch.empty(tensor.shape, dtype=tensor.dtype)
        fresh[:n].copy_(tensor[:n])
        data.set(key, fresh)
    storage = buffer._storage
    storage._storage = data
    storage.initialized = True
    storage._len = n
    buffer._writer.load_state_dict(saved["writer"])
    buffer._sampler.load_state_dict(saved["sampler"])


def readable(path: Path) -> str | None:
    """Why the checkpoint ``path`` cannot resume a run (``None``: it can): unreadable, or of other versions."""
    try:
        state = torch.load(path, map_location="cpu", mmap=True, weights_only=False)
    except Exception as err:  # noqa: BLE001 - any unreadable file is refused, with why
        return f"it cannot be read ({type(err).__name__}: {err})"
    extra = state.get(KEY) if isinstance(state, dict) else None
    if not isinstance(extra, dict) or extra.get("format") != FORMAT:
        return "it holds no resumable state of this bridge"
    if extra.get("versions") != versions():
        return f"it was written with {extra.get('versions')}, this is {versions()}"
    return None


def on_disk(save_dir: Path, say: Callable[[str], None]) -> Path | None:
    """The newest checkpoint under ``save_dir`` that can resume its run; the others are deleted, each said."""
    found = checkpoints(save_dir)
    for path in reversed(found):
        reason = readable(path)
        if reason is None:
            for other in found:
                if other != path:
                    other.unlink(missing_ok=True)
            return path
        say(f"BenchMARL checkpoint {path} is not resumed: {reason}")
        path.unlink(missing_ok=True)
    return None
