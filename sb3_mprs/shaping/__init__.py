"""Multi-potential-field fusion reward shaping: potentials and fusion rule (pure numpy), config, SB3 callback."""

from sb3_mprs.shaping.config import PRESET_NAMES, PRESETS, ShapingConfig, resolve_preset
from sb3_mprs.shaping.fields import Potential
from sb3_mprs.shaping.potentials import FIELDS, compute_potentials

__all__ = ["FIELDS", "PRESETS", "PRESET_NAMES", "Potential", "ShapingConfig", "compute_potentials", "resolve_preset"]
