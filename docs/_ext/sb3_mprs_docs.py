"""Local Sphinx extension of the sb3_mprs docs.

- ``.. dataclass-table:: module.Class``: a table of a config dataclass's fields, defaults and the
  first paragraph of each field's docstring, read from the code (so the table cannot drift);
- ``.. scenario-table::``: the named scenarios of :data:`sb3_mprs.envs.config.SCENARIOS`;
- ``.. preset-table::``: the shaping presets of :data:`sb3_mprs.shaping.config.PRESETS`;
- ``.. experiment-table::`` / ``.. budget-table::``: the ready experiments of
  :data:`sb3_mprs.experiments.spec.catalogue.EXPERIMENTS` and the budgets ``QUICK`` / ``FULL``;
- ``.. cli-commands::`` / ``.. cli-options:: <subcommand>``: the subcommands of ``sb3-mprs`` and the
  options of one, read from the option dataclasses of :mod:`sb3_mprs.cli` (what ``--help`` shows);
- ``.. results-reports::``: a toctree of the reports ``sb3-mprs reproduce`` wrote to ``docs/results/``
  (only those present, so the build passes before any exists) and the command of each missing one;
- the ``source`` role: ``{source}`sb3_mprs/rollout.py``` (optionally ``path::Qualified.name``)
  links to the page ``sphinx.ext.viewcode`` renders for that file; an unknown file is a warning;
  ``x.py`` for a module that became a package ``x/`` links to the package's ``__init__.py``;
- a ``missing-reference`` handler that resolves a Python cross-reference to a *re-exported* name
  (``sb3_mprs.MPRSPPO``, ``sb3_mprs.envs.SearchConfig``, or ``SearchConfig`` inside a module that
  imports it) to the place where the object is documented.

Nothing here needs an optional extra: the docs build with ``pip install -e ".[docs]"`` alone. The
one module that imports BenchMARL (:mod:`sb3_mprs.baselines.benchmarl_bridge.backend`) is documented
through ``autodoc_mock_imports`` (``conf.py``), and a name that cannot be imported here (its module
needs a missing extra) is simply not resolved by the handler, as a name that does not exist.  Sphinx's
source analyser is kept off the mocked packages too (:func:`keep_mocked_sources_unread`), so the build
never looks an extra up and its pages are the same whether or not the extra is installed.

The table directives emit reST, so use them inside ``{eval-rst}`` blocks of a MyST page.
"""

from __future__ import annotations

import dataclasses
import glob
import importlib
import os
import pathlib
import re
import types
import typing
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.config import Config
from sphinx.errors import PycodeError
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


# ------------------------------------------------------------------------- experiments
class ExperimentTable(_TableDirective):
    """``.. experiment-table::``: every ready experiment, its methods, scenarios and run count (quick budget)."""

    def run(self) -> list[nodes.Node]:
        from sb3_mprs.experiments.methods import display_name
        from sb3_mprs.experiments.spec import EXPERIMENTS, experiment

        rows = []
        for name, template in EXPERIMENTS.items():
            spec = experiment(name)
            runs = spec.runs()
            trained = {r.training_spec().run_id for r in runs if r.kind != "heuristic"}
            rows.append(
                [
                    f"``{name}``",
                    template.description,
                    ", ".join(f"``{m}`` ({display_name(m)})" for m in template.methods),
                    ", ".join(f"``{s}``" for s in template.scenarios),
                    ", ".join(map(str, template.cooperative)) or "(all)",
                    f"{len(runs)} ({len(trained)} trained)",
                ]
            )
        header = ["target", "reproduces", "methods", "scenarios", "cooperative UAVs", "runs (quick)"]
        return self._parse(_list_table(header, rows, [9, 30, 30, 9, 9, 13]), "sb3_mprs.experiments.spec.catalogue")


class BudgetTable(_TableDirective):
    """``.. budget-table::``: the budgets by name (``BUDGETS``: ``QUICK``, ``FULL``, ``PAPER``)."""

    def run(self) -> list[nodes.Node]:
        from sb3_mprs.experiments.spec import BUDGETS

        flags = {"quick": "(default)", "full": "``--full``", "paper": "``--paper``"}
        rows = []
        for key, b in BUDGETS.items():
            final = "the last periodic one" if b.final_eval_episodes is None else f"{b.final_eval_episodes} episodes"
            rows.append(
                [
                    f":py:data:`~sb3_mprs.experiments.spec.budgets.{key.upper()}` {flags.get(key, '')}".rstrip(),
                    f"{b.budget:,}",
                    f"{b.seeds} (``0..{b.seeds - 1}``)",
                    f"{b.eval_points} (every {b.budget // b.eval_points:,} agent-steps)",
                    str(b.eval_episodes),
                    final,
                ]
            )
        header = [
            "budget",
            "agent-steps per training run",
            "seeds",
            "evaluation points",
            "episodes per evaluation",
            "final evaluation",
        ]
        return self._parse(_list_table(header, rows), "sb3_mprs.experiments.spec.budgets")


