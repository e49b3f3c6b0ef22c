"""Checkpoints of a learned run, so that a run killed part-way resumes where its last checkpoint left it.

A learned run (:data:`~sb3_mprs.experiments.methods.LEARNED`) working in ``runs/<run_id>.partial/``
writes ``checkpoints/ckpt-<agent-steps>.pkl`` there every ``checkpoint_every`` agent-steps
(:class:`CheckpointCallback`).  When the runner next claims the run (its owner died: its lock is stale),
it keeps the ``.partial`` folder and the run goes on from its newest checkpoint (:func:`find`,
:meth:`Resumed.restore`) instead of from zero.  The checkpoints are deleted before the folder is
renamed to ``runs/<run_id>`` (:func:`clear`), so a finished run holds none; ``done.json`` records the
agent-steps each attempt resumed from (``resumed_from``), and its ``seconds`` the whole run's: each checkpoint
holds the training time so far, which a resume carries on (:func:`record_resume`, :func:`earlier_seconds`).

When
----
At a rollout boundary (SB3's ``on_rollout_start``: after the previous PPO update and, since the
callback comes after :class:`~sb3_mprs.experiments.callbacks.PeriodicEvalCallback`, after this
boundary's evaluation), the first boundary at or past each multiple of ``checkpoint_every``, never at
0 nor after the last rollout.  The default (:func:`default_every`) is a twentieth of the budget rounded
up to a multiple of ``eval_every``, so checkpoints fall on evaluation points.  Each is written
atomically (a temporary file moved onto its name); the :data:`KEEP` newest are kept.

What a checkpoint holds
-----------------------
Everything the rest of the run depends on:

- the model as SB3's ``save`` writes it: policy (PopArt statistics included) and optimiser state,
  the counters (``num_timesteps``, ``_n_updates``, ``_episode_num``), the schedules and
  :class:`~sb3_mprs.MPRSPPO`'s fusion state;
- the training VecEnv, pickled: every copy's world and RNG stream (pickled with the observation, so
  the two stay one consistent state);
- SB3's rollout state: ``_last_obs``, ``_last_episode_starts``, ``ep_info_buffer``,
  ``ep_success_buffer``;
- the shaping potentials of the current states (:meth:`~sb3_mprs.MPRSPPO.potential_cache`), put
  back against the restored ``_last_obs`` (:meth:`~sb3_mprs.MPRSPPO.set_potential_cache`);
- the evaluation callback's rows and schedule, the checkpoint schedule, the logger's pending
  records (the last update's ``train/*``, this boundary's ``eval/*``) and ``progress.csv`` so far;
- the global random states SB3 draws from: numpy's (minibatch permutations in
  ``RolloutBuffer.get``), torch's (action sampling; CUDA's too when initialised) and Python's.

Resuming loads the model, restores the rest (the random states last) and calls
``learn(budget - num_timesteps, reset_num_timesteps=False)``: SB3 then neither resets the env nor
the counters, and its ``_total_timesteps`` (and so the progress schedules) is the budget, as in the
uninterrupted run.  The resumed run's rows, model and trajectory are the uninterrupted run's, bit for
bit on CPU (``tests/test_resume.py``).  What differs: ``progress.csv``'s wall times and
``time/iterations`` (counted from the resume; its rows before the checkpoint are kept), and a run
with TensorBoard gets a second events file.  The merged ``progress.csv`` stays plain in the
``.partial`` folder; the runner compresses it once the run has finished (:mod:`.progress_log`).

A checkpoint of another spec, format or version of sb3_mprs / SB3 / torch / numpy is not resumed
(a warning says why): the run starts again from zero.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import pickle
import platform
import re
import shutil
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_mprs._files import atomic_write
from sb3_mprs._rng import global_rng_state, set_global_rng_state
from sb3_mprs._test_hooks import KILL_AFTER_ENV as KILL_AFTER_ENV
from sb3_mprs._test_hooks import kill_after_checkpoint
from sb3_mprs._validation import check_int
from sb3_mprs.experiments import progress_log
from sb3_mprs.experiments.storage import atomic_write_json, atomic_write_text, is_run_time

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

    from sb3_mprs.experiments.callbacks import PeriodicEvalCallback
    from sb3_mprs.mprs_ppo import MPRSPPO

FOLDER = "checkpoints"
"""Folder of a run's checkpoints, in its ``.partial`` folder."""
KEEP = 2
"""Checkpoints kept (the newest); older ones are deleted once a new one is written."""
PER_RUN = 20
"""The default interval is the budget over this, rounded up to a multiple of ``eval_every``."""
FORMAT = 1
"""Version of the checkpoint's content; a checkpoint of another format is not resumed."""
RESUMED = "resumed.json"
"""File (in :data:`FOLDER`) listing the agent-steps each attempt of the run resumed from."""
EARLIER = "earlier_seconds.json"
"""In the checkpoint folder of a resumed run: the training seconds of its earlier attempts, up to the checkpoint
the last resume started from (``null`` where that checkpoint predates the record)."""
PROGRESS = progress_log.PLAIN
"""SB3's CSV log in the run folder (kept across resumes; compressed once the run has finished, :mod:`.progress_log`)."""
_NAME = re.compile(r"ckpt-(\d{12})\.pkl")


