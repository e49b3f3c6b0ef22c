"""Run ids are the keys of finished runs on disk: new spec fields must leave every existing id alone.

``RunSpec.benchmarl_algorithm_overrides``, ``benchmarl_model_overrides`` and ``final_eval_episodes``
came after thousands of CPU-minutes of runs were stored under ``results/`` by ids hashed without
them; ``RunSpec.to_dict`` leaves each out while it has its default, so those ids stay.

A run id hashes ``to_dict()`` and ``resolved()`` (what the spec resolves to through the defaults of
the world, the shaping and the algorithm). The new fields touch only the first, so the ids are
pinned here with ``resolved()`` held at what it was when they were computed (:data:`WORLD_4V6` and
the rest, recorded by the code of commit ef299a1): a later change of a default, which gives runs new
ids by design, does not make this test fail, and a new field leaking into ``to_dict()`` does. The
ids are folders of finished runs in ``results/calibrated/runs/`` (``mprs-4v6-s0-1af7c118f6``,
``greedy-4v6-s1-30f99eea01`` and the Table 3 grid's heuristic and MAPPO ids) or were computed by
that code.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from sb3_mprs.experiments import RunSpec, experiment
from sb3_mprs.experiments.spec import LATER_FIELDS

ROOT = Path(__file__).resolve().parents[1]

# what resolved() gave at commit ef299a1 (the defaults under which the runs on disk were made)
WORLD_4V6: dict[str, Any] = {
    "cell_size_m": 1000.0,
    "critic_state": "global",
    "eta_exist": 0.1,
    "find_reward": 50.0,
    "grid_size": 15,
    "local_obs": "rich",
    "max_steps": 200,
    "n_targets": 6,
    "n_uavs": 4,
    "outward_bias": 0.4,
    "p_fa": 0.05,
    "p_max": 0.95,
    "p_min": 0.2,
    "prior_reward_scale": 20.0,
    "sensor_lambda": 1.0,
    "share_positions": True,
    "shared_reward": False,
    "target_speed": 20.0,
    "uav_speed": 60.0,
}
WORLD_2V3 = {**WORLD_4V6, "n_uavs": 2, "n_targets": 3}
SHAPING_MPRS: dict[str, Any] = {
    "adaptive": True,
    "advantage": "base",
    "alpha_init": 1.0,
    "c0": 1.0,
    "centre": 0.3,
    "eta": 0.5,
    "fields": ["edge", "pmax", "pcov"],
    "scale": 10.0,
    "steepness": 10.0,
    "support_threshold": 0.005,
    "warmup_rollouts": 40,
}
SHAPING_NONE = {**SHAPING_MPRS, "fields": []}
ALGO: dict[str, Any] = {
    "batch_size": 512,
    "clip_range": 0.2,
    "clip_range_vf": None,
    "ent_coef": 0.01,
    "gae_lambda": 0.95,
    "gamma": 0.99,
    "learning_rate": 0.0005,
    "max_grad_norm": 0.5,
    "n_epochs": 5,
    "n_steps": 128,
    "normalize_advantage": True,
    "policy_kwargs": None,
    "target_kl": None,
    "value_norm": False,
    "vf_coef": 0.5,
}


def learned(world: dict[str, Any], shaping: dict[str, Any], algo: dict[str, Any] = ALGO) -> dict[str, Any]:
    return {"search_config": world, "shaping_config": shaping, "centralised_critic": True, "algo_kwargs": algo}


PINNED: dict[str, tuple[RunSpec, dict[str, Any], str]] = {
    "mprs_4v6_s0": (
        RunSpec("mprs", "4v6", 0, 1_000_000, 40_000, 20),
        learned(WORLD_4V6, SHAPING_MPRS),
        "mprs-4v6-s0-1af7c118f6",
    ),
    "none_2v3_overrides": (
        RunSpec(
            "none",
            "2v3",
            3,
            200_000,
            8_000,
            5,
            n_envs=2,
            env_overrides={"grid_size": 6},
            algo_overrides={"n_steps": 64, "learning_rate": 0.0003},
        ),
        learned(
            {**WORLD_2V3, "grid_size": 6},
            SHAPING_NONE,
            {**ALGO, "n_steps": 64, "learning_rate": 0.0003},
        ),
        # computed by ef299a1 with shaping_overrides={"scale": 3.0} as well (d1788059d6), a spec refused since
        # (MAPPO's shaping is off: the scale only changed the id); recomputed without it
        "none-2v3-s3-315a622568",
    ),
    "greedy_4v6_s1": (
        RunSpec("greedy", "4v6", 1, 1_000_000, 40_000, 20),
        {"search_config": WORLD_4V6},
        "greedy-4v6-s1-30f99eea01",
    ),
    "masac_lr": (
        RunSpec("masac", "4v6", 2, 1_000_000, 40_000, 20, benchmarl_overrides={"lr": 0.0003}),
        {"search_config": WORLD_4V6},
        "masac-4v6-s2-8cef91e911",
    ),
    "qmix_2v3": (
        RunSpec("qmix", "2v3", 0, 50_000, 5_000, 4, n_envs=2),
        {"search_config": WORLD_2V3},
        "qmix-2v3-s0-c4a5e69c7f",
    ),
    "cooperation": (
        RunSpec("mprs", "4v6", 0, 1_000_000, 40_000, 20, cooperative=2),
        learned(WORLD_4V6, SHAPING_MPRS),
        "mprs-4v6-s0-c2-ea7e6ac3fb",
    ),
}
"""Specs, what they resolved to, and the ids the code before the new fields gave them (they name runs on disk)."""

TABLE3_SEED0 = {
    "mprs": ("mprs-4v6-s0-1af7c118f6", learned(WORLD_4V6, SHAPING_MPRS)),
    "none": ("none-4v6-s0-aa9d7e4b55", learned(WORLD_4V6, SHAPING_NONE)),
    "masac": ("masac-4v6-s0-6ea743d03e", {"search_config": WORLD_4V6}),
    "qmix": ("qmix-4v6-s0-92dd011a10", {"search_config": WORLD_4V6}),
    "scanline": ("scanline-4v6-s0-7a79fb5547", {"search_config": WORLD_4V6}),
    "greedy": ("greedy-4v6-s0-f52cf8a9f0", {"search_config": WORLD_4V6}),
    "oracle": ("oracle-4v6-s0-166eab11c2", {"search_config": WORLD_4V6}),
}
"""``experiment("table3", seeds=1)``: per method, its run id before the new fields and what it resolved to."""

HASHED_FIELDS = (
    "method",
    "scenario",
    "seed",
    "budget",
    "eval_every",
    "eval_episodes",
    "n_envs",
    "eval_seed",
    "std_window",
    "cooperative",
    "env_overrides",
    "algo_overrides",
    "shaping_overrides",
    "benchmarl_overrides",
)
"""The keys of ``RunSpec.to_dict()`` before the new fields: what a run id hashes beside ``resolved()``."""


@pytest.fixture
def resolved_then(monkeypatch):
    """Make ``RunSpec.resolved`` return what it gave when the pinned ids were computed (the test fills spec -> it)."""
    table: dict[RunSpec, dict[str, Any]] = {}
    monkeypatch.setattr(RunSpec, "resolved", lambda self: table[self])
    return table


@pytest.mark.parametrize("name", list(PINNED))
def test_existing_specs_keep_their_run_ids(name, resolved_then):
    spec, resolved, run_id = PINNED[name]
    resolved_then[spec] = resolved
    assert tuple(spec.to_dict()) == HASHED_FIELDS  # the new fields left out at their defaults
    assert spec.run_id == run_id
    # spec.json of a run stored before the new fields (no such keys) reads back to the same spec and id
    again = RunSpec.from_dict(json.loads(json.dumps(spec.record())))
    assert again == spec and again.run_id == run_id


def test_the_ready_grid_keeps_its_run_ids(resolved_then):
    spelled = experiment(
        "table3",
        seeds=1,
        benchmarl_algorithm_overrides={},
        benchmarl_model_overrides={},
        final_eval_episodes=None,
        scenario_budgets={},
    )
    for runs in (experiment("table3", seeds=1).runs(), spelled.runs()):  # the defaults spelled out: the same grid
        for run in runs:
            run_id, resolved = TABLE3_SEED0[run.method]
            resolved_then[run] = resolved
            assert tuple(run.to_dict()) == HASHED_FIELDS and run.run_id == run_id, run.method
    assert not LATER_FIELDS & set(spelled.to_dict())


def test_new_fields_change_only_the_runs_they_apply_to():
    before = {r.method: r.run_id for r in experiment("table3", seeds=1).runs()}
    tuned = experiment(
        "table3",
        seeds=1,
        benchmarl_algorithm_overrides={"masac": {"alpha_init": 0.1, "discrete_target_entropy_weight": 0.5}},
    )
    runs = {r.method: r for r in tuned.runs()}
    for method in ("mprs", "none", "scanline", "greedy", "oracle", "qmix"):
        assert runs[method].run_id == before[method], method
    assert runs["masac"].run_id != before["masac"]
    assert runs["masac"].benchmarl_algorithm_overrides == {"alpha_init": 0.1, "discrete_target_entropy_weight": 0.5}
    assert runs["qmix"].benchmarl_algorithm_overrides == {}
    model = {r.method: r for r in experiment("table3", seeds=1, benchmarl_model_overrides={"num_cells": [64]}).runs()}
    assert {m for m in before if model[m].run_id != before[m]} == {"masac", "qmix"}
    assert model["qmix"].benchmarl_model_overrides == model["masac"].benchmarl_model_overrides == {"num_cells": [64]}
    # final_eval_episodes is for every run: every id changes
    final = experiment("table3", seeds=1, final_eval_episodes=200)
    assert all(r.final_eval_episodes == 200 for r in final.runs())
    assert not {r.run_id for r in final.runs()} & set(before.values())


@pytest.mark.parametrize(
    "spec",
    [
        RunSpec(
            "masac",
            "4v6",
            0,
            1000,
            100,
            5,
            benchmarl_overrides={"lr": 1e-4},
            benchmarl_algorithm_overrides={"alpha_init": 0.1, "coupled_discrete_values": False},
            benchmarl_model_overrides={"num_cells": [32, 32], "activation_class": "ReLU"},
            final_eval_episodes=50,
        ),
        RunSpec("none", "2v3", 0, 1000, 100, 5, final_eval_episodes=6),
        RunSpec("greedy", "4v6", 0, 1000, 100, 5, final_eval_episodes=200),
        RunSpec("scanline", "4v6", 0, 1000, 100, 5, heuristic_overrides={"inset": 1}),
        RunSpec("masac", "4v6", 0, 1000, 100, 5, benchmarl_task_overrides={"critic_input": "observations"}),
    ],
    ids=["masac", "learned", "heuristic", "heuristic-options", "benchmarl-task"],
)
def test_new_fields_round_trip_through_spec_json(spec):
    record = json.loads(json.dumps(spec.record()))
    again = RunSpec.from_dict(record)
    assert again == spec and again.run_id == spec.run_id and again.record() == record
    fields = RunSpec.__dataclass_fields__
    defaults = {name: fields[name].default for name in LATER_FIELDS if name in fields}  # not ExperimentSpec's
    set_fields = {name for name, default in defaults.items() if getattr(spec, name) != default}
    assert set_fields and set_fields <= set(spec.to_dict())  # a field that is set is hashed
    for name in set_fields:  # and each of them makes another run
        assert spec.replace(**{name: defaults[name]}).run_id != spec.run_id


def test_task_options_at_their_default_name_the_same_run_and_others_are_refused():
    base = RunSpec("masac", "4v6", 0, 1000, 100, 5)
    spelled = base.replace(benchmarl_task_overrides={"critic_input": "state", "env_backend": "batched"})
    assert spelled == base and spelled.run_id == base.run_id and "benchmarl_task_overrides" not in spelled.to_dict()
    observed = base.replace(benchmarl_task_overrides={"critic_input": "observations", "env_backend": "pettingzoo"})
    assert observed.benchmarl_task_overrides == {"critic_input": "observations", "env_backend": "pettingzoo"}
    assert (
        len({base.run_id, observed.run_id, base.replace(benchmarl_task_overrides={"critic_input": "augmented"}).run_id})
        == 3
    )
    with pytest.raises(
        ValueError, match=r"critic_input must be one of \['augmented', 'observations', 'state'\], got 'obs'"
    ):
        base.replace(benchmarl_task_overrides={"critic_input": "obs"})
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['mixer'\]; allowed: \['critic_input', 'env_backend'\]"):
        base.replace(benchmarl_task_overrides={"mixer": "state"})
    with pytest.raises(ValueError, match="benchmarl_task_overrides applies to BenchMARL methods only"):
        RunSpec("none", "4v6", 0, 1000, 100, 5, benchmarl_task_overrides={"critic_input": "observations"})
    grid = experiment("table3", seeds=1, benchmarl_task_overrides={"masac": {"critic_input": "observations"}})
    before = {r.method: r.run_id for r in experiment("table3", seeds=1).runs()}
    changed = {r.method for r in grid.runs() if r.run_id != before[r.method]}
    assert changed == {"masac"}
    assert ("BenchMARL task", {"masac.critic_input": "observations"}) in grid.labelled_overrides()
    with pytest.raises(ValueError, match="sets 'qmix', which is not one of the experiment's methods"):
        experiment("table3", seeds=1, methods=("masac",), benchmarl_task_overrides={"qmix": {"critic_input": "state"}})


def test_experiment_spec_to_dict_leaves_the_new_fields_out_at_their_defaults():
    spec = experiment("table5", seeds=1)
    assert not LATER_FIELDS & set(spec.to_dict())
    assert spec.replace(final_eval_episodes=100).to_dict()["final_eval_episodes"] == 100


# ------------------------------------------------------------------ Scanline's default changed: the rings
SCANLINE_RUN = ROOT / "results" / "calibrated_3m" / "runs" / "scanline-4v6-s0-00b7065a80"
"""A finished Scanline run of Table 3 (200 episodes), made with the rows sweep before the rings were the default."""


def test_the_rows_pattern_spelled_out_names_the_scanline_runs_made_before_the_rings():
    stored = json.loads((SCANLINE_RUN / "spec.json").read_text(encoding="utf-8"))
    stored.pop("resolved")
    today = RunSpec.from_dict(stored)
    assert today.run_id != SCANLINE_RUN.name  # the rings are another sweep: new runs, other ids
    assert today.resolved()["policy_options"] == {"pattern": "rings", "inset": None}
    legacy = RunSpec.from_dict({**stored, "heuristic_overrides": {"pattern": "rows"}})
    assert legacy.run_id == SCANLINE_RUN.name and "policy_options" not in legacy.resolved()
    assert RunSpec.from_dict(legacy.to_dict()) == legacy  # spec.json keeps what was asked
    assert legacy.method_info.kind.load(legacy, SCANLINE_RUN).pattern == "rows"  # and the runner flies the rows


def test_heuristic_options_change_only_the_runs_of_the_methods_that_take_them():
    before = {r.method: r.run_id for r in experiment("table3", seeds=1).runs()}
    for options in ({"pattern": "rows"}, {"inset": 1}):
        runs = {r.method: r for r in experiment("table3", seeds=1, heuristic_overrides=options).runs()}
        assert {m for m in before if runs[m].run_id != before[m]} == {"scanline"}
        assert runs["scanline"].heuristic_overrides == options and runs["greedy"].heuristic_overrides == {}
    rows = experiment("table3", seeds=1, methods=("scanline",), heuristic_overrides={"pattern": "rows"})
    assert rows.runs()[0].run_id != before["scanline"]  # not today's default


@pytest.mark.parametrize(
    ("build", "error", "match"),
    [
        (lambda: experiment("table3", seeds=1, methods=("greedy",), heuristic_overrides={"pattern": "rows"}),
         ValueError, "sets 'pattern', an option of none of the experiment's methods"),
        (lambda: experiment("table3", seeds=1, heuristic_overrides={"pattern": "zigzag"}),
         ValueError, r"heuristic_overrides\['pattern'\] must be one of \['rings', 'rows'\], got 'zigzag'"),
        (lambda: RunSpec("greedy", "4v6", 0, 1, 0, 1, heuristic_overrides={"inset": 1}),
         ValueError, "'greedy' has no option 'inset'; it takes none"),
        (lambda: RunSpec("none", "4v6", 0, 1, 0, 1, heuristic_overrides={"inset": 1}),
         ValueError, "heuristic_overrides applies to heuristic methods only"),
        (lambda: RunSpec("scanline", "4v6", 0, 1, 0, 1, heuristic_overrides={"inset": "2"}),
         TypeError, r"heuristic_overrides\['inset'\] must be None or an int"),
    ],
)  # fmt: skip
def test_bad_heuristic_options_are_named(build, error, match):
    with pytest.raises(error, match=match):
        build()


def test_a_warm_start_from_scanline_records_the_planner_s_options():
    """A learned run warm-started from Scanline flies the rings now: its id hashes them (greedy has no options)."""
    scan = RunSpec("mprs", "4v6", 0, 1000, 100, 5, algo_overrides={"warm_start": "scanline"})
    assert scan.resolved()["warm_start_options"] == {"pattern": "rings", "inset": None}
    greedy = scan.replace(algo_overrides={"warm_start": "greedy"})
    assert "warm_start_options" not in greedy.resolved()
