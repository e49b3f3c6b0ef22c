"""Local Sphinx extension of the sb3_mprs docs.

- ``.. dataclass-table:: module.Class``: a table of a config dataclass's fields, defaults and the
  first paragraph of each field's docstring, read from the code (so the table cannot drift);
- ``.. scenario-table::``: the named scenarios of :data:`sb3_mprs.envs.config.SCENARIOS`;
- ``.. preset-table::``: the shaping presets of :data:`sb3_mprs.shaping.config.PRESETS`;
- the ``source`` role: ``{source}`sb3_mprs/vec_env.py``` (optionally ``path::Qualified.name``)
  links to the page ``sphinx.ext.viewcode`` renders for that file; an unknown file is a warning;
- a ``missing-reference`` handler that resolves a Python cross-reference to a *re-exported* name
  (``sb3_mprs.MPRSPPO``, ``sb3_mprs.envs.SearchConfig``, or ``SearchConfig`` inside a module that
  imports it) to the place where the object is documented.

The three table directives emit reST, so use them inside ``{eval-rst}`` blocks of a MyST page.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.pycode import ModuleAnalyzer
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import make_refnode, nested_parse_with_titles

logger = logging.getLogger(__name__)
REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


# --------------------------------------------------------------------------------- tables
def _list_table(header: list[str], rows: list[list[str]], widths: list[int] | None = None) -> list[str]:
    lines = [".. list-table::", "   :header-rows: 1"]
    if widths:
        lines.append(f"   :widths: {' '.join(map(str, widths))}")
    lines.append("")
    for row in [header, *rows]:
        for i, cell in enumerate(row):
            lines.append(f"   {'*' if i == 0 else ' '} - {cell}")
    return lines


class _TableDirective(SphinxDirective):
    def _parse(self, lines: list[str], *modules: str) -> list[nodes.Node]:
        for modname in modules:  # rebuild the page when the code behind the table changes
            path = getattr(importlib.import_module(modname), "__file__", None)
            if path:
                self.env.note_dependency(path)
        container = nodes.container()
        nested_parse_with_titles(self.state, StringList(lines, source="<generated table>"), container)
        return container.children


def _first_paragraph(lines: list[str]) -> str:
    para: list[str] = []
    for line in lines:
        if not line.strip():
            if para:
                break
            continue
        para.append(line.strip())
    return " ".join(para)


class DataclassTable(_TableDirective):
    """``.. dataclass-table:: sb3_mprs.envs.config.SearchConfig``: field | default | meaning."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        modname, _, clsname = self.arguments[0].rpartition(".")
        cls = getattr(importlib.import_module(modname), clsname)
        attr_docs = ModuleAnalyzer.for_module(cls.__module__).find_attr_docs()
        rows = []
        for field in dataclasses.fields(cls):
            if field.default is not dataclasses.MISSING:
                default = field.default
            elif field.default_factory is not dataclasses.MISSING:
                default = field.default_factory()
            else:
                default = "(required)"
            doc = _first_paragraph(attr_docs.get((cls.__qualname__, field.name), []))
            if not doc:
                logger.warning(
                    "%s.%s has no docstring for the table", self.arguments[0], field.name, location=self.get_location()
                )
            rows.append([f":py:attr:`~{self.arguments[0]}.{field.name}`", f"``{default!r}``", doc or ""])
        return self._parse(_list_table(["field", "default", "meaning"], rows, [18, 14, 68]), cls.__module__)


def _fmt(value: float) -> str:
    return f"{value:g}"


class ScenarioTable(_TableDirective):
    """``.. scenario-table::``: every entry of ``SCENARIOS`` and the quantities that follow from it."""

    def run(self) -> list[nodes.Node]:
        from sb3_mprs.envs.config import SCENARIOS

        rows = []
        for name, c in SCENARIOS.items():
            side_m = c.grid_size * c.cell_size_m
            area = f"{_fmt(side_m / 1000)} km" if side_m >= 1000 else f"{_fmt(side_m)} m"
            rows.append(
                [
                    f'``"{name}"``',
                    f"{c.grid_size} x {c.grid_size}",
                    f"{_fmt(c.cell_size_m)} m",
                    f"{area} x {area}",
                    str(c.n_uavs),
                    str(c.n_targets),
                    f"{_fmt(c.uav_speed)} / {_fmt(c.target_speed)} m/s",
                    f"{c.dt:.3g} s",
                    f"{c.move_prob:.3g}",
                    str(c.max_steps),
                ]
            )
        header = [
            "scenario",
            "grid",
            "cell size",
            "area",
            "UAVs",
            "targets",
            "UAV / target speed",
            "step ``dt``",
            "target move prob.",
            "``max_steps``",
        ]
        return self._parse(_list_table(header, rows), "sb3_mprs.envs.config")