# --------------------------------------------------------------------------------- CLI
def _unwrap(hint: Any) -> tuple[Any, bool]:
    """``(type without Annotated, positional?)``."""
    positional = False
    if typing.get_origin(hint) is typing.Annotated:
        base, *extras = typing.get_args(hint)
        positional = any("Positional" in repr(e) for e in extras)
        hint = base
    return hint, positional


def _values(hint: Any) -> str:
    """What an option takes, in words: ``2v3 | 4v6``, ``INT``, ``PATH or None``, ``KEY=VALUE ...``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Literal:
        return " | ".join(str(a) for a in args)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return " or ".join([_values(rest[0]) if len(rest) == 1 else " | ".join(map(_values, rest)), "None"])
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        item = "KEY=VALUE" if args[0] is str else _values(args[0])
        return f"{item} ..." if typing.get_origin(args[0]) is not typing.Literal else f"({item}) ..."
    if hint is bool:
        return "flag"
    if isinstance(hint, type) and issubclass(hint, pathlib.PurePath):
        return "PATH"
    return getattr(hint, "__name__", str(hint)).upper()


def _default(value: Any) -> str:
    if isinstance(value, tuple):
        return " ".join(map(str, value)) or "(none)"
    return str(value)


def cli_options(name: str) -> list[dict[str, Any]]:
    """The options of ``sb3-mprs <name>``, in ``--help`` order: ``flag``, ``values``, ``default``, ``doc``.

    Flags are spelled as tyro spells them: ``out_dir`` is ``--out-dir``, a bool ``x`` is
    ``--x, --no-x``, a positional field is its name in capitals.
    """
    from sb3_mprs.cli import SUBCOMMANDS

    cls = SUBCOMMANDS[name]
    hints = typing.get_type_hints(cls, include_extras=True)
    # a field's docstring is in the class that declares it: the subcommand's, or a base's (OverrideOptions)
    attr_docs: dict[tuple[str, str], list[str]] = {}
    for klass in reversed(cls.__mro__[:-1]):
        for (qualname, attr), lines in ModuleAnalyzer.for_module(klass.__module__).find_attr_docs().items():
            if qualname == klass.__qualname__:
                attr_docs[(cls.__qualname__, attr)] = lines
    out = []
    for field in dataclasses.fields(cls):
        hint, positional = _unwrap(hints[field.name])
        dashed = field.name.replace("_", "-")
        if positional:
            flag = field.name.upper()
        elif hint is bool:
            flag = f"--{dashed}, --no-{dashed}"
        else:
            flag = f"--{dashed}"
        if field.default is not dataclasses.MISSING:
            default = _default(field.default)
        elif field.default_factory is not dataclasses.MISSING:
            default = _default(field.default_factory())
        else:
            default = "(required)"
        doc = _first_paragraph(attr_docs.get((cls.__qualname__, field.name), []))
        out.append({"flag": flag, "values": _values(hint), "default": default, "doc": doc, "positional": positional})
    return out


class CliCommands(_TableDirective):
    """``.. cli-commands::``: the subcommands of ``sb3-mprs`` with their one-line descriptions."""

    def run(self) -> list[nodes.Node]:
        from sb3_mprs.cli import SUBCOMMANDS

        rows = [
            [f"``sb3-mprs {name}``", (cls.__doc__ or "").strip().splitlines()[0], f":ref:`options <cli-{name}>`"]
            for name, cls in SUBCOMMANDS.items()
        ]
        return self._parse(_list_table(["subcommand", "what it does", ""], rows, [20, 70, 10]), "sb3_mprs.cli")


class CliOptions(_TableDirective):
    """``.. cli-options:: reproduce``: option | takes | default | meaning of one subcommand."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        from sb3_mprs.cli import SUBCOMMANDS

        name = self.arguments[0]
        if name not in SUBCOMMANDS:
            logger.warning(
                "cli-options: no subcommand %r (have %s)", name, list(SUBCOMMANDS), location=self.get_location()
            )
            return []
        rows = []
        for opt in cli_options(name):
            if not opt["doc"]:
                logger.warning(
                    "sb3-mprs %s %s has no docstring for the table", name, opt["flag"], location=self.get_location()
                )
            default = "(positional, required)" if opt["positional"] else f"``{opt['default']}``"
            doc = re.sub(r"(?<![\w`])(--[a-z][a-z-]*)", r"``\1``", opt["doc"])  # --flag, not an en dash
            rows.append([f"``{opt['flag']}``", f"``{opt['values']}``", default, doc])
        return self._parse(
            _list_table(["option", "takes", "default", "meaning"], rows, [22, 20, 14, 44]), "sb3_mprs.cli"
        )


