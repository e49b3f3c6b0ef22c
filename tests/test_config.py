"""SearchConfig validation, make_config, frozenness and the named scenarios (paper's Tables 2 and 7)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sb3_mprs.envs.config import HARD_WORLD, MOTIONS, SCENARIOS, SearchConfig, hard_world, make_config

NAN = float("nan")
INF = float("inf")

# (field, bad value, exception).  Every message must name the field and show the value.
BAD_VALUES = [
    # grid_size: int in [3, 1024]
    ("grid_size", 2, ValueError),
    ("grid_size", 0, ValueError),
    ("grid_size", -15, ValueError),
    ("grid_size", 1025, ValueError),
    ("grid_size", 15.0, TypeError),
    ("grid_size", True, TypeError),  # bool is an int subclass: must still be refused
    ("grid_size", "15", TypeError),
    ("grid_size", None, TypeError),
    # cell_size_m: finite, > 0
    ("cell_size_m", 0.0, ValueError),
    ("cell_size_m", -1000.0, ValueError),
    ("cell_size_m", INF, ValueError),
    ("cell_size_m", NAN, ValueError),
    ("cell_size_m", "1000", TypeError),
    ("cell_size_m", True, TypeError),
    # n_uavs: int in [1, 64]
    ("n_uavs", 0, ValueError),
    ("n_uavs", -4, ValueError),
    ("n_uavs", 65, ValueError),
    ("n_uavs", 4.0, TypeError),
    ("n_uavs", True, TypeError),
    # n_targets: int in [1, 256]
    ("n_targets", 0, ValueError),
    ("n_targets", 257, ValueError),
    ("n_targets", 1.5, TypeError),
    ("n_targets", False, TypeError),
    # uav_speed: finite, > 0
    ("uav_speed", 0.0, ValueError),
    ("uav_speed", -60.0, ValueError),
    ("uav_speed", INF, ValueError),
    ("uav_speed", NAN, ValueError),
    ("uav_speed", None, TypeError),
    # target_speed: finite, >= 0, <= uav_speed (60)
    ("target_speed", -1.0, ValueError),
    ("target_speed", 60.5, ValueError),  # faster than the UAV: more than one cell a step
    ("target_speed", INF, ValueError),
    ("target_speed", NAN, ValueError),
    ("target_speed", "20", TypeError),
    # max_steps: int in [1, 1e6]
    ("max_steps", 0, ValueError),
    ("max_steps", -200, ValueError),
    ("max_steps", 1_000_001, ValueError),
    ("max_steps", 200.0, TypeError),
    ("max_steps", True, TypeError),
    # p_max: in (0, 1)
    ("p_max", 0.0, ValueError),
    ("p_max", 1.0, ValueError),
    ("p_max", 1.5, ValueError),
    ("p_max", -0.1, ValueError),
    ("p_max", NAN, ValueError),
    ("p_max", "0.95", TypeError),
    # p_fa: in (0, 1) and < p_max (0.95)
    ("p_fa", 0.0, ValueError),
    ("p_fa", 1.0, ValueError),
    ("p_fa", 1.2, ValueError),
    ("p_fa", -0.05, ValueError),
    ("p_fa", 0.95, ValueError),  # == p_max: a detection would carry no evidence
    ("p_fa", 0.96, ValueError),  # > p_max
    ("p_fa", NAN, ValueError),
    ("p_fa", True, TypeError),
    # sensor_lambda: finite, > 0
    ("sensor_lambda", 0.0, ValueError),
    ("sensor_lambda", -0.5, ValueError),
    ("sensor_lambda", INF, ValueError),
    ("sensor_lambda", NAN, ValueError),
    ("sensor_lambda", "0.5", TypeError),
    # p_min: in (0, p_max]
    ("p_min", 0.0, ValueError),
    ("p_min", -0.2, ValueError),
    ("p_min", 0.96, ValueError),  # > p_max = 0.95: the footprint would be empty
    ("p_min", 1.5, ValueError),
    ("p_min", NAN, ValueError),
    # eta_exist: in (0, 1]
    ("eta_exist", 0.0, ValueError),
    ("eta_exist", -0.3, ValueError),
    ("eta_exist", 1.01, ValueError),
    ("eta_exist", NAN, ValueError),
    ("eta_exist", None, TypeError),
    # outward_bias: in [0, 1]
    ("outward_bias", -0.01, ValueError),
    ("outward_bias", 1.5, ValueError),
    ("outward_bias", NAN, ValueError),
    ("outward_bias", "1", TypeError),
    ("outward_bias", None, TypeError),
    # bools
    ("shared_reward", 1, TypeError),
    ("shared_reward", "yes", TypeError),
    ("shared_reward", None, TypeError),
    ("share_positions", 0, TypeError),
    ("share_positions", "False", TypeError),
    # rewards: finite, >= 0
    ("find_reward", -50.0, ValueError),
    ("find_reward", NAN, ValueError),
    ("find_reward", INF, ValueError),
    ("find_reward", "50", TypeError),
    ("prior_reward_scale", -0.1, ValueError),
    ("prior_reward_scale", NAN, ValueError),
    ("prior_reward_scale", True, TypeError),
]


@pytest.mark.parametrize(("field", "value", "error"), BAD_VALUES, ids=lambda v: repr(v)[:20])
def test_invalid_field_value_is_rejected_with_a_message_naming_field_and_value(field, value, error):
    with pytest.raises(error) as info:
        SearchConfig(**{field: value})
    message = str(info.value)
    assert field in message
    assert repr(value) in message


@pytest.mark.parametrize(("field", "value", "error"), BAD_VALUES[::7], ids=lambda v: repr(v)[:20])
def test_replace_and_make_config_validate_too(field, value, error):
    with pytest.raises(error, match=field):
        SearchConfig().replace(**{field: value})
    with pytest.raises(error, match=field):
        make_config("2v3", **{field: value})


@pytest.mark.parametrize(
    "overrides",
    [
        {"grid_size": 3},
        {"grid_size": 1024},
        {"n_uavs": 1, "n_targets": 1},
        {"n_uavs": 64, "n_targets": 256},
        {"target_speed": 0.0},  # static targets
        {"target_speed": 60.0},  # == uav_speed: a target moves every step
        {"p_max": 0.999, "p_fa": 0.998},
        {"p_min": 0.95},  # == p_max: closed bound
        {"eta_exist": 1.0},  # closed bound
        {"find_reward": 0, "prior_reward_scale": 0},  # ints are fine for reals
        {"cell_size_m": np.float64(10.0), "uav_speed": np.float64(15.0), "target_speed": np.float64(5.0)},
        {"outward_bias": 0.0},  # closed bounds
        {"outward_bias": 1.0},
        {"shared_reward": True, "share_positions": False},
        {"max_steps": 1},
    ],
)
def test_boundary_values_are_accepted(overrides):
    cfg = SearchConfig(**overrides)
    for name, value in overrides.items():
        assert getattr(cfg, name) == value


def test_every_motion_is_accepted():
    for motion in MOTIONS:
        assert SearchConfig().replace(motion=motion).motion == motion
    assert set(MOTIONS) == {"outward", "uniform"}


# ------------------------------------------------------------------------- outward bias and `motion`
def test_legacy_motion_names_set_the_outward_bias():
    assert make_config("4v6", motion="outward").outward_bias == 1.0
    assert make_config("4v6", motion="uniform").outward_bias == 0.0
    assert SearchConfig(outward_bias=0.3).replace(motion="uniform") == SearchConfig(outward_bias=0.0)
    assert make_config("2v3", motion="uniform", outward_bias=0.0).outward_bias == 0.0  # consistent: fine


def test_motion_names_the_kernel_of_a_bias():
    assert SearchConfig(outward_bias=1.0).motion == "outward"
    assert SearchConfig(outward_bias=0.0).motion == "uniform"
    assert SearchConfig(outward_bias=0.35).motion == "mixed"


@pytest.mark.parametrize("bad", ["random", "", "Outward", 1.0, None])
def test_an_unknown_motion_is_refused_with_the_choices(bad):
    with pytest.raises(ValueError, match="SearchConfig.motion") as info:
        make_config("4v6", motion=bad)
    assert "outward" in str(info.value) and "uniform" in str(info.value)


def test_motion_contradicting_outward_bias_is_refused():
    with pytest.raises(ValueError, match=r"motion='uniform' means outward_bias=0.0.*outward_bias=0.5"):
        SearchConfig().replace(motion="uniform", outward_bias=0.5)


def test_motion_is_not_a_field_of_the_dataclass():
    names = {f.name for f in dataclasses.fields(SearchConfig)}
    assert "outward_bias" in names and "motion" not in names
    with pytest.raises(TypeError, match="motion"):
        SearchConfig(motion="uniform")  # type: ignore[call-arg]  # migrate to outward_bias=0.0


def test_from_dict_reads_asdict_and_files_written_before_outward_bias():
    cfg = SearchConfig(grid_size=7, outward_bias=0.25, eta_exist=0.1)
    assert SearchConfig.from_dict(dataclasses.asdict(cfg)) == cfg
    old = {k: v for k, v in dataclasses.asdict(cfg).items() if k != "outward_bias"}
    assert SearchConfig.from_dict({**old, "motion": "outward"}) == cfg.replace(outward_bias=1.0)
    assert SearchConfig.from_dict({**old, "motion": "uniform"}) == cfg.replace(outward_bias=0.0)
    with pytest.raises(TypeError, match="nonsense"):
        SearchConfig.from_dict({**old, "nonsense": 1})


def test_target_speed_check_names_both_speeds():
    with pytest.raises(ValueError) as info:
        SearchConfig(uav_speed=15.0, target_speed=20.0)
    message = str(info.value)
    assert "target_speed=20.0" in message and "uav_speed=15.0" in message


def test_p_fa_check_names_both_probabilities():
    with pytest.raises(ValueError) as info:
        SearchConfig(p_max=0.5, p_fa=0.5)
    message = str(info.value)
    assert "p_fa=0.5" in message and "p_max=0.5" in message


# ------------------------------------------------------------------------------------ make_config
def test_make_config_unknown_scenario():
    with pytest.raises(ValueError, match="'8v12'") as info:
        make_config("8v12")
    for name in SCENARIOS:  # the message lists the choices
        assert name in str(info.value)


def test_make_config_unknown_override_field():
    with pytest.raises(TypeError, match="grid_sise"):
        make_config("4v6", grid_sise=10)
    with pytest.raises(TypeError, match="n_agents"):
        SearchConfig().replace(n_agents=3)


@pytest.mark.parametrize("bad", [3, None, 4.6, ["4v6"]])
def test_make_config_rejects_non_scenario_non_config(bad):
    with pytest.raises(TypeError, match=type(bad).__name__):
        make_config(bad)


def test_make_config_resolves_names_configs_and_overrides():
    assert make_config() == SearchConfig()  # default = 4v6 = the dataclass defaults
    assert make_config("4v6") == SearchConfig()
    cfg = SearchConfig(grid_size=7)
    assert make_config(cfg) is cfg
    over = make_config("2v3", grid_size=9, motion="uniform")
    assert (over.grid_size, over.motion, over.n_uavs, over.n_targets) == (9, "uniform", 2, 3)
    assert SCENARIOS["2v3"].grid_size == 15  # overriding never touches the registry


# -------------------------------------------------------------------------------------- frozen
@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(SearchConfig)])
def test_config_is_frozen(field):
    cfg = SearchConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(cfg, field, getattr(cfg, field))


def test_config_is_hashable_and_compares_by_value():
    assert hash(SearchConfig(grid_size=5)) == hash(SearchConfig(grid_size=5))
    assert SearchConfig(grid_size=5) != SearchConfig(grid_size=6)


# ------------------------------------------------------------------------------------ scenarios
def test_scenario_names():
    assert set(SCENARIOS) == {"2v3", "4v6", "6v9", "field"}


@pytest.mark.parametrize(("name", "n_uavs", "n_targets"), [("2v3", 2, 3), ("4v6", 4, 6), ("6v9", 6, 9)])
def test_paper_table_2_scenarios(name, n_uavs, n_targets):
    cfg = SCENARIOS[name]
    assert (cfg.n_uavs, cfg.n_targets) == (n_uavs, n_targets)
    # 15 km x 15 km area, 1 km cells
    assert cfg.grid_size == 15 and cfg.cell_size_m == 1000.0
    assert cfg.grid_size * cfg.cell_size_m == 15_000.0
    assert cfg.uav_speed == 60.0 and cfg.target_speed == 20.0
    assert cfg.max_steps == 200
    assert cfg.p_max == 0.95 and cfg.p_fa == 0.05
    # dt = 1000 m / 60 m/s = 16.67 s; a target covers 20 * 16.67 = 333 m = 1/3 cell a step
    assert cfg.dt == pytest.approx(1000.0 / 60.0)
    assert cfg.move_prob == pytest.approx(1.0 / 3.0)


def test_the_open_parameters_are_calibrated_and_the_hard_world_restores_the_first_default():
    """What the paper leaves open (tests/test_calibration.py ties these to results/calibration/)."""
    cfg = SearchConfig()
    assert (cfg.outward_bias, cfg.eta_exist, cfg.sensor_lambda, cfg.p_min) == (0.4, 0.1, 1.0, 0.2)
    assert cfg.motion == "mixed"
    hard = make_config("4v6", **HARD_WORLD)
    assert (hard.outward_bias, hard.eta_exist, hard.sensor_lambda, hard.p_min) == (1.0, 0.5, 0.5, 0.2)
    assert hard.motion == "outward"
    assert hard_world("4v6") == hard


def test_field_scenario_is_paper_table_7():
    cfg = SCENARIOS["field"]
    assert cfg.grid_size * cfg.cell_size_m == pytest.approx(100.0)  # 100 m x 100 m
    assert (cfg.n_uavs, cfg.n_targets) == (1, 1)
    assert cfg.uav_speed == 15.0 and cfg.target_speed == 5.0
    # 10 m cells at 15 m/s: dt = 2/3 s; the car moves 5 * 2/3 = 3.33 m = 1/3 cell a step
    assert cfg.dt == pytest.approx(10.0 / 15.0)
    assert cfg.move_prob == pytest.approx(1.0 / 3.0)
    assert cfg.p_max == 0.95 and cfg.p_fa == 0.05


@pytest.mark.parametrize(
    ("uav_speed", "target_speed", "cell", "move_prob", "dt"),
    [
        (60.0, 20.0, 1000.0, 1 / 3, 1000 / 60),
        (60.0, 60.0, 500.0, 1.0, 500 / 60),
        (10.0, 0.0, 100.0, 0.0, 10.0),
        (40.0, 10.0, 1000.0, 0.25, 25.0),  # 10 m/s * 25 s = 250 m = 1/4 cell
    ],
)
def test_move_prob_and_dt(uav_speed, target_speed, cell, move_prob, dt):
    cfg = SearchConfig(uav_speed=uav_speed, target_speed=target_speed, cell_size_m=cell)
    assert math.isclose(cfg.move_prob, move_prob)
    assert math.isclose(cfg.dt, dt)
    # move_prob = target_speed * dt / cell (the spec's definition)
    assert math.isclose(cfg.move_prob, target_speed * cfg.dt / cell, abs_tol=1e-15)


def test_from_dict_reads_a_record_without_critic_state_as_the_global_critic():
    """Records written before ``critic_state`` existed ran the plain global critic, whatever today's default."""
    record = dataclasses.asdict(SearchConfig())
    del record["critic_state"]
    assert SearchConfig().critic_state == "agent_local"
    assert SearchConfig.from_dict(record) == SearchConfig(critic_state="global")
    assert SearchConfig.from_dict(dataclasses.asdict(SearchConfig())) == SearchConfig()  # a full record round-trips


def test_the_env_card_writes_no_default_by_hand():
    """The env card names SearchConfig's fields; their defaults come from the code (the docs' generated table).

    A default written into the card drifts when the code changes (the card once said the critic's default
    input was ``"global"`` after the default had become ``"agent_local"``), so the card's table may not say
    "default" nor state a default value that only a hand could have copied (a non-integer, or 10 or more).
    """
    import re

    from sb3_mprs.envs import uav_search

    card = uav_search.__doc__ or ""
    table = card.split("=====================  ")[1:-1]  # the rows, between the table's top and bottom rules
    rows = "".join(table)
    assert rows and "default" not in rows.lower(), "the env card's table states a default; name the field instead"
    values = set()
    for field in dataclasses.fields(SearchConfig):
        value = field.default
        if isinstance(value, float) and not value.is_integer():
            values.add(f"{value:g}")
        elif isinstance(value, (int, float)) and not isinstance(value, bool) and value >= 10:
            values.add(f"{value:g}")
    written = set(re.findall(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.])", rows)) & values
    assert not written, f"the env card's table writes SearchConfig defaults by hand: {sorted(written)}"