class PresetTable(_TableDirective):
    """``.. preset-table::``: every entry of ``PRESETS`` with its display name (``PRESET_NAMES``)."""

    def run(self) -> list[nodes.Node]:
        from sb3_mprs.shaping.config import PRESET_NAMES, PRESETS, ShapingConfig

        default = ShapingConfig()
        rows = []
        for name, (cfg, centralised) in PRESETS.items():
            changed = [
                f"``{f.name}={getattr(cfg, f.name)!r}``"
                for f in dataclasses.fields(cfg)
                if getattr(cfg, f.name) != getattr(default, f.name)
            ]
            rows.append(
                [
                    f'``"{name}"``',
                    PRESET_NAMES.get(name, ""),
                    ", ".join(f"``{f}``" for f in cfg.fields) or "(none)",
                    str(cfg.warmup_rollouts) if cfg.enabled else "--",
                    ("yes" if cfg.adaptive else "no") if len(cfg.fields) > 1 else "--",
                    '``"state"`` (centralised)' if centralised else '``"local"``',
                    ", ".join(changed) or "(defaults)",
                ]
            )
        header = [
            "preset",
            "paper name",
            "fields",
            "warm-up rollouts",
            "adaptive weights",
            "critic reads",
            "differs from ``ShapingConfig()``",
        ]
        return self._parse(_list_table(header, rows), "sb3_mprs.shaping.config")


# ------------------------------------------------------------------------------ {source}
def source_role(name, rawtext, text, lineno, inliner, options=None, content=None):
    """``{source}`path/to/file.py``` or ``{source}`path/to/file.py::Qualified.name``` -> viewcode page."""
    env = inliner.document.settings.env
    path, _, qualname = text.partition("::")
    path = path.strip()
    if not (path.endswith(".py") and os.path.isfile(os.path.join(REPO_ROOT, path))):
        msg = inliner.reporter.warning(f"source: no such Python file in the repository: {path!r}", line=lineno)
        return [inliner.problematic(rawtext, rawtext, msg)], [msg]
    module = path[: -len(".py")].replace("/", ".").removesuffix(".__init__")
    prefix = "../" * env.docname.count("/")
    uri = f"{prefix}_modules/{module.replace('.', '/')}.html" + (f"#{qualname}" if qualname else "")
    label = path + (f"::{qualname}" if qualname else "")
    ref = nodes.reference(rawtext, "", refuri=uri, classes=["source-link"])
    ref += nodes.literal(label, label)
    return [ref], []


# ------------------------------------------------------------------- re-exported names
def _import(dotted: str) -> Any:
    """The object at ``dotted`` (module prefix imported, the rest by getattr), or None."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _canonical(obj: Any) -> str | None:
    obj = getattr(obj, "fget", obj)  # a property: its getter
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(module, str) and isinstance(qualname, str) and "<" not in qualname:
        return f"{module}.{qualname}"
    return None


def resolve_reexport(app: Sphinx, env, node, contnode):
    if node.get("refdomain") != "py" or not node.get("reftarget"):
        return None
    domain = env.get_domain("py")
    target = node["reftarget"].lstrip("~.")
    modname, clsname = node.get("py:module"), node.get("py:class")
    candidates = []
    if modname and clsname:
        candidates.append(f"{modname}.{clsname}.{target}")
    if modname:
        candidates.append(f"{modname}.{target}")
    candidates.append(target)
    for dotted in candidates:
        if not dotted.startswith("sb3_mprs"):
            continue
        obj = _import(dotted)
        if obj is None:
            continue
        name = _canonical(obj)
        if name is None or name not in domain.objects:  # data: find the documented name bound to it
            name = next(
                (
                    full
                    for full, entry in domain.objects.items()
                    if entry.objtype in ("data", "attribute") and _import(full) is obj
                ),
                None,
            )
        if name is not None and name in domain.objects:
            entry = domain.objects[name]
            return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, name)
    return None


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("dataclass-table", DataclassTable)
    app.add_directive("scenario-table", ScenarioTable)
    app.add_directive("preset-table", PresetTable)
    app.add_role("source", source_role)
    app.connect("missing-reference", resolve_reexport)
    return {"version": "0.1", "parallel_read_safe": True, "parallel_write_safe": True}
