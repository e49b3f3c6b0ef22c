"""Configuration of the search world: :class:`SearchConfig` and the named scenarios."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sb3_mprs._validation import check_bool, check_choice, check_int, check_real
from sb3_mprs.envs.belief import MOTION_BIAS

MOTIONS = ("outward", "uniform")
"""Legacy kernel names, accepted as ``motion=`` overrides (see :attr:`SearchConfig.outward_bias`)."""
LOCAL_OBSERVATIONS = ("rich", "paper")
"""Choices of :attr:`SearchConfig.local_obs`."""
CRITIC_STATES = ("global", "agent_id", "agent_local")
"""Choices of :attr:`SearchConfig.critic_state`."""


@dataclass(frozen=True)
class SearchConfig:
    """Parameters of :class:`~sb3_mprs.envs.UAVSearchEnv`.

    Defaults follow Table 2 of Hong et al. (2025), the ``"4v6"`` scenario.  What the paper leaves open
    (:attr:`outward_bias`, :attr:`eta_exist`, the footprint :attr:`sensor_lambda` / :attr:`p_min`) is
    calibrated to the paper's own heuristic and episode-length numbers (``benchmarks/calibrate.py``);
    :data:`HARD_WORLD` gives back the first, harder default.  All distances on the grid are in cells;
    ``cell_size_m`` and the two speeds set the time step and how often a target moves.
    """

    grid_size: int = 15
    """Cells per side of the square search area."""
    cell_size_m: float = 1000.0
    """Side of one cell in metres (Table 2: 15 km x 15 km over 15 cells)."""
    n_uavs: int = 4
    """Number of UAVs (agents ``uav_0 .. uav_{n-1}``)."""
    n_targets: int = 6
    """Number of moving targets, each with its own belief map."""
    uav_speed: float = 60.0
    """UAV ground speed in m/s; one step is the time to fly one cell, ``dt = cell_size_m / uav_speed``."""
    target_speed: float = 20.0
    """Target speed in m/s; a target moves one cell in a step with probability
    ``target_speed * dt / cell_size_m`` (= 1/3 by default)."""
    max_steps: int = 200
    """Episode length: the episode is *truncated* (not terminated) after this many steps."""
    p_max: float = 0.95
    """Detection probability at the centre of the sensor footprint."""
    p_fa: float = 0.05
    """False-alarm probability of one observed cell."""
    sensor_lambda: float = 1.0
    """Attenuation of ``pD(d) = p_max * exp(-d / sensor_lambda)``, ``d`` in cells (Fig. 2's graded model).  With
    ``p_min = 0.2`` the default footprint is the 3 x 3 block: the own cell at 0.95, its edge neighbours at 0.35 and
    its corners at 0.23 (calibrated, see :data:`HARD_WORLD` for the own-cell footprint of the first default)."""
    p_min: float = 0.2
    """Cells with ``pD < p_min`` are outside the footprint (the paper's "minimum effective detection probability")."""
    eta_exist: float = 0.1
    """Posterior threshold: a true detection confirms a find when the cell's posterior reaches it.  Calibrated with
    :attr:`outward_bias` and the footprint to the paper's heuristic and episode-length numbers (the env card's
    calibration section, ``benchmarks/calibrate.py``); the first default was 0.5."""
    outward_bias: float = 0.4
    """Outward bias ``b`` in ``[0, 1]`` of the target motion kernel, shared by the simulator and the belief
    filter: a moving target steps to neighbour ``d`` with probability ``(1 - b) / 8 + b * A_d / sum(A)``,
    ``A_d`` = 1 when the step does not bring it closer (Euclidean) to its start cell.  ``b = 0`` is the
    paper's uniform transition equation, ``b = 1`` the strict outward kernel (``motion="outward"``, the first
    default); 0.4 is calibrated (see :attr:`eta_exist`); the kernel is in :mod:`sb3_mprs.envs.belief`.
    ``motion="outward"`` / ``"uniform"`` (overrides, ``replace``) set 1 / 0."""
    shared_reward: bool = False
    """If True every UAV receives the team reward (sum of all UAVs' base rewards)."""
    share_positions: bool = True
    """If True a UAV's local observation includes its teammates' positions (``local_obs="rich"`` only)."""
    local_obs: str = "rich"
    """The actor's ``obs["local"]``: ``"rich"`` (own pose, agent one-hot, time, remaining targets, a per-action
    lookahead, teammates' cells, the coverage map) or ``"paper"`` (Hong et al. 2025, Sec. 3.2: own pose and
    every target's belief map, nothing else); :class:`~sb3_mprs.envs.state.LocalLayout` lists the blocks."""
    critic_state: str = "agent_local"
    """The critic's ``obs["state"]`` of each UAV: ``"global"`` (the global state, the same for every UAV of a
    world), ``"agent_id"`` (followed by the UAV's one-hot) or ``"agent_local"`` (followed by the one-hot and
    the UAV's own ``obs["local"]``: the agent-specific "AS" state of Yu et al. 2022).  ``env.state()`` and
    ``state_space`` stay the global state; :class:`~sb3_mprs.envs.state.StateLayout` decodes either.  The
    default was chosen by measurement (the env page's observation options give the figures); the first
    default was ``"global"``."""
    find_reward: float = 50.0
    """Reward for each target a UAV finds."""
    prior_reward_scale: float = 20.0
    """Scale of the prior-probability reward ``scale * C(q_uav)``."""

    def __post_init__(self) -> None:
        _check_int(self, "grid_size", 3, 1024)
        _check_real(self, "cell_size_m", 0.0, math.inf, low_open=True)
        _check_int(self, "n_uavs", 1, 64)
        _check_int(self, "n_targets", 1, 256)
        _check_real(self, "uav_speed", 0.0, math.inf, low_open=True)
        _check_real(self, "target_speed", 0.0, math.inf)
        if self.target_speed > self.uav_speed:
            raise ValueError(
                f"SearchConfig.target_speed must be <= uav_speed (a target moves at most one cell a "
                f"step), got target_speed={self.target_speed!r} > uav_speed={self.uav_speed!r}"
            )
        _check_int(self, "max_steps", 1, 1_000_000)
        _check_real(self, "p_max", 0.0, 1.0, low_open=True, high_open=True)
        _check_real(self, "p_fa", 0.0, 1.0, low_open=True, high_open=True)
        if self.p_fa >= self.p_max:
            raise ValueError(
                f"SearchConfig.p_fa must be < p_max (a detection must be evidence for a target), "
                f"got p_fa={self.p_fa!r} >= p_max={self.p_max!r}"
            )
        _check_real(self, "sensor_lambda", 0.0, math.inf, low_open=True)
        _check_real(self, "p_min", 0.0, self.p_max, low_open=True)
        _check_real(self, "eta_exist", 0.0, 1.0, low_open=True)
        _check_real(self, "outward_bias", 0.0, 1.0)
        check_choice("SearchConfig.local_obs", self.local_obs, LOCAL_OBSERVATIONS)
        check_choice("SearchConfig.critic_state", self.critic_state, CRITIC_STATES)
        for name in ("shared_reward", "share_positions"):
            check_bool(f"SearchConfig.{name}", getattr(self, name))
        _check_real(self, "find_reward", 0.0, math.inf)
        _check_real(self, "prior_reward_scale", 0.0, math.inf)

    @property
    def move_prob(self) -> float:
        """Probability that a target moves to a neighbour cell in one step."""
        return self.target_speed / self.uav_speed

    @property
    def dt(self) -> float:
        """Duration of one step in seconds."""
        return self.cell_size_m / self.uav_speed

    @property
    def motion(self) -> str:
        """The kernel's name: ``"outward"`` (``outward_bias == 1``), ``"uniform"`` (``== 0``) or ``"mixed"``."""
        return {1.0: "outward", 0.0: "uniform"}.get(self.outward_bias, "mixed")

    @classmethod
    def from_dict(cls, fields: Mapping[str, Any]) -> SearchConfig:
        """A config from ``dataclasses.asdict`` output, older files included (``motion`` -> ``outward_bias``;
        a record without ``critic_state`` predates the option, so its critic read the plain global state).

        :raises TypeError: unknown field names
        :raises ValueError: a value out of range, or a ``motion`` that contradicts an ``outward_bias``
        """
        fields = dict(fields)
        fields.setdefault("critic_state", "global")  # written before the option (and its "agent_local" default)
        return cls(**_migrate(fields))

    def replace(self, **overrides: Any) -> SearchConfig:
        """Return a copy with ``overrides`` applied (validated); unknown names raise ``TypeError``.

        The legacy name ``motion`` is accepted: ``motion="outward"`` / ``"uniform"`` sets ``outward_bias``
        to 1 / 0.
        """
        overrides = _migrate(overrides)
        unknown = set(overrides) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(
                f"unknown SearchConfig field(s) {sorted(unknown)}; valid fields: "
                f"{[f.name for f in dataclasses.fields(self)]}"
            )
        return dataclasses.replace(self, **overrides)


def _migrate(fields: dict[str, Any]) -> dict[str, Any]:
    """``fields`` with the legacy ``motion`` (before ``outward_bias``) turned into its bias."""
    if "motion" not in fields:
        return fields
    fields = dict(fields)
    motion = fields.pop("motion")
    check_choice("SearchConfig.motion", motion, MOTIONS)
    bias = MOTION_BIAS[motion]
    if "outward_bias" in fields and fields["outward_bias"] != bias:
        raise ValueError(
            f"SearchConfig.motion={motion!r} means outward_bias={bias!r}, which contradicts "
            f"outward_bias={fields['outward_bias']!r}; give only outward_bias"
        )
    fields["outward_bias"] = bias
    return fields


def _check_int(cfg: SearchConfig, name: str, low: int, high: int) -> None:
    check_int(f"SearchConfig.{name}", getattr(cfg, name), low, high)


def _check_real(
    cfg: SearchConfig,
    name: str,
    low: float,
    high: float,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    check_real(f"SearchConfig.{name}", getattr(cfg, name), low, high, low_open=low_open, high_open=high_open)


# The "field" scenario is the paper's physical test (Table 7): 100 m x 100 m, one UAV at 15 m/s,
# one car at 5 m/s.  We use 10 m cells (a 10 x 10 grid): at 5 m height a camera sees roughly one
# 10 m cell, so the field keeps the own-cell footprint (sensor_lambda 0.5: nothing beyond the cell
# reaches p_min), and one step is then 0.67 s of flight; the car moves a cell with probability 1/3.
SCENARIOS: dict[str, SearchConfig] = {
    "2v3": SearchConfig(n_uavs=2, n_targets=3),
    "4v6": SearchConfig(n_uavs=4, n_targets=6),
    "6v9": SearchConfig(n_uavs=6, n_targets=9),
    "field": SearchConfig(
        grid_size=10,
        cell_size_m=10.0,
        n_uavs=1,
        n_targets=1,
        uav_speed=15.0,
        target_speed=5.0,
        max_steps=100,
        sensor_lambda=0.5,
    ),
}


def make_config(scenario_or_config: str | SearchConfig = "4v6", **overrides: Any) -> SearchConfig:
    """Resolve a scenario name (``"2v3"``, ``"4v6"``, ``"6v9"``, ``"field"``) or a config, then apply overrides."""
    if isinstance(scenario_or_config, SearchConfig):
        base = scenario_or_config
    elif isinstance(scenario_or_config, str):
        if scenario_or_config not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario_or_config!r}; choose one of {sorted(SCENARIOS)}")
        base = SCENARIOS[scenario_or_config]
    else:
        raise TypeError(
            f"scenario_or_config must be a scenario name or a SearchConfig, got {type(scenario_or_config).__name__}"
        )
    return base.replace(**overrides) if overrides else base


HARD_WORLD: dict[str, Any] = {
    "outward_bias": 1.0,
    "eta_exist": 0.5,
    "sensor_lambda": 0.5,
    "p_min": 0.2,
    "critic_state": "global",
}
"""The overrides of the *hard* world, the first default before the calibration: the strict outward kernel, the
confirmation threshold 0.5, the own-cell footprint and the plain global critic input
(``make_config("4v6", **HARD_WORLD)``, or :func:`hard_world`).  The reports under ``docs/results/hard_world/``
were made there; how the heuristic teams score in it is in the env page's calibration table."""


def hard_world(scenario_or_config: str | SearchConfig = "4v6", **overrides: Any) -> SearchConfig:
    """The hard variant of a scenario: :func:`make_config` with :data:`HARD_WORLD`, then ``overrides``."""
    return make_config(scenario_or_config, **{**HARD_WORLD, **overrides})
