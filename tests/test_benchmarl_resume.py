"""Resuming a BenchMARL run from its checkpoint: the same networks and rows as the run in one go, by the bridge and
through the runner (a process killed with SIGKILL after a checkpoint, then the run claimed again)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch

from sb3_mprs.baselines import benchmarl_bridge as bb
from sb3_mprs.evaluation import evaluate
from sb3_mprs.experiments import checkpoint, run_dir, run_one
from sb3_mprs.experiments import runner as runner_mod
from sb3_mprs.experiments.spec import RunSpec

pytestmark = [
    pytest.mark.skipif(not bb.benchmarl_available(), reason="BenchMARL extra not installed"),
    pytest.mark.xdist_group("benchmarl"),
]
torch.set_num_threads(1)
if bb.benchmarl_available():
    from benchmarl.experiment.callback import Callback
else:  # the tests are skipped
    Callback = object

WORLD = {"grid_size": 7, "max_steps": 50}
BATCH = {"off_policy_collected_frames_per_batch": 200, "on_policy_collected_frames_per_batch": 200}
EXPERIMENT = {"off_policy_n_optimizer_steps": 5, "on_policy_n_minibatch_iters": 2, "off_policy_train_batch_size": 64}
TINY: dict[str, Any] = {
    "agent_steps": 2000,  # 1000 frames of 2 UAVs: five batches of 200
    "seed": 0,
    "experiment_overrides": {**BATCH, **EXPERIMENT},
    "model_overrides": {"num_cells": [32, 32]},
    "eval_every": 400,
    **WORLD,
}


class _Rows:
    def __init__(self) -> None:
        self.rows: list[Any] = []

    def get_state(self) -> list[Any]:
        return list(self.rows)

    def set_state(self, state: list[Any]) -> None:
        self.rows = list(state)


class _Kill(Callback):
    """Stops training (as a kill would) at the batch that brings it to ``frames``."""

    def __init__(self, frames: int) -> None:
        super().__init__()
        self.frames = frames

    def on_batch_collected(self, batch: Any) -> None:
        if self.experiment.total_frames == self.frames:
            raise KeyboardInterrupt("stopped")


def _train(algorithm: str, save: Path | None, every: int, stop_at: int | None = None):
    rows = _Rows()
    resumed: list[tuple[int, float]] = []

    def on_eval(policy: Any, agent_steps: int) -> None:
        rows.rows.append((agent_steps, evaluate(policy, "2v3", n_episodes=3, seed=0, **WORLD).episodes))

    policy = bb.train_benchmarl(
        algorithm,
        "2v3",
        save_dir=save,
        checkpoint_every=every,
        resume_hooks=rows if every else None,
        on_eval=on_eval,
        on_resume=lambda frames, seconds: resumed.append((frames, seconds)),
        callbacks=[_Kill(stop_at)] if stop_at else [],
        **TINY,
    )
    return policy, rows.rows, resumed


def _weights(policy: bb.BenchMARLPolicy) -> dict[str, torch.Tensor]:
    return {k: v for k, v in policy.module.state_dict().items() if isinstance(v, torch.Tensor)}


@pytest.mark.parametrize("algorithm", bb.BENCHMARL_ALGORITHMS)
def test_a_run_stopped_after_a_checkpoint_resumes_to_the_same_networks_and_rows(algorithm, tmp_path):
    whole, whole_rows, _ = _train(algorithm, None, 0)  # no checkpoints at all
    with pytest.raises(KeyboardInterrupt):
        _train(algorithm, tmp_path, 400, stop_at=800)  # checkpoints at 200, 400 and 600 frames, stopped at 800
    left = sorted(p.name for p in tmp_path.glob("*/checkpoints/*.pt"))
    assert left == ["checkpoint_400.pt", "checkpoint_600.pt"]  # the newest, and the one before it
    resumed, rows, told = _train(algorithm, tmp_path, 400)
    assert [frames for frames, _ in told] == [600] and told[0][1] > 0
    first, again = _weights(whole), _weights(resumed)
    assert first.keys() == again.keys() and all(torch.equal(first[k], again[k]) for k in first)
    assert [t for t, _ in rows] == [0, 400, 800, 1200, 1600, 2000] and rows == whole_rows
    # the checkpoints with the buffer are gone; the end's stays, and reloads the same actor
    assert sorted(p.name for p in tmp_path.glob("*/checkpoints/*.pt")) == ["checkpoint_1000.pt"]
    reloaded = _weights(bb.load_benchmarl(tmp_path))
    assert all(torch.equal(reloaded[k], again[k]) for k in again)


def test_a_checkpoint_that_cannot_be_read_is_passed_over_for_the_one_before(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        _train("qmix", tmp_path, 400, stop_at=800)
    newest = sorted(tmp_path.glob("*/checkpoints/*.pt"))[-1]
    newest.write_bytes(newest.read_bytes()[:1000])  # cut, as a kill while it was written leaves it
    with pytest.warns(UserWarning, match=r"checkpoint_600.pt is not resumed: it cannot be read"):
        _, _, told = _train("qmix", tmp_path, 400)
    assert [frames for frames, _ in told] == [400]


def test_checkpoints_need_a_folder_and_the_batched_env():
    with pytest.raises(ValueError, match=r"checkpoint_every=400 needs a save_dir and env_backend='batched'"):
        bb.train_benchmarl("qmix", "2v3", checkpoint_every=400, **TINY)
    with pytest.raises(ValueError, match=r"got save_dir='x', env_backend='pettingzoo'"):
        bb.train_benchmarl("qmix", "2v3", save_dir="x", checkpoint_every=400, env_backend="pettingzoo", **TINY)
    with pytest.raises(ValueError, match=r"checkpoint_every must be an int in \[0, inf\), got -1"):
        bb.train_benchmarl("qmix", "2v3", checkpoint_every=-1, **TINY)
    with pytest.raises(TypeError, match=r"resume_hooks.get_state must be callable"):
        bb.train_benchmarl("qmix", "2v3", resume_hooks=object(), **TINY)


SPEC = RunSpec(
    method="qmix",
    scenario="2v3",
    seed=0,
    budget=2000,
    eval_every=400,
    eval_episodes=2,
    n_envs=2,
    env_overrides=WORLD,
    algo_overrides={},
    benchmarl_overrides={**BATCH, **EXPERIMENT},
    benchmarl_model_overrides={"num_cells": [32, 32]},
)

_TRAIN = """
import json, sys
import torch
torch.set_num_threads(1)
from sb3_mprs.experiments import run_one
from sb3_mprs.experiments.spec import RunSpec
run_one(RunSpec.from_dict(json.loads(sys.argv[1])), sys.argv[2], checkpoint_every=int(sys.argv[3]))
"""


def test_the_runner_resumes_a_killed_benchmarl_run_to_the_same_results(tmp_path, monkeypatch):
    whole = tmp_path / "whole"
    rows = run_one(SPEC, whole, checkpoint_every=400)
    marker = json.loads((run_dir(whole, SPEC) / "done.json").read_text())
    assert marker["resumed_from"] == [] and marker["earlier_seconds"] == 0.0
    killed = tmp_path / "killed"
    out = tmp_path / "out"
    env = {**__import__("os").environ, checkpoint.KILL_AFTER_ENV: str(killed)}
    proc = subprocess.run(
        [sys.executable, "-c", _TRAIN, json.dumps(SPEC.to_dict()), str(out), "400"], env=env, capture_output=True
    )
    assert proc.returncode == -9 and killed.exists(), proc.stderr[-2000:]
    staging = run_dir(out, SPEC).with_name(SPEC.run_id + runner_mod.PARTIAL_SUFFIX)
    assert SPEC.method_info.kind.has_checkpoint(staging) and not run_dir(out, SPEC).exists()
    assert run_one(SPEC, out, checkpoint_every=400) == rows  # claims the dead run's lock and resumes
    final = run_dir(out, SPEC)
    assert (final / "results.csv").read_bytes() == (run_dir(whole, SPEC) / "results.csv").read_bytes()
    marker = json.loads((final / "done.json").read_text())
    assert marker["resumed_from"] == [400] and marker["earlier_seconds"] > 0  # 200 frames of 2 UAVs
    assert not staging.exists() and not (final / checkpoint.FOLDER).exists()
    assert sorted(p.name for p in final.glob("benchmarl/*/checkpoints/*")) == ["checkpoint_1000.pt"]
    assert len(list(final.glob("benchmarl/*/config.pkl"))) == 1
