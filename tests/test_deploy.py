"""Deployment: the exported actor matches the policy; the flight bridge matches the env (coordinates, beliefs)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.baselines import GreedyBeliefPolicy
from sb3_mprs.deploy import LocalActor, SearchMission, argmax_actions, export_actor, load_actor
from sb3_mprs.envs import SearchConfig, belief, make_config, parallel_env
from sb3_mprs.evaluation import evaluate
from sb3_mprs.rollout import Policy

ROOT = Path(__file__).resolve().parents[1]

HAS_ORT = importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None
FORMATS = [
    "torchscript",
    pytest.param(
        "onnx",
        marks=pytest.mark.skipif(not HAS_ORT, reason="onnx/onnxruntime not installed (pip install 'sb3_mprs[deploy]')"),
    ),
]
# TorchScript is deprecated in recent PyTorch; the export still works and is what we test
pytestmark = pytest.mark.filterwarnings(
    "ignore:`torch.jit:DeprecationWarning",
    "ignore:.*LeafSpec.*:FutureWarning",
    "ignore:.*legacy TorchScript",
    "ignore:The feature will be removed:DeprecationWarning",
)


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def model() -> MPRSPPO:
    """An MPRSPPO on "field" whose actor has non-trivial logits (SB3 initialises the head at gain 0.01)."""
    th.set_num_threads(1)
    model = MPRSPPO(
        "MlpPolicy",
        make_vec_env("field", n_envs=1, seed=0),
        shaping="none",
        seed=0,
        n_steps=16,
        batch_size=16,
        device="cpu",
    )
    gen = th.Generator().manual_seed(0)
    with th.no_grad():
        for net in (model.policy.mlp_extractor.policy_net, model.policy.action_net):
            for p in net.parameters():
                p.copy_(th.randn(p.shape, generator=gen) * 0.5)
    return model


@pytest.fixture(scope="module")
def exported(model: MPRSPPO, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("actors")
    out = {"torchscript": export_actor(model, folder / "actor.pt", "torchscript", config="field")}
    if HAS_ORT:
        out["onnx"] = export_actor(model, folder / "actor.onnx", "onnx", config="field")
    return out


# ------------------------------------------------------------------------- export
@pytest.mark.parametrize("fmt", FORMATS)
def test_exported_actor_matches_pytorch_actor(model: MPRSPPO, exported: dict[str, Path], fmt: str) -> None:
    actor = load_actor(exported[fmt])
    assert actor.format == fmt and actor.obs_size == 123 and actor.n_actions == 5
    assert actor.config == make_config("field")
    local = np.random.default_rng(1).random((1000, actor.obs_size), dtype=np.float32)
    reference = LocalActor.from_model(model)(th.from_numpy(local)).numpy()
    logits = actor.logits(local)
    assert logits.shape == (1000, 5) and logits.dtype == np.float32
    np.testing.assert_allclose(logits, reference, rtol=1e-5, atol=1e-5)
    top2 = np.sort(reference, axis=1)[:, -2:]
    clear = top2[:, 1] - top2[:, 0] > 1e-4  # an exact tie could go either way under float rounding
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(actor(local)[clear], argmax_actions(reference)[clear])
    # ... and SB3's own acting path (the critic's "state" cannot change it)
    state = np.random.default_rng(2).random((1000, model.observation_space["state"].shape[0]), dtype=np.float32)
    sb3_actions, _ = model.predict({"local": local, "state": state}, deterministic=True)
    np.testing.assert_array_equal(actor(local)[clear], sb3_actions[clear])
    # any batch size; one observation; SB3's predict signature
    assert actor(local[:1]).shape == (1,) and actor(local[:37]).shape == (37,)
    assert actor.predict(local[0])[0] == int(actor(local[:1])[0])
    assert actor.predict({"local": local[:4], "state": state[:4]})[0].shape == (4,)


@pytest.mark.skipif(not HAS_ORT, reason="onnx/onnxruntime not installed (pip install 'sb3_mprs[deploy]')")
def test_onnx_holds_the_actor_alone_with_either_exporter(model: MPRSPPO, exported: dict[str, Path], tmp_path) -> None:
    import onnx

    actor = LocalActor.from_model(model)
    n_params = sum(p.numel() for p in actor.parameters())
    n_state = sum(t.numel() for t in actor.state_dict().values())  # + its buffers (input statistics, prior)
    n_critic = sum(p.numel() for n, p in model.policy.named_parameters() if "value" in n or "vf_" in n)
    assert n_state - n_params < n_critic  # so a graph within [n_params, n_state] holds no critic weights
    legacy = export_actor(model, tmp_path / "legacy.onnx", "onnx", dynamo=False)  # the exporter without onnxscript
    local = np.random.default_rng(3).random((64, 123), dtype=np.float32)
    for path in (exported["onnx"], legacy):
        graph = onnx.load(str(path)).graph
        assert [i.name for i in graph.input] == ["local"] and [o.name for o in graph.output] == ["logits"]
        assert graph.input[0].type.tensor_type.shape.dim[0].dim_param  # a named, dynamic batch axis
        assert n_params <= sum(int(np.prod(t.dims)) for t in graph.initializer) <= n_state  # no critic weights
        np.testing.assert_allclose(load_actor(path).logits(local), actor(th.from_numpy(local)).numpy(), atol=1e-5)
    assert set(th.jit.load(str(exported["torchscript"])).state_dict()) == set(actor.state_dict())
    # one self-contained file each (no external-data file, no temporary left behind)
    assert sorted(p.name for p in exported["onnx"].parent.iterdir()) == ["actor.onnx", "actor.pt"]


def test_export_is_atomic_and_replaces(model: MPRSPPO, tmp_path: Path) -> None:
    path = tmp_path / "actor.pt"
    path.write_bytes(b"an old file")
    export_actor(model, path)
    assert load_actor(path).format == "torchscript"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["actor.pt"]  # no temporary file left behind
    with pytest.raises(FileNotFoundError, match="does not exist"):
        export_actor(model, tmp_path / "missing" / "actor.pt")


def test_export_rejects_what_it_cannot_export(model: MPRSPPO, tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    with pytest.raises(ValueError, match="format must be one of"):
        export_actor(model, tmp_path / "a", format="tflite")
    with pytest.raises(ValueError, match="size 257"):
        export_actor(model, tmp_path / "a", config="4v6")
    venv = make_vec_env("field", n_envs=1, seed=0)
    with pytest.raises(TypeError, match="CentralisedCriticPolicy.*MultiInputActorCriticPolicy"):
        export_actor(PPO("MultiInputPolicy", venv, n_steps=16, batch_size=16, device="cpu"), tmp_path / "a")
    state_actor = MPRSPPO(
        "MlpPolicy", venv, shaping="none", policy_kwargs={"actor_key": "state"}, n_steps=16, batch_size=16, device="cpu"
    )
    with pytest.raises(ValueError, match="actor_key='state'"):
        export_actor(state_actor, tmp_path / "a")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(FileNotFoundError):
        load_actor(tmp_path / "nowhere.pt")
    with pytest.raises(ValueError, match="format must be one of"):
        load_actor(tmp_path / "junk.pt", format="tflite")


def test_exported_actor_checks_its_input(exported: dict[str, Path]) -> None:
    actor = load_actor(exported["torchscript"])
    with pytest.raises(ValueError, match=r"\(123,\) or \(B, 123\), got \(4, 7\)"):
        actor(np.zeros((4, 7), dtype=np.float32))
    with pytest.raises(KeyError, match="'local'"):
        actor({"state": np.zeros(3)})
    with pytest.raises(ValueError, match="deterministic=True"):
        actor.predict(np.zeros(123), deterministic=False)


@pytest.mark.parametrize("fmt", FORMATS)
def test_exported_actor_refuses_nan_and_inf_observations(exported: dict[str, Path], fmt: str) -> None:
    # issue 28: NaN observations gave NaN logits, whose argmax (action 0) was returned without a word
    actor = load_actor(exported[fmt])
    batch = np.zeros((4, actor.obs_size), dtype=np.float32)
    batch[1, 5], batch[3, 0] = np.nan, -np.inf
    for call in (actor.predict, actor.logits, actor):
        with pytest.raises(ValueError, match=r"must be finite: row\(s\) \[1, 3\] of 4 hold NaN or inf"):
            call(batch)
    with pytest.raises(ValueError, match=r"must be finite: it holds NaN or inf"):
        actor.predict(batch[1])
    with pytest.raises(ValueError, match=r"row\(s\) \[1\] of 2"):
        actor.predict({"local": batch[:2], "state": np.zeros(3)})
    assert actor.predict(batch[[0, 2]])[0].shape == (2,)  # the finite rows still act


def test_load_actor_names_a_model_zip_and_other_zips(model: MPRSPPO, tmp_path: Path) -> None:
    # issue 28: a model.zip gave torch's '[enforce fail at inline_container.cc:180]', naming no file
    zip_path = tmp_path / "model.zip"
    model.save(zip_path)
    with pytest.raises(ValueError, match=r"model.zip' is a Stable-Baselines3 model zip.*export_actor"):
        load_actor(zip_path)
    with pytest.raises(ValueError, match=r"model.zip' is a Stable-Baselines3 model zip"):
        load_actor(zip_path, format="onnx")
    import zipfile

    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as archive:
        archive.writestr("notes.txt", "x")
    with pytest.raises(ValueError, match=r"other.zip' is a zip archive but not a TorchScript actor"):
        load_actor(other)


# -------------------------------------------------------------------- coordinates
ORIGIN = (-37.25, 512.5)


def test_cell_metres_round_trip_and_edges() -> None:
    mission = SearchMission(origin_m=ORIGIN, target_starts_m=(0.0, 520.0), uav_starts_m=(-30.0, 600.0))
    g, s = 10, 10.0
    x0, y0 = ORIGIN
    for cx in range(g):
        for cy in range(g):
            x, y = mission.cell_to_metres(cx, cy)
            assert (x, y) == (x0 + (cx + 0.5) * s, y0 + (cy + 0.5) * s)
            assert mission.metres_to_cell(x, y) == (cx, cy)
    # an inner edge belongs to the cell of larger index; the outer edges to the edge cells (closed area)
    for k in range(1, g):
        assert mission.metres_to_cell(x0 + k * s, y0 + k * s) == (k, k)
        assert mission.metres_to_cell(x0 + k * s - 1e-6, y0 + k * s - 1e-6) == (k - 1, k - 1)
    assert mission.metres_to_cell(x0, y0) == (0, 0)
    assert mission.metres_to_cell(x0 + g * s, y0 + g * s) == (g - 1, g - 1)


@pytest.mark.parametrize(
    ("x", "y", "message"),
    [(-37.26, 520.0, "x=-37.26 m is outside"), (0.0, 612.51, "y=612.51 m is outside"), (float("nan"), 520.0, "x")],
)
def test_out_of_area_positions_raise(x: float, y: float, message: str) -> None:
    mission = SearchMission(origin_m=ORIGIN, target_starts_m=(0.0, 520.0), uav_starts_m=(-30.0, 600.0))
    with pytest.raises(ValueError, match=message):
        mission.metres_to_cell(x, y)
    with pytest.raises(ValueError, match=message.split("=")[0]):
        mission.report_detection((x, y), [False])
    with pytest.raises(ValueError, match="outside"):
        SearchMission(origin_m=ORIGIN, target_starts_m=(500.0, 520.0), uav_starts_m=(-30.0, 600.0))
    # within the tolerance a position snaps to the edge cell
    lenient = SearchMission(origin_m=ORIGIN, target_starts_m=(0.0, 520.0), uav_starts_m=(-30.0, 600.0), tolerance_m=1)
    assert lenient.metres_to_cell(-37.75, 612.9) == (0, 9)


def test_bad_cells_and_shapes_raise() -> None:
    mission = SearchMission(target_starts_m=(50.0, 50.0), uav_starts_m=(5.0, 5.0))
    with pytest.raises(ValueError, match=r"cx .*must be an int in \[0, 9\], got 10"):
        mission.cell_to_metres(10, 0)
    with pytest.raises(TypeError, match="cy .*must be an int"):
        mission.cell_to_metres(0, 1.5)
    with pytest.raises(ValueError, match=r"shape \(1,\) or \(1, 1\).*got shape \(2,\)"):
        mission.report_detection((5.0, 5.0), [True, False])
    with pytest.raises(ValueError, match=r"target_starts_m must have shape \(1, 2\)"):
        SearchMission(target_starts_m=[(1.0, 1.0), (2.0, 2.0)], uav_starts_m=(5.0, 5.0))


# -------------------------------------------------------------- bridge == env
class RecordingGenerator:
    """Delegates to a numpy Generator, keeping every ``random()`` draw (to read the env's sensor noise)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.draws: list[np.ndarray] = []

    def random(self, *args: Any, **kwargs: Any) -> Any:
        out = self.rng.random(*args, **kwargs)
        self.draws.append(np.asarray(out))
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self.rng, name)


