"""The local backend starts a BenchMARL run only while the replay buffers of the runs in training fit together."""

from __future__ import annotations

import pytest

from sb3_mprs.baselines import benchmarl_bridge as bb
from sb3_mprs.baselines.benchmarl_bridge.budget import frame_budget, replay_frame_bytes
from sb3_mprs.envs import UAVSearchEnv
from sb3_mprs.experiments import experiment, run_experiment
from sb3_mprs.experiments.runner import grid, memory
from sb3_mprs.experiments.spec import RunSpec

GIB = 2**30

requires_benchmarl = pytest.mark.skipif(
    not bb.benchmarl_available(), reason="BenchMARL extra not installed (pip install sb3_mprs[benchmarl])"
)


def _run(method: str = "qmix", seed: int = 0, **changes) -> RunSpec:
    values = {"method": method, "scenario": "2v3", "seed": seed, "budget": 6000, "eval_every": 3000, "eval_episodes": 2}
    return RunSpec(**{**values, **changes})


def test_next_run_starts_what_fits_and_lets_small_runs_pass_a_waiting_one():
    a, b, sb3 = _run(seed=0), _run(seed=1), _run("none", seed=0)
    need = {a.run_id: 6 * GIB, b.run_id: 6 * GIB}
    limit = 10 * GIB
    assert memory.next_run([], [], need, limit) is None
    assert memory.next_run([a, b], [], need, limit) == 0  # nothing runs: the first starts
    assert memory.next_run([b], [a.run_id], need, limit) is None  # 12 GiB > 10: b waits
    assert memory.next_run([b, sb3], [a.run_id], need, limit) == 1  # the SB3 run goes first
    assert memory.next_run([b], [a.run_id], need, 12 * GIB) == 0  # exactly at the limit fits
    assert memory.next_run([b], [a.run_id], need, None) == 0  # no limit known
    # a run too large for the limit alone still starts alone, and a bufferless run still starts beside it
    assert memory.next_run([a], [], {a.run_id: 20 * GIB}, limit) == 0
    assert memory.next_run([sb3], [a.run_id], {a.run_id: 20 * GIB}, limit) == 0


def test_the_wait_line_names_the_run_its_buffer_and_the_limit():
    a, b = _run(seed=0), _run(seed=1)
    line = memory.wait_line(b, [a.run_id], {a.run_id: 6 * GIB, b.run_id: 7 * GIB}, 10 * GIB)
    assert line.startswith(f"{b.run_id} waits for memory: its replay buffer needs 7.0 GiB")
    assert f"6.0 GiB ({a.run_id})" in line and "over 10.0 GiB" in line


@requires_benchmarl
def test_replay_bytes_are_the_off_policy_runs_full_buffers():
    qmix, masac, sb3 = _run("qmix"), _run("masac"), _run("none")
    observed = _run("masac", seed=1, benchmarl_task_overrides={"critic_input": "observations"})
    need = memory.replay_bytes([qmix, masac, sb3, observed])
    assert set(need) == {qmix.run_id, masac.run_id, observed.run_id}  # the SB3 run has no replay buffer
    assert bb.benchmarl_replay_bytes("mappo", "2v3", 6000) == 0  # on-policy: one batch at a time
    frames = frame_budget(6000, 2).frames  # BenchMARL's defaults: 6000 frames per batch, 10 copies; 1e6 > frames
    config = qmix.search_config()
    world = UAVSearchEnv(config)
    local = bb.LocalObservationEnv(world).observation_space(world.possible_agents[0]).shape[0]
    state = world.state_space.shape[0]
    assert need[qmix.run_id] == frames * replay_frame_bytes(2, local, state)
    assert need[observed.run_id] == frames * replay_frame_bytes(2, local, 0)
    assert need[observed.run_id] < need[masac.run_id]
    # a buffer size override is what the run would hold
    small = _run("qmix", seed=2, benchmarl_overrides={"off_policy_memory_size": 1000})
    assert memory.replay_bytes([small])[small.run_id] == 1000 * replay_frame_bytes(2, local, state)


def test_a_run_that_does_not_fit_waits_for_the_one_in_training(tmp_path, monkeypatch):
    spec = experiment(
        "table3",
        methods=("random", "scanline"),
        seeds=(0,),
        scenarios=("2v3",),
        budget=2048,
        eval_every=1024,
        eval_episodes=2,
        env_overrides={"grid_size": 6},
    )
    runs = list(spec.runs())
    fake = {run.run_id: 6 * GIB for run in runs}  # as if both were QMIX runs of 6 GiB
    monkeypatch.setattr(grid, "replay_bytes", lambda todo: {r.run_id: fake[r.run_id] for r in todo})
    monkeypatch.setattr(grid, "memory_limit", lambda: 10 * GIB)
    lines: list[str] = []
    result = run_experiment(spec, tmp_path, workers=2, progress=False, on_wait=lines.append)
    assert sorted(result.executed) == sorted(r.run_id for r in runs)
    assert len(lines) == 1 and " waits for memory: its replay buffer needs 6.0 GiB" in lines[0]
    waiting = lines[0].split(" ")[0]
    assert waiting in fake and waiting != runs[0].run_id  # the first queued run started, the other waited
    # with room for both, nothing waits
    lines.clear()
    monkeypatch.setattr(grid, "memory_limit", lambda: 12 * GIB)
    run_experiment(spec, tmp_path / "again", workers=2, progress=False, on_wait=lines.append)
    assert lines == []
