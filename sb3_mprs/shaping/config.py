"""``ShapingConfig`` and the paper's Table 4 ablations as named presets."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sb3_mprs._validation import check_bool, check_choice, check_int, check_real
from sb3_mprs.shaping.fields import Potential
from sb3_mprs.shaping.potentials import FIELDS

ADVANTAGE_READINGS = ("shaped", "base")
CORRELATES = ("potential", "shaping_term")

_RECORDED_IF_SET: dict[str, Any] = {"correlate": "potential"}
"""Fields added after run ids were first published, with their defaults: :meth:`ShapingConfig.record` lists one
only when it differs from its default, so every run id made before it existed stays the same."""


@dataclass(frozen=True)
class ShapingConfig:
    """Multi-potential-field fusion reward shaping (Hong et al. 2025, Section 3.3; Algorithm 1).

    ``R_total = R_base + scale * sum_f w_f (gamma * phi_f(s') - phi_f(s))`` with the weights
    ``w = alpha / sum(alpha)`` (the mean of a Dirichlet), ``alpha_f += eta * rho_f`` after every
    rollout past the warm-up, ``rho`` the clipped, normalised Pearson correlations between each
    field's potential and the rollout advantages.

    The fused set is the search world's fields named in ``fields`` followed by the user's ``potentials``
    (:class:`~sb3_mprs.shaping.Potential`, any env), one rule for all.
    """

    fields: tuple[str, ...] = None  # type: ignore[assignment]  # None: resolved in __post_init__
    """The search world's potential fields to fuse, a subset of ``("edge", "pmax", "pcov")``; default: all three,
    or none when ``potentials`` are given; empty with no ``potentials`` = no shaping."""
    potentials: tuple[Potential, ...] = ()
    """User potentials to fuse (:class:`~sb3_mprs.shaping.Potential`: a name and ``(B, S) -> (B,)`` over global
    states), after ``fields``; the way to shape a foreign env."""
    warmup_rollouts: int = 40
    """Rollouts trained on the base reward only before shaping starts (paper: 40)."""
    adaptive: bool = True
    """Adapt the fusion weights after the warm-up (False: keep the initial weights)."""
    eta: float = 0.5
    """Learning rate of the Dirichlet parameters."""
    alpha_init: float = 1.0
    """Initial Dirichlet parameter of every field (uniform start)."""
    scale: float = 10.0
    """Shaping scale ``k`` (the base reward is 20 x coverage per step plus 50 per find)."""
    c0: float = 1.0
    """Scale factor of the per-UAV potential ``C0 / (d + 1)``."""
    steepness: float = 10.0
    """Steepness ``a`` of the sigmoid ``1 / (1 + exp(-a (x - c)))`` applied to the mean per-UAV potential."""
    centre: float = 0.3
    """Centre ``c`` of that sigmoid (0.3: a mean distance of about 2.3 cells maps to 0.5)."""
    support_threshold: float = 0.005
    """A cell belongs to a target's probability region (``phi_edge``) when its belief is at least this."""
    advantage: str = "base"
    """Advantages the correlation reads: ``"base"`` (GAE of the base reward with the same critic) or
    ``"shaped"`` (the advantages PPO trains on, the paper's literal reading).  Why ``"base"`` is the
    default, and how both readings are biased, is in the algorithm page's implementation details."""
    correlate: str = "potential"
    """What each field's correlation with the advantages reads: ``"potential"``, ``phi_f(s_t)`` (the paper's), or
    ``"shaping_term"``, the field's own term ``gamma * phi_f(s_{t+1}) - phi_f(s_t)`` (this package's variant: for
    an accurate critic a state's potential is uncorrelated with its advantage in expectation, the term need not be)."""

    def __post_init__(self) -> None:
        if isinstance(self.potentials, Potential):
            raise TypeError("ShapingConfig.potentials must be a tuple of Potential objects, got one Potential")
        object.__setattr__(self, "potentials", tuple(self.potentials))
        for p in self.potentials:
            if not isinstance(p, Potential):
                raise TypeError(
                    f"ShapingConfig.potentials must hold sb3_mprs.shaping.Potential objects (a name and a function "
                    f"(B, S) -> (B,)), got {p!r}"
                )
        if self.fields is None:
            object.__setattr__(self, "fields", () if self.potentials else FIELDS)
        if isinstance(self.fields, str):
            raise TypeError(f"ShapingConfig.fields must be a tuple of field names, got the string {self.fields!r}")
        object.__setattr__(self, "fields", tuple(self.fields))
        unknown = [f for f in self.fields if f not in FIELDS]
        if unknown or len(set(self.fields)) != len(self.fields):
            raise ValueError(f"ShapingConfig.fields must be distinct names from {FIELDS}, got {self.fields!r}")
        names = self.names
        if len(set(names)) != len(names):
            raise ValueError(f"ShapingConfig: the fused potentials need distinct names, got {list(names)}")
        check_int("ShapingConfig.warmup_rollouts", self.warmup_rollouts, 0)
        check_bool("ShapingConfig.adaptive", self.adaptive)
        check_real("ShapingConfig.eta", self.eta, 0.0)
        check_real("ShapingConfig.alpha_init", self.alpha_init, 0.0, low_open=True)
        check_real("ShapingConfig.scale", self.scale, 0.0)
        check_real("ShapingConfig.c0", self.c0, 0.0, low_open=True)
        check_real("ShapingConfig.steepness", self.steepness, 0.0, low_open=True)
        check_real("ShapingConfig.centre", self.centre)
        check_real("ShapingConfig.support_threshold", self.support_threshold, 0.0, 1.0, low_open=True)
        check_choice("ShapingConfig.advantage", self.advantage, ADVANTAGE_READINGS)
        check_choice("ShapingConfig.correlate", self.correlate, CORRELATES)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the fused potentials, in order: ``fields``, then the ``potentials``' names."""
        return (*self.fields, *(p.name for p in self.potentials))

    @property
    def enabled(self) -> bool:
        """Whether any shaping reward is added."""
        return bool(self.names) and self.scale > 0.0

    def record(self) -> dict[str, Any]:
        """The config as JSON-able fields (run specs hash it): every field but ``potentials``, and a field added
        since run ids were published only when it is not at its default (:data:`_RECORDED_IF_SET`).

        :raises ValueError: the config holds user potentials, functions that a run spec cannot record
        """
        if self.potentials:
            raise ValueError(
                f"a ShapingConfig with user potentials {[p.name for p in self.potentials]} cannot be recorded as "
                f"JSON (a potential is a function); run it from Python with MPRSPPO(shaping=...)"
            )
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "potentials"}
        out["fields"] = list(self.fields)
        for name, default in _RECORDED_IF_SET.items():
            if out[name] == default:
                del out[name]
        return out

    def replace(self, **overrides: Any) -> ShapingConfig:
        """A validated copy with ``overrides`` applied."""
        return dataclasses.replace(self, **overrides)


#: The paper's Table 4 (plus IPPO): preset name -> (shaping, centralised critic).
PRESETS: dict[str, tuple[ShapingConfig, bool]] = {
    "mprs": (ShapingConfig(), True),
    "no_warmup": (ShapingConfig(warmup_rollouts=0), True),
    "fixed": (ShapingConfig(adaptive=False), True),
    "edge": (ShapingConfig(fields=("edge",)), True),
    "pmax": (ShapingConfig(fields=("pmax",)), True),
    "pcov": (ShapingConfig(fields=("pcov",)), True),
    "none": (ShapingConfig(fields=()), True),
    "ippo": (ShapingConfig(fields=()), False),
}

#: Display names of the presets, as in the paper's tables.
PRESET_NAMES = {
    "mprs": "MPRS-MAPPO",
    "no_warmup": "NoWarmup",
    "fixed": "Multi-PF-Fixed",
    "edge": "Single-PF1 (edge)",
    "pmax": "Single-PF2 (pmax)",
    "pcov": "Single-PF3 (pcov)",
    "none": "MAPPO (no shaping)",
    "ippo": "IPPO",
}


def shaping_takes_effect(preset: str, overrides: Mapping[str, Any]) -> bool:
    """Whether ``overrides`` of a preset's :class:`ShapingConfig` change how a run of it trains: a preset whose
    shaping is on (they tune it, or turn it off), or one whose shaping is off that they turn on (``fields=[...]``).

    A preset whose shaping is off (``none`` = MAPPO, ``ippo``: no potential fields) and stays off reads no field of
    its config, so ``eta``, ``scale``, ``warmup_rollouts``... would change its run id and nothing else.  Overrides
    that do not build a config (a bad key or value) count as taking effect: their own check names them.
    """
    if preset not in PRESETS:
        return False
    config, _ = PRESETS[preset]
    if not overrides:
        return False
    try:
        return config.enabled or config.replace(**dict(overrides)).enabled
    except (TypeError, ValueError):
        return True


def resolve_preset(shaping: str | ShapingConfig | None) -> tuple[ShapingConfig, bool | None]:
    """A preset name or a config -> (config, centralised critic or None when the caller decides)."""
    if shaping is None:
        shaping = "mprs"
    if isinstance(shaping, ShapingConfig):
        return shaping, None
    if isinstance(shaping, str):
        if shaping not in PRESETS:
            raise ValueError(
                f"unknown shaping preset {shaping!r}; choose one of {sorted(PRESETS)} or pass a ShapingConfig"
            )
        return PRESETS[shaping]
    raise TypeError(f"shaping must be a preset name or a ShapingConfig, got {type(shaping).__name__}")