class CheckpointedRun(Protocol):
    """What a checkpoint reads of its run: a :class:`~sb3_mprs.experiments.spec.run.RunSpec` is one (the id and
    the spec it records, the budget and the evaluation interval its schedule follows).

    A protocol rather than the class: the kinds of :mod:`~sb3_mprs.experiments.methods`, which the specs import,
    write the checkpoints.
    """

    @property
    def run_id(self) -> str: ...
    @property
    def budget(self) -> int: ...
    @property
    def eval_every(self) -> int: ...
    def to_dict(self) -> dict[str, Any]: ...


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """One checkpoint file of a run.

    :param path: the file (``checkpoints/ckpt-<agent-steps>.pkl``)
    :param timesteps: the agent-steps it was taken at
    """

    path: Path
    timesteps: int


# ------------------------------------------------------------------------------ schedule and files
def default_every(spec: CheckpointedRun, per_run: int = PER_RUN) -> int:
    """Default agent-steps between checkpoints: ``budget / per_run``, rounded up to a multiple of ``eval_every``."""
    every = max(1, -(-spec.budget // per_run))
    if spec.eval_every > 0:
        every = -(-every // spec.eval_every) * spec.eval_every
    return every


def resolve_every(spec: CheckpointedRun, every: int | None, per_run: int = PER_RUN) -> int:
    """``every`` checked (agent-steps, ``0``: no checkpoints), or :func:`default_every` for ``None``."""
    if every is None:
        return default_every(spec, per_run)
    return int(check_int("checkpoint_every", every, 0) or 0)


def folder(directory: str | os.PathLike) -> Path:
    """The checkpoints' folder of the run folder ``directory``."""
    return Path(directory) / FOLDER


def listing(directory: str | os.PathLike) -> list[Checkpoint]:
    """The checkpoints of the run folder ``directory``, oldest first (temporary files left out)."""
    found = []
    base = folder(directory)
    if base.is_dir():
        for path in base.iterdir():
            match = _NAME.fullmatch(path.name)
            if match is not None:
                found.append(Checkpoint(path, int(match.group(1))))
    return sorted(found, key=lambda c: c.timesteps)


def latest(directory: str | os.PathLike) -> Checkpoint | None:
    """The newest checkpoint of the run folder ``directory`` (``None``: none)."""
    found = listing(directory)
    return found[-1] if found else None


def resumed_from(directory: str | os.PathLike) -> list[int]:
    """The agent-steps each attempt of the run in ``directory`` resumed from, in order (``[]``: never resumed)."""
    from sb3_mprs.experiments.storage import DamagedFileError, read_json

    path = folder(directory) / RESUMED
    if not path.is_file():
        return []
    data = read_json(path, todo="delete it (the run then reads as never resumed)")
    if not isinstance(data, list) or not all(isinstance(t, int) and not isinstance(t, bool) for t in data):
        raise DamagedFileError(path, f"is not a list of agent-step counts: {data!r}", "delete it")
    return list(data)


def record_resume(directory: str | os.PathLike, timesteps: int, seconds: float | None) -> None:
    """Record in the run folder ``directory`` that an attempt resumed from ``timesteps`` agent-steps, after
    ``seconds`` of earlier attempts (``None``: unknown); what ``done.json``'s ``resumed_from`` and ``seconds`` read.
    A BenchMARL run records its resumes here too."""
    folder(directory).mkdir(parents=True, exist_ok=True)
    atomic_write_json(folder(directory) / RESUMED, [*resumed_from(directory), int(timesteps)])
    atomic_write_json(folder(directory) / EARLIER, seconds)


def earlier_seconds(directory: str | os.PathLike) -> float | None:
    """Seconds the earlier attempts of the run in ``directory`` count for: ``0.0`` if it never resumed, ``None``
    where the checkpoint it resumed from predates this record (its time is unknown)."""
    from sb3_mprs.experiments.storage import DamagedFileError, read_json

    path = folder(directory) / EARLIER
    if not path.is_file():
        return None if resumed_from(directory) else 0.0
    data = read_json(path, todo="delete it (the run's time then counts its last attempt only)")
    if data is not None and not is_run_time(data):
        raise DamagedFileError(path, f"is not a number of seconds >= 0 or null: {data!r}", "delete it")
    return None if data is None else float(data)


def clear(directory: str | os.PathLike) -> None:
    """Delete the checkpoints of the run folder ``directory`` (before it is renamed to a finished run)."""
    shutil.rmtree(folder(directory), ignore_errors=True)


def versions() -> dict[str, str]:
    """The versions a run depends on: sb3_mprs, Stable-Baselines3, torch, numpy and Python (``major.minor``).

    A checkpoint records them and is resumed only under the same ones (to give the same run); a finished run's
    ``done.json`` records them too.
    """
    import stable_baselines3
    import torch

    from sb3_mprs._version import __version__

    return {
        "sb3_mprs": __version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": ".".join(platform.python_version_tuple()[:2]),
    }


def merge_csv(earlier: str, later: str) -> str:
    """CSV text of ``earlier``'s rows then ``later``'s, under the union of their columns (missing cells empty)."""
    parts = [list(csv.DictReader(io.StringIO(text))) for text in (earlier, later) if text.strip()]
    fields: list[str] = []
    for text in (earlier, later):
        for name in next(csv.reader(io.StringIO(text)), []):
            if name not in fields:
                fields.append(name)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for rows in parts:
        writer.writerows(rows)
    return buffer.getvalue()


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except FileNotFoundError:
        return ""


# ------------------------------------------------------------------------------ writing
class CheckpointCallback(BaseCallback):
    """Write a checkpoint of the run at the first rollout boundary at or past each multiple of ``every``.

    Put it after the :class:`~sb3_mprs.experiments.callbacks.PeriodicEvalCallback` in ``learn``'s
    callbacks, so a checkpoint taken at an evaluation point holds that evaluation's row.

    :param directory: the run folder (checkpoints go to its :data:`FOLDER`)
    :param spec: the run (recorded, checked on resuming)
    :param every: agent-steps between checkpoints (``0``: none)
    :param evaluator: the run's evaluation callback, whose rows and schedule are saved
    :param keep: checkpoints kept, the newest
    :param verbose: verbosity
    """

    model: MPRSPPO

    def __init__(
        self,
        directory: str | os.PathLike,
        spec: CheckpointedRun,
        every: int,
        evaluator: PeriodicEvalCallback,
        keep: int = KEEP,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.directory = Path(directory)
        self.spec = spec
        self.every = int(check_int("checkpoint_every", every, 0) or 0)
        self.keep = int(check_int("keep", keep, 1) or 1)
        self.evaluator = evaluator
        self.written: list[Checkpoint] = []
        """The checkpoints this callback wrote, in order."""
        self._next = self.every
        self._earlier_progress = ""  # progress.csv rows of the attempts before this one (a resumed run)
        self._started = time.perf_counter()
        self._earlier_seconds: float | None = 0.0  # the earlier attempts' time up to the resumed checkpoint

    def seconds_so_far(self) -> float | None:
        """The run's training seconds so far: the earlier attempts' (up to the checkpoint this one resumed from)
        plus this attempt's since the callback was made (``None`` where the earlier time is unknown)."""
        if self._earlier_seconds is None:
            return None
        return self._earlier_seconds + time.perf_counter() - self._started

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.every == 0 or self.num_timesteps < self._next:
            return
        while self._next <= self.num_timesteps:
            self._next += self.every
        self.save()
        kill_after_checkpoint()

    def progress_so_far(self) -> str:
        """``progress.csv`` of the whole run so far: earlier attempts' rows, then this attempt's."""
        return merge_csv(self._earlier_progress, _read_text(self.directory / PROGRESS))

    def save(self) -> Checkpoint:
        """Write a checkpoint of the model's current state now (atomically), then prune the older ones."""
        model = self.model
        model_zip = io.BytesIO()
        model.save(model_zip)
        cache = model.potential_cache()
        state = {
            "format": FORMAT,
            "run_id": self.spec.run_id,
            "spec": self.spec.to_dict(),
            "versions": versions(),
            "timesteps": int(model.num_timesteps),
            "model": model_zip.getvalue(),
            # one pickle for the env and SB3's observation: any array they share stays shared
            "env": model.get_env(),
            "last_obs": model._last_obs,
            "last_episode_starts": model._last_episode_starts,
            "last_original_obs": model._last_original_obs,
            "ep_info_buffer": model.ep_info_buffer,
            "ep_success_buffer": model.ep_success_buffer,
            "shaping_fused": None if cache is None or cache.obs is not model._last_obs else cache.fused,
            "evaluator": self.evaluator.get_state(),
            "next_checkpoint": self._next,
            "logger": {
                "values": dict(model.logger.name_to_value),
                "counts": dict(model.logger.name_to_count),
                "excluded": dict(model.logger.name_to_excluded),
            },
            "progress": self.progress_so_far(),
            "seconds": self.seconds_so_far(),
            "rng": global_rng_state(),
        }
        path = folder(self.directory) / f"ckpt-{int(model.num_timesteps):012d}.pkl"

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)

        atomic_write(path, write)
        checkpoint = Checkpoint(path, int(model.num_timesteps))
        self.written.append(checkpoint)
        for old in listing(self.directory)[: -self.keep]:
            old.path.unlink(missing_ok=True)
        if self.verbose:
            print(f"checkpoint at {checkpoint.timesteps} agent-steps: {path}")
        return checkpoint


# ------------------------------------------------------------------------------ resuming
class Resumed:
    """A checkpoint read back, to continue its run.

    :param checkpoint: the file it was read from
    :param state: its content
    """

    def __init__(self, checkpoint: Checkpoint, state: dict[str, Any]) -> None:
        self.checkpoint = checkpoint
        self.state = state

    @property
    def timesteps(self) -> int:
        """Agent-steps the run had done at the checkpoint."""
        return int(self.state["timesteps"])

    @property
    def env(self) -> VecEnv:
        """The training VecEnv as it was at the checkpoint."""
        env: VecEnv = self.state["env"]
        return env

    def load_model(self, device: str = "auto") -> MPRSPPO:
        """The model as it was at the checkpoint, on :attr:`env` (not reset)."""
        from sb3_mprs.mprs_ppo import MPRSPPO

        model = MPRSPPO.load(io.BytesIO(self.state["model"]), env=None, device=device)
        model.set_env(self.env, force_reset=False)
        return model

    def restore(self, model: MPRSPPO, evaluator: PeriodicEvalCallback, checkpointer: CheckpointCallback) -> None:
        """Put the rest of the checkpoint back: SB3's rollout state, the callbacks', the logger's, the RNGs.

        Call it last before ``learn(budget - num_timesteps, reset_num_timesteps=False)``, after the
        model's logger is set: loading a model reseeds the global generators, which this restores.
        It also records the resume in :data:`RESUMED`, and the earlier attempts' time in :data:`EARLIER`.
        """
        from sb3_mprs.shaping.callback import PotentialCache

        state = self.state
        model._last_obs = state["last_obs"]
        model._last_episode_starts = state["last_episode_starts"]
        model._last_original_obs = state["last_original_obs"]
        model.ep_info_buffer = state["ep_info_buffer"]
        model.ep_success_buffer = state["ep_success_buffer"]
        fused = state["shaping_fused"]
        model.set_potential_cache(None if fused is None else PotentialCache(obs=model._last_obs, fused=fused))  # type: ignore[arg-type]
        evaluator.set_state(state["evaluator"])
        checkpointer._next = int(state["next_checkpoint"])
        checkpointer._earlier_progress = state["progress"]
        seconds: Any = state.get("seconds")  # absent from the checkpoints written before it was recorded
        checkpointer._earlier_seconds = float(seconds) if is_run_time(seconds) else None
        logger = model.logger
        logger.name_to_value.update(state["logger"]["values"])
        logger.name_to_count.update(state["logger"]["counts"])
        logger.name_to_excluded.update(state["logger"]["excluded"])
        record_resume(checkpointer.directory, self.timesteps, checkpointer._earlier_seconds)
        set_global_rng_state(state["rng"])

    def finish(self, checkpointer: CheckpointCallback) -> None:
        """After training (the logger closed): ``progress.csv`` gets the earlier attempts' rows back."""
        atomic_write_text(checkpointer.directory / PROGRESS, checkpointer.progress_so_far())


def _mismatch(state: Any, spec: CheckpointedRun) -> str | None:
    """Why a checkpoint's content cannot resume ``spec`` (``None``: it can)."""
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        return f"it is not a checkpoint of format {FORMAT}"
    if state.get("spec") != spec.to_dict():
        return "it records another spec"
    if state.get("versions") != versions():
        return f"it was written with {state.get('versions')}, this is {versions()}"
    return None


def find(directory: str | os.PathLike, spec: CheckpointedRun) -> Resumed | None:
    """The newest checkpoint in the run folder ``directory`` that can resume ``spec``, read back (``None``: none).

    A checkpoint that cannot be read or records another spec, format or versions is skipped with a
    warning (an older one may still do).
    """
    for checkpoint in reversed(listing(directory)):
        try:
            with open(checkpoint.path, "rb") as fh:
                state = pickle.load(fh)
        except Exception as err:  # noqa: BLE001 - any unreadable file is skipped, with why
            warnings.warn(
                f"checkpoint {checkpoint.path} cannot be read ({type(err).__name__}: {err}); not resuming from it",
                stacklevel=2,
            )
            continue
        reason = _mismatch(state, spec)
        if reason is not None:
            warnings.warn(f"checkpoint {checkpoint.path} is not resumed: {reason}", stacklevel=2)
            continue
        return Resumed(checkpoint, state)
    return None