# ------------------------------------------------------------------------------ results
REPORTS_DIR = "results"
"""Folder of the generated reports, relative to the docs source folder."""


def report_docnames(srcdir: str) -> list[str]:
    """Docnames of the reports present (``results/<name>``): the ready experiments' order first, then the rest."""
    from sb3_mprs.experiments.spec import EXPERIMENTS

    found = sorted(
        os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(srcdir, REPORTS_DIR, "*.md"))
    )
    order = {name: i for i, name in enumerate(EXPERIMENTS)}
    found.sort(key=lambda n: (order.get(n, len(order)), n))
    return [f"{REPORTS_DIR}/{n}" for n in found]


class ResultsReports(_TableDirective):
    """``.. results-reports::``: a toctree of the reports present and, per ready experiment, its report or command."""

    def run(self) -> list[nodes.Node]:
        from sb3_mprs.experiments.spec import EXPERIMENTS

        present = report_docnames(self.env.srcdir)
        lines: list[str] = []
        if present:
            lines += [".. toctree::", "   :hidden:", ""]  # navigation; the table below links them
            lines += [f"   {doc}" for doc in present]
            lines.append("")
        rows = []
        for name, template in EXPERIMENTS.items():
            doc = f"{REPORTS_DIR}/{name}"
            report = f":doc:`docs/{doc}.md <{doc}>`" if doc in present else "not generated yet"
            rows.append(
                [
                    f"``{name}``",
                    template.description,
                    report,
                    f"``sb3-mprs reproduce {name} --report-dir docs/results``",
                ]
            )
        lines += _list_table(["target", "reproduces", "report", "command"], rows, [9, 41, 15, 35])
        return self._parse(lines, "sb3_mprs.experiments.spec.catalogue")


def reread_results(app: Sphinx, env, added, changed, removed) -> list[str]:
    """Re-read the results page on every build: the reports present may have changed without it."""
    return ["results"] if "results" in env.found_docs else []


# ------------------------------------------------------------------------------ {source}
def source_role(name, rawtext, text, lineno, inliner, options=None, content=None):
    """``{source}`path/to/file.py``` or ``{source}`path/to/file.py::Qualified.name``` -> viewcode page."""
    env = inliner.document.settings.env
    path, _, qualname = text.partition("::")
    path = path.strip()
    if path.endswith(".py") and os.path.isfile(os.path.join(REPO_ROOT, path[: -len(".py")], "__init__.py")):
        path = f"{path[: -len('.py')]}/__init__.py"  # a module that became a package: the package's page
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
    """The object at ``dotted`` (module prefix imported, the rest by getattr), or None.

    ``None`` also when importing it needs a missing optional extra (an ``ImportError`` from the
    import or from a lazy module attribute): a reference to it is left as plain text.
    """
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except (AttributeError, ImportError):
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


def keep_mocked_sources_unread(app: Sphinx, config: Config) -> None:
    """Make Sphinx's source analyser refuse the modules of ``autodoc_mock_imports``, as when they are not installed.

    autodoc reads the source of a class's bases (for ``__init__`` overloads), a mocked one too (``UAVSearchTask``'s
    BenchMARL base): :class:`~sphinx.pycode.ModuleAnalyzer` imports its module outside the mock, for real when the
    extra is installed.  Refused, it is never imported, and the pages cannot depend on the extra being installed.
    """
    mocked = tuple(config.autodoc_mock_imports)
    read = ModuleAnalyzer.for_module.__func__  # type: ignore[attr-defined]
    if getattr(read, "mocked", None) is not None:  # already guarded (a second build in this process)
        read = read.unguarded

    def for_module(cls: type[ModuleAnalyzer], modname: str) -> ModuleAnalyzer:
        if any(modname == name or modname.startswith(name + ".") for name in mocked):
            raise PycodeError(f"{modname} is mocked (autodoc_mock_imports): its source is not read")
        return read(cls, modname)

    for_module.mocked = mocked  # type: ignore[attr-defined]
    for_module.unguarded = read  # type: ignore[attr-defined]
    ModuleAnalyzer.for_module = classmethod(for_module)  # type: ignore[method-assign, assignment]


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("dataclass-table", DataclassTable)
    app.add_directive("scenario-table", ScenarioTable)
    app.add_directive("preset-table", PresetTable)
    app.add_directive("experiment-table", ExperimentTable)
    app.add_directive("budget-table", BudgetTable)
    app.add_directive("cli-commands", CliCommands)
    app.add_directive("cli-options", CliOptions)
    app.add_directive("results-reports", ResultsReports)
    app.connect("env-get-outdated", reread_results)
    app.add_role("source", source_role)
    app.connect("missing-reference", resolve_reexport)
    app.connect("config-inited", keep_mocked_sources_unread)
    return {"version": "0.1", "parallel_read_safe": True, "parallel_write_safe": True}
