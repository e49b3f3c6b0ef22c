"""The package's import structure: layers from the world up to the command line, no cycles, small modules.

Every import counts, the function-level and ``TYPE_CHECKING`` ones included (a lazy import that closes a
circle is still a circle). The graph is read from the source with :mod:`ast`, so nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_mprs"

# bottom to top: a module may import from its own layer or a lower one (the package's __init__, which
# re-exports the public names, sits above everything and nothing imports it)
LAYERS: tuple[tuple[str, ...], ...] = (
    ("_arrays", "_files", "_lazy", "_rng", "_test_hooks", "_validation", "_version"),
    ("envs",),
    ("rollout", "evaluation", "vec_env", "batched_vec_env", "shaping", "team_evaluation"),
    ("torch_layers", "policies"),
    ("mprs_ppo", "deploy", "baselines"),
    ("experiments",),
    ("cli",),
)
MAX_LINES = 500


def _modules(root: Path) -> dict[str, Path]:
    out = {}
    for path in root.rglob("*.py"):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    modules = _modules(root)

    def owner(name: str) -> str | None:  # the module of the package that defines the imported name
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    prefix = ".".join(base + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                targets = [prefix] + [f"{prefix}.{alias.name}" for alias in node.names]
            for target in targets:
                found = owner(target)
                if found and found != name:
                    deps.add(found)
        graph[name] = deps
    return graph


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) == 1:
        return None  # the package itself
    for index, names in enumerate(LAYERS):
        if parts[1] in names:
            return index
    raise AssertionError(f"{module} is in no layer of tests/test_layers.py: add its top-level name to LAYERS")


def _is_package_of(parent: str, child: str) -> bool:
    return child.startswith(parent + ".")


def _upward_imports(root: Path) -> list[str]:
    upward = []
    for module, deps in _graph(root).items():
        here = _layer(module)
        for dep in deps:
            there = _layer(dep)
            if there is None:
                upward.append(f"{module} imports the package sb3_mprs itself")
            elif here is not None and there > here:
                upward.append(f"{module} (layer {here}) imports {dep} (layer {there})")
    return sorted(upward)


def test_every_import_points_to_the_same_or_a_lower_layer():
    upward = _upward_imports(PACKAGE)
    assert not upward, "\n".join(upward)


def test_no_two_modules_import_each_other_and_no_cycle():
    graph = _graph()
    # a package's __init__ re-exports its children: that edge (and the child's import of a sibling
    # through the package) is not a circle between modules of one job each
    edges = {m: {d for d in deps if not _is_package_of(m, d) and not _is_package_of(d, m)} for m, deps in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in edges:
        if v not in index:
            visit(v)
    assert not cycles, cycles


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_modules_stay_small(path: Path):
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{path.relative_to(PACKAGE)} has {lines} lines: split it along its jobs"


def test_the_layer_check_sees_an_upward_import_hidden_in_a_function(tmp_path: Path):
    fake = tmp_path / "sb3_mprs"
    for sub in ("envs", "cli"):
        (fake / sub).mkdir(parents=True)
        (fake / sub / "__init__.py").write_text("", encoding="utf-8")
    (fake / "__init__.py").write_text("", encoding="utf-8")
    (fake / "envs" / "world.py").write_text("def f():\n    from ..cli import main\n", encoding="utf-8")
    assert _upward_imports(fake) == ["sb3_mprs.envs.world (layer 1) imports sb3_mprs.cli (layer 6)"]
