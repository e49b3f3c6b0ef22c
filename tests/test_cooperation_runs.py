"""A cooperation run (Table 6) is of the model it evaluated: a retrained training run makes it damaged, reported in
one line wherever it is found so, and redone (issue 28)."""

from __future__ import annotations

import hashlib
import json
import warnings

import pytest

from sb3_mprs.experiments import experiment
from sb3_mprs.experiments.runner import (
    DAMAGED_SUFFIX,
    MARKER,
    DamagedRunWarning,
    collect,
    damage,
    run_dir,
    run_experiment,
)
from sb3_mprs.experiments.runner.folders import TRAINING_MODEL, TRAINING_RUN, damaged_line
from sb3_mprs.experiments.runner.run import EXECUTED, claim_and_run


def damaged_lines(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, DamagedRunWarning)]


@pytest.fixture
def cooperation(tmp_path):
    """A finished Table 6 experiment of one cooperation run and its training run: (spec, out_dir, the run)."""
    spec = experiment(
        "table6", budget=512, seeds=(0,), n_envs=1, eval_every=512, eval_episodes=1, env_overrides={"grid_size": 6}
    )
    spec = spec.replace(cooperative=(2,), algo_overrides={"n_steps": 64, "batch_size": 128})
    out = tmp_path / "out"
    run_experiment(spec, out, workers=0, progress=False)
    (coop,) = spec.runs()
    return spec, out, coop


def test_a_cooperation_run_of_a_retrained_model_is_damaged(cooperation):
    spec, out, coop = cooperation
    source, folder = run_dir(out, coop.training_spec()), run_dir(out, coop)
    marker = json.loads((folder / MARKER).read_text())
    trained = json.loads((source / MARKER).read_text())
    assert marker[TRAINING_RUN] == source.name and marker[TRAINING_MODEL] == trained["model_sha256"]
    assert damage(folder) is None
    # retrained since (a model of other weights, its own done.json whole): the cooperation rows are of the old one
    other = b"another model"
    (source / "model.zip").write_bytes(other)
    (source / MARKER).write_text(json.dumps({**trained, "model_sha256": hashlib.sha256(other).hexdigest()}))
    assert damage(source) is None
    problem = damage(folder)
    assert problem == (
        f"the model of its training run ({source / 'model.zip'}) is not the one it evaluated ({TRAINING_MODEL} in "
        f"{MARKER} differs: retrained since)"
    )
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        assert collect(spec, out) == []  # never in a table
    assert damaged_lines(record) == [damaged_line(folder, problem)]
    (source / "model.zip").unlink()  # models are not in git: a clone has none to compare with
    assert damage(folder) is None
    (source / "model.zip").write_bytes(other)
    older = {k: v for k, v in marker.items() if k not in (TRAINING_RUN, TRAINING_MODEL)}
    (folder / MARKER).write_text(json.dumps(older))
    assert damage(folder) is None  # a done.json from before the record: checked on what it has


def test_a_cooperation_run_redone_without_a_look_first_is_still_said(cooperation):
    """In a ``reproduce`` that retrains the training run, the plan cannot know yet that the cooperation run will be
    stale, so it is found so only when it is claimed: it is said there too, in its one line, and kept aside."""
    import torch

    from sb3_mprs import MPRSPPO

    spec, out, coop = cooperation
    source, folder = run_dir(out, coop.training_spec()), run_dir(out, coop)
    model = MPRSPPO.load(source / "model.zip", device="cpu")
    with torch.no_grad():
        for parameter in model.policy.parameters():
            parameter.add_(0.01)
    model.save(source / "model.zip")  # retrained: another model, loadable, its training run whole
    trained = json.loads((source / MARKER).read_text())
    sha = hashlib.sha256((source / "model.zip").read_bytes()).hexdigest()
    (source / MARKER).write_text(json.dumps({**trained, "model_sha256": sha}))
    problem = damage(folder)
    assert problem is not None and "retrained since" in problem
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        assert claim_and_run(coop, out) == EXECUTED
    assert damaged_lines(record) == [damaged_line(folder, problem)]
    assert len(list(folder.parent.glob(f"{folder.name}{DAMAGED_SUFFIX}*"))) == 1  # kept aside, not deleted
    assert damage(folder) is None and json.loads((folder / MARKER).read_text())[TRAINING_MODEL] == sha