def env_detections(env: Any, draws: np.ndarray, found_before: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The readings the env just drew, per UAV: its footprint cells and z ``(n_targets, k)``.

    The sensor draw is the step's last ``random()`` call (after the target moves), one uniform
    per (target, reading); ``z = u < pD`` on the target's own cell, ``u < p_fa`` elsewhere.
    """
    cfg = env.config
    offsets, pd = belief.sensor_footprint(cfg.sensor_lambda, cfg.p_max, cfg.p_min)
    out, col = [], 0
    for uav in env.uav_positions:
        cells = uav + offsets
        inside = ((cells >= 0) & (cells < cfg.grid_size)).all(axis=1)
        cells, k = cells[inside], int(inside.sum())
        present = ~found_before[:, None] & (env.target_positions[:, None, :] == cells[None]).all(axis=2)
        z = draws[:, col : col + k] < np.where(present, pd[inside][None], cfg.p_fa)
        out.append((cells, z))
        col += k
    assert col == draws.shape[1] and draws.shape[0] == cfg.n_targets, "the env's sensor draw changed shape"
    return out


@pytest.mark.parametrize(
    ("scenario", "overrides", "seeds"),
    [
        ("field", {}, range(12)),
        # several UAVs, 3x3 footprints clipped at the edges and overlapping, three targets, uniform kernel
        ("2v3", {"grid_size": 6, "sensor_lambda": 1.0, "motion": "uniform", "max_steps": 30}, range(4)),
    ],
)
def test_bridge_matches_env(scenario: str, overrides: dict, seeds: range) -> None:
    """Same world, same detections: same observations, actions, waypoints and beliefs at every step."""
    cfg = make_config(scenario, **overrides)
    origin = (1000.0, -250.0)
    policy = GreedyBeliefPolicy(cfg)
    jitter = np.random.default_rng(7)
    finds = 0
    for seed in seeds:
        env = parallel_env(cfg)
        obs, _ = env.reset(seed=seed)
        recorder = RecordingGenerator(env.np_random)
        env.np_random = recorder

        def metres(cell: np.ndarray) -> tuple[float, float]:
            # a point inside the cell, not its centre
            x = origin[0] + (cell[0] + jitter.uniform(0.05, 0.95)) * cfg.cell_size_m
            y = origin[1] + (cell[1] + jitter.uniform(0.05, 0.95)) * cfg.cell_size_m
            return (x, y)

        mission = SearchMission(
            cfg,
            origin_m=origin,
            target_starts_m=[metres(c) for c in env.target_starts],
            uav_starts_m=[metres(c) for c in env.uav_positions],
            uav_headings_deg=env.uav_headings * 45.0 + jitter.uniform(-20, 20, cfg.n_uavs),
        )
        parted = False
        while env.agents:
            expected = np.stack([obs[a]["local"] for a in env.possible_agents])
            np.testing.assert_array_equal(mission.local_observations(), expected)
            np.testing.assert_array_equal(
                mission.observation()["state"], np.stack([obs[a]["state"] for a in env.possible_agents])
            )
            np.testing.assert_array_equal(mission.observation()["state"][0][: env.state().size], env.state())
            found_before = env.target_found.copy()
            waypoints = mission.step(policy)
            actions = {a: wp.action for a, wp in zip(env.possible_agents, waypoints, strict=True)}
            recorder.draws.clear()
            obs, *_ = env.step(actions)
            assert [wp.cell for wp in waypoints] == [tuple(c) for c in env.uav_positions.tolist()]
            assert [wp.heading_deg for wp in waypoints] == (env.uav_headings * 45.0).tolist()
            readings = env_detections(env, recorder.draws[-1], found_before)
            reports = [(metres(wp.cell), z) for wp, (cells, z) in zip(waypoints, readings, strict=True)]
            for (xy, _), (cells, _) in zip(reports, readings, strict=True):
                np.testing.assert_array_equal(mission.footprint_cells(xy), cells)
            mission.report_detections(reports)
            if env.episode_metrics()["false_confirmations"]:
                parted = True  # the bridge cannot tell a false alarm from a find (documented): the worlds part here
                break
            np.testing.assert_array_equal(mission.found, env.target_found)
            assert mission.done == bool(env.target_found.all()) or env.num_steps == cfg.max_steps
            np.testing.assert_array_equal(mission.beliefs, env.beliefs)  # the same tracker arithmetic: bit for bit
            assert mission.num_steps == env.num_steps
        finds += int(env.target_found.sum())
        if not parted:
            np.testing.assert_array_equal(mission.first_detection_steps, env.episode_metrics()["first_detection_steps"])
    assert finds > 0, "no episode had a find: the confirmation path went untested"


# ------------------------------------------------------- a scripted flight, replayed
# every field the filter reads, spelled out: the test does not move when a scenario's defaults are calibrated
SCRIPTED = SearchConfig(
    grid_size=6, cell_size_m=10.0, n_uavs=2, n_targets=3, uav_speed=15.0, target_speed=5.0, max_steps=40,
    p_max=0.95, p_fa=0.05, sensor_lambda=1.0, p_min=0.2, eta_exist=0.5, outward_bias=0.5,
)  # fmt: skip
SCRIPTED_ACTIONS = [[0, 1], [2, 0], [1, 3], [0, 0], [4, 2], [0, 1], [3, 0], [1, 4], [0, 0], [2, 2], [0, 3], [1, 0]]


def scripted_flight(mission: SearchMission) -> list[dict[str, Any]]:
    """Fly :data:`SCRIPTED_ACTIONS` with seeded detections, reported in every way the bridge allows.

    Step ``k`` reports: both UAVs in one call (``k % 3 == 0``), one call per UAV (``k % 3 == 1``) or
    UAV 0 only (``k % 3 == 2``); the 3x3 footprints overlap and are clipped at the edges, UAV 1's
    telemetry is re-synchronised once, and some ``z = 1`` are false alarms (no ground truth here).
    :return: per step, the reports given and what the mission held after them (copies)
    """
    rng = np.random.default_rng(2024)
    trace = []
    for k, actions in enumerate(SCRIPTED_ACTIONS):
        if mission.done:
            break
        if k == 5:
            x, y = mission.cell_to_metres(3, 1)
            mission.set_pose(1, (x + 1.0, y - 2.0), 140.0)
        waypoints = mission.step(lambda local, a=actions: np.array(a))
        # a GPS fix inside the commanded cell, not its centre
        xy = [(wp.x_m + rng.uniform(-4.0, 4.0), wp.y_m + rng.uniform(-4.0, 4.0)) for wp in waypoints]
        reports = []
        for p in xy:
            k_cells = len(mission.footprint_cells(p))
            reports.append((p, rng.random((SCRIPTED.n_targets, k_cells)) < 0.25))
        if k % 3 == 0:
            newly = [mission.report_detections(reports)]
        elif k % 3 == 1:
            newly = [mission.report_detection(p, z) for p, z in reports]
        else:
            newly = [mission.report_detection(*reports[0])]
            reports = reports[:1]
        trace.append(
            {
                "cells": [wp.cell for wp in waypoints],
                "reports": reports,
                "newly": [n.tolist() for n in newly],
                "beliefs": mission.beliefs.copy(),
                "found": mission.found.copy(),
                "first_detection_steps": mission.first_detection_steps.copy(),
                "p_remain": mission.p_remain.copy(),
                "coverage": mission.coverage.copy(),
            }
        )
    return trace


class ReferenceFilter:
    """The per-copy functions of :mod:`sb3_mprs.envs.belief` (sparse prediction, :func:`belief.observe`), as the
    bridge used them before it drove the engine's :class:`~sb3_mprs.envs.engine.BeliefTracker`."""

    def __init__(self, cfg: SearchConfig, starts: np.ndarray) -> None:
        self.cfg = cfg
        g, nt = cfg.grid_size, cfg.n_targets
        self.transition = belief.transition_matrix(belief.motion_weights(starts, g, cfg.outward_bias), cfg.move_prob)
        self.beliefs = np.zeros((nt, g, g))
        self.beliefs[np.arange(nt), starts[:, 0], starts[:, 1]] = 1.0
        self.found = np.zeros(nt, dtype=bool)
        self.offsets, self.pd = belief.sensor_footprint(cfg.sensor_lambda, cfg.p_max, cfg.p_min)

    def predict(self) -> None:
        self.beliefs = belief.predict_sparse(self.beliefs, self.transition)

    def report(self, uav_cells: list[tuple[int, int]], zs: list[np.ndarray]) -> np.ndarray:
        cfg, g = self.cfg, self.cfg.grid_size
        cells, pd = [], []
        for cell in uav_cells:
            footprint = np.array(cell) + self.offsets
            inside = ((footprint >= 0) & (footprint < g)).all(axis=1)
            cells.append(footprint[inside])
            pd.append(self.pd[inside])
        lin = np.concatenate(cells) @ np.array([g, 1])
        z = np.concatenate(zs, axis=1)
        self.beliefs, post_at = belief.observe(self.beliefs, lin, z, np.concatenate(pd), cfg.p_fa, ~self.found)
        newly = np.flatnonzero((z & (post_at >= cfg.eta_exist) & ~self.found[:, None]).any(axis=1))
        self.found[newly] = True
        self.beliefs[newly] = 0.0
        return newly


def test_scripted_flight_reproduces_the_reference_filter() -> None:
    """Bit for bit, over a flight with finds (false alarms included), overlapping footprints, split reports,
    a step without UAV 1's report and a telemetry fix: the filter the bridge drives is the reference's."""
    origin = (-20.0, 40.0)
    starts_m = [(-14.0, 45.0), (5.0, 62.0), (28.0, 70.0)]
    mission = SearchMission(
        SCRIPTED, origin_m=origin, target_starts_m=starts_m, uav_starts_m=[(-17.0, 43.0), (35.0, 95.0)],
        uav_headings_deg=[45.0, 270.0],
    )  # fmt: skip
    reference = ReferenceFilter(SCRIPTED, np.array([mission.metres_to_cell(*p) for p in starts_m]))
    np.testing.assert_array_equal(mission.beliefs, reference.beliefs)
    trace = scripted_flight(mission)
    first_detection = np.full(SCRIPTED.n_targets, -1)
    overlapped = False
    for step, record in enumerate(trace, start=1):
        reference.predict()
        cells = [mission.metres_to_cell(*xy) for xy, _ in record["reports"]]
        if len(record["newly"]) == 1:  # one call: every report in one update
            newly = [reference.report(cells, [z for _, z in record["reports"]])]
            footprints = np.concatenate([mission.footprint_cells(xy) for xy, _ in record["reports"]])
            overlapped |= len(np.unique(footprints, axis=0)) < len(footprints)
        else:
            newly = [reference.report([c], [z]) for c, (_, z) in zip(cells, record["reports"], strict=True)]
        assert record["newly"] == [n.tolist() for n in newly]
        first_detection[np.concatenate(newly).astype(int)] = step
        np.testing.assert_array_equal(record["beliefs"], reference.beliefs)
        np.testing.assert_array_equal(record["found"], reference.found)
        np.testing.assert_array_equal(record["first_detection_steps"], first_detection)
        np.testing.assert_array_equal(record["p_remain"], reference.beliefs.reshape(3, -1).sum(axis=1))
        np.testing.assert_array_equal(record["coverage"], reference.beliefs.sum(axis=0))
    # what the flight held before the bridge drove the tracker (recorded then): three finds, at steps 1, 3, 11
    assert [r["newly"] for r in trace] == [
        [[0]], [[], []], [[1]], [[]], [[], []], [[]], [[]], [[], []], [[]], [[]], [[2], []],
    ]  # fmt: skip
    assert mission.first_detection_steps.tolist() == [1, 3, 11] and mission.done
    assert overlapped, "no one-call report had two UAVs reading the same cell: the duplicate path went untested"
    with pytest.raises(ValueError, match="read-only"):
        mission.beliefs[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        mission.found[0] = False


def test_step_takes_exported_actor_model_or_callable(model: MPRSPPO, exported: dict[str, Path]) -> None:
    def fresh() -> SearchMission:
        return SearchMission(target_starts_m=(45.0, 55.0), uav_starts_m=(5.0, 5.0), uav_headings_deg=45.0)

    paths = [fresh().step(p)[0] for p in (model, load_actor(exported["torchscript"]), LocalActor.from_model(model))]
    assert paths[0] == paths[1]  # the SB3 model and its exported actor agree
    actor = LocalActor.from_model(model)
    by_callable = fresh().step(lambda local: argmax_actions(actor(th.from_numpy(local))))[0]
    assert by_callable == paths[0]
    with pytest.raises(ValueError, match=r"actions must be in \[0, 4\]"):
        fresh().step(lambda local: np.array([7]))
    with pytest.raises(TypeError, match="integer actions"):
        fresh().step(lambda local: np.array([0.0]))
    with pytest.raises(ValueError, match=r"actions of shape \(2,\), expected \(1,\)"):
        fresh().step(lambda local: np.array([0, 1]))
    with pytest.raises(TypeError, match="predict"):
        fresh().step("greedy")
    with pytest.raises(ValueError, match="size 257"):
        SearchMission("4v6", target_starts_m=np.zeros((6, 2)), uav_starts_m=np.zeros((4, 2))).step(
            load_actor(exported["torchscript"])
        )


def test_boundary_rule_and_done() -> None:
    # in the corner (0, 0) heading south-west (225 deg): every requested move leaves the map
    mission = SearchMission(target_starts_m=(55.0, 55.0), uav_starts_m=(1.0, 1.0), uav_headings_deg=225.0)
    wp = mission.step(lambda local: np.array([0]))[0]
    assert not wp.as_requested and wp.cell != (0, 0)
    assert 0 <= wp.x_m <= 100 and 0 <= wp.y_m <= 100
    assert wp.bearing_deg == (90.0 - wp.heading_deg) % 360
    short = SearchMission(make_config("field", max_steps=2), target_starts_m=(55.0, 55.0), uav_starts_m=(1.0, 1.0))
    short.step(lambda local: np.array([0]))
    short.step(lambda local: np.array([0]))
    assert short.done
    with pytest.raises(RuntimeError, match="done"):
        short.step(lambda local: np.array([0]))


# ------------------------------------------------------------------------ example
def test_field_mission_example_runs(exported: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    path = Path(__file__).resolve().parents[1] / "examples" / "field_mission.py"
    spec = importlib.util.spec_from_file_location("example_field_mission", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    greedy = module.main(["--seed", "2", "--steps", "30", "--origin-x", "350", "--origin-y", "-120"])
    assert greedy["found"] and greedy["true_find"] and greedy["found_step"] <= 30
    assert all(350 <= x <= 450 and -120 <= y <= -20 for x, y, _ in greedy["waypoints"])
    learned = module.main(["--model", str(exported["torchscript"]), "--steps", "5", "--quiet"])
    assert 1 <= learned["steps"] <= 5
    out = capsys.readouterr().out
    assert "confirmed the car at step" in out and "waypoint (m)" in out


def test_mission_asks_the_policy_with_the_state_zeroed(exported: dict[str, Path]) -> None:
    """The bridge calls predict exactly as evaluate does: the local batch and a zero "state" of the env's size."""
    seen: list[dict[str, np.ndarray]] = []

    class Spy:
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            seen.append({**observation, "deterministic": deterministic})
            return np.zeros(len(observation["local"]), dtype=np.int64), state

    mission = SearchMission(target_starts_m=(45.0, 55.0), uav_starts_m=(5.0, 5.0))
    mission.step(Spy())
    (obs,) = seen
    np.testing.assert_array_equal(
        obs["local"], SearchMission(target_starts_m=(45.0, 55.0), uav_starts_m=(5.0, 5.0)).local_observations()
    )
    state_size = parallel_env("field").observation_space("uav_0")["state"].shape[0]  # the critic's input
    assert obs["state"].shape == (1, state_size) and not obs["state"].any()
    assert obs["deterministic"] is True
    assert isinstance(load_actor(exported["torchscript"]), Policy)


# ------------------------------------------------------------------- without torch
# run in a fresh interpreter whose "import torch" fails, as on a UAV's companion computer without it
NO_TORCH_SCRIPT = r"""
import importlib.abc
import json
import sys


class NoTorch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
        return None


sys.meta_path.insert(0, NoTorch())
try:
    import torch  # noqa: F401
except ModuleNotFoundError:
    pass
else:
    raise SystemExit("the import hook did not block torch")

import numpy as np

import sb3_mprs
from sb3_mprs.deploy import SearchMission, load_actor
from sb3_mprs.evaluation import evaluate

actor = load_actor(sys.argv[1])
local = np.load(sys.argv[2])
actions, _ = actor.predict({"local": local, "state": np.zeros((len(local), 3), dtype=np.float32)})
mission = SearchMission(target_starts_m=(45.0, 55.0), uav_starts_m=(5.0, 5.0), uav_headings_deg=45.0)
waypoint = mission.step(actor)[0]
episodes = evaluate(actor, "field", n_episodes=2, seed=3).episodes
try:
    sb3_mprs.MPRSPPO
except ModuleNotFoundError as err:
    mprs_ppo_error = str(err)
else:
    mprs_ppo_error = None
print(json.dumps({
    "actions": actions.tolist(),
    "waypoint_cell": list(waypoint.cell),
    "episodes": episodes,
    "mprs_ppo_error": mprs_ppo_error,
    "loaded": sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "stable_baselines3", "supersuit")),
}))
"""


@pytest.mark.skipif(not HAS_ORT, reason="onnx/onnxruntime not installed (pip install 'sb3_mprs[deploy]')")
def test_onnx_actor_loads_and_runs_without_torch(model: MPRSPPO, exported: dict[str, Path], tmp_path: Path) -> None:
    """``import torch`` fails in the child; the ONNX actor loads, acts as the torch actor does, flies and evaluates."""
    local = np.random.default_rng(11).random((64, 123), dtype=np.float32)
    np.save(tmp_path / "local.npy", local)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    proc = subprocess.run(
        [sys.executable, "-c", NO_TORCH_SCRIPT, str(exported["onnx"]), str(tmp_path / "local.npy")],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["loaded"] == []  # nothing on the path imported torch, SB3 or SuperSuit
    assert "torch" in out["mprs_ppo_error"]  # the torch side fails only when asked for
    torch_actor = LocalActor.from_model(model)
    np.testing.assert_array_equal(out["actions"], torch_actor.predict(local)[0])
    fresh = SearchMission(target_starts_m=(45.0, 55.0), uav_starts_m=(5.0, 5.0), uav_headings_deg=45.0)
    assert tuple(out["waypoint_cell"]) == fresh.step(model)[0].cell
    assert out["episodes"] == evaluate(torch_actor, "field", n_episodes=2, seed=3).episodes
