"""The documentation: it builds with warnings as errors, its links resolve, its tables match the code,
and the quick start's code runs.

The build needs the ``docs`` extra (``pip install -e ".[docs]"``) and no other: the one build the
tests share runs with BenchMARL, TorchRL and TensorDict made unimportable, as in a docs-only install,
and records every time it looked one of them up (none: so a build with them installed is the same).
Without Sphinx and MyST those tests are skipped. The quick-start test needs only the package.
"""

from __future__ import annotations

import ast
import dataclasses
import html
import importlib.util
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = (
    "index",
    "quickstart",
    "env",
    "mprs_ppo",
    "math",
    "baselines",
    "experiments",
    "deployment",
    "results",
    "api",
    "misc/changelog",
)

needs_sphinx = pytest.mark.skipif(
    importlib.util.find_spec("sphinx") is None or importlib.util.find_spec("myst_parser") is None,
    reason='building the docs needs Sphinx and MyST: pip install -e ".[docs]"',
)


EXTRAS = ("benchmarl", "torchrl", "tensordict")
"""The packages of the ``benchmarl`` extra, which a docs-only install lacks."""

# runs Sphinx behind an import hook that makes the extra's packages unimportable, as in a venv with only
# the docs extra (no second venv needed), and writes each lookup of them (name, first caller outside
# importlib) as JSON to the file named by its first argument.  autodoc's mock of them (conf.py) sits in
# front of the hook while autodoc imports, so only the lookups outside the mock reach it.
_WITHOUT_EXTRAS = textwrap.dedent(
    f"""
    import json
    import sys
    import traceback

    class _NoExtra:
        looked_up = []

        def find_spec(self, name, path=None, target=None):
            if name.partition(".")[0] in {EXTRAS!r}:
                frames = [f for f in traceback.extract_stack()[:-1] if "importlib" not in f.filename]
                caller = f"{{frames[-1].filename}}:{{frames[-1].lineno}}" if frames else "?"
                self.looked_up.append([name, caller])
                raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
            return None

    hook = _NoExtra()
    sys.meta_path.insert(0, hook)
    try:
        import benchmarl
    except ModuleNotFoundError:
        hook.looked_up.clear()
    else:
        raise SystemExit("the import hook did not block benchmarl")
    from sphinx.cmd.build import main

    try:
        code = main(sys.argv[2:])
    finally:
        with open(sys.argv[1], "w") as fh:
            json.dump(hook.looked_up, fh)
    sys.exit(code)
    """
)


def _env() -> dict[str, str]:
    env = dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


def _build(out: Path, record: Path) -> Path:
    """``sphinx -W --keep-going -b html docs out`` in a subprocess with the extras unimportable.

    :param record: where the lookups of the extras go (JSON: a list of ``[name, caller]``)
    """
    cmd = [sys.executable, "-c", _WITHOUT_EXTRAS, str(record), "-W", "--keep-going", "-q", "-b", "html", str(DOCS)]
    proc = subprocess.run([*cmd, str(out)], capture_output=True, text=True, env=_env(), timeout=300)
    assert proc.returncode == 0, f"sphinx failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[list[str]]]:
    """The docs, built once for every test here (the slow part, a minute or more), and the lookups of the extras."""
    folder = tmp_path_factory.mktemp("docs")
    html_dir = _build(folder / "html", folder / "extras_looked_up.json")
    return html_dir, json.loads((folder / "extras_looked_up.json").read_text())


@pytest.fixture(scope="module")
def html_dir(built: tuple[Path, list[list[str]]]) -> Path:
    return built[0]


def _text(path: Path) -> str:
    return html.unescape(re.sub(r"<[^>]+>", " ", path.read_text(encoding="utf-8")))


@needs_sphinx
def test_key_pages_are_built(html_dir: Path) -> None:
    for page in PAGES:
        assert (html_dir / f"{page}.html").is_file(), page
    # viewcode's source pages, which the implementation details link to
    for module in ("vec_env", "policies", "shaping/callback", "shaping/potentials", "envs/uav_search"):
        assert (html_dir / "_modules" / "sb3_mprs" / f"{module}.html").is_file(), module
    # object descriptions, by their anchors
    api = (html_dir / "api.html").read_text(encoding="utf-8")
    for name in (
        "vec_env.PettingZooVecEnv",
        "policies.CentralisedCriticPolicy",
        "shaping.fusion.fusion_update",
        "shaping.potentials.compute_potentials",
        "baselines.heuristics.greedy.GreedyBeliefPolicy",
        "rollout.record_episode",
        "envs.render.save_episode",
        "evaluation.evaluate",
        "envs.belief.update_at",
        "experiments.spec.grid.ExperimentSpec",
        "experiments.runner.grid.run_experiment",
        "experiments.metrics.rolling_std",
        "experiments.report.write_report",
        "cli.options.Reproduce",
        "deploy.export.export_actor",
        "deploy.mission.SearchMission",
        "baselines.benchmarl_bridge.api.train_benchmarl",
        "baselines.benchmarl_bridge.policy.BenchMARLPolicy.predict",
        "baselines.benchmarl_bridge.budget.frame_budget",
        "baselines.benchmarl_bridge.backend.UAVSearchTask",
        "baselines.benchmarl_bridge.backend.PeriodicEvaluation",
    ):
        assert f'id="sb3_mprs.{name}"' in api, name
    algo = (html_dir / "mprs_ppo.html").read_text(encoding="utf-8")
    for name in ("MPRSPPO", "MPRSPPO.learn", "ShapingConfig", "ShapingConfig.advantage"):
        assert f'id="sb3_mprs.{name}"' in algo, name


@needs_sphinx
def test_builds_without_the_benchmarl_extra(built: tuple[Path, list[list[str]]]) -> None:
    """``pip install -e ".[docs]"`` then ``sphinx -W``: no BenchMARL, TorchRL or TensorDict, no warning.

    The shared build is that one (the fixture fails on any warning).  The BenchMARL side is documented
    with those packages mocked, and the build never looked them up outside the mock: nothing in it
    could take another path with them installed, so every page is that of the build with the extra.
    """
    bare, looked_up = built
    assert looked_up == [], (
        f"the docs build looked the extras up outside autodoc's mock ({looked_up}): its pages may depend on "
        "whether they are installed; keep them mocked (conf.py, docs/_ext) or compare with a build that has them"
    )
    page = (bare / "api.html").read_text(encoding="utf-8")
    start = page.index('id="module-sb3_mprs.baselines.benchmarl_bridge"')
    section = page[start : page.index('id="module-sb3_mprs.experiments"', start)]
    for name in ("UAVSearchTask", "PeriodicEvaluation", "train", "replay_buffer_bytes"):
        assert f'id="sb3_mprs.baselines.benchmarl_bridge.backend.{name}"' in section, name
    assert 'id="sb3_mprs.baselines.benchmarl_bridge.reload.load"' in section  # reloading, a module of its own
    assert "PettingZooClass" in section  # the task's base class, though mocked
    # the guide's references into the mocked module resolve
    baselines = (bare / "baselines.html").read_text(encoding="utf-8")
    assert 'href="api.html#sb3_mprs.baselines.benchmarl_bridge.backend.PeriodicEvaluation"' in baselines
    assert (bare / "_modules" / "sb3_mprs" / "baselines" / "benchmarl_bridge" / "backend.html").is_file()


@needs_sphinx
def test_every_source_page_is_built(html_dir: Path) -> None:
    """Every Markdown page under docs/ (the generated reports in docs/results/ included) became a page.

    Sphinx's -W already fails on a page outside every toctree; this also catches one it skipped.
    """
    sources = [p for p in DOCS.rglob("*.md") if "_build" not in p.relative_to(DOCS).parts]
    missing = [
        str(p.relative_to(DOCS)) for p in sources if not (html_dir / p.relative_to(DOCS)).with_suffix(".html").is_file()
    ]
    assert not missing, missing
    # the results page links exactly the reports present
    results = (html_dir / "results.html").read_text(encoding="utf-8")
    for report in sorted((DOCS / "results").glob("*.md")):
        assert f'href="results/{report.stem}.html' in results, report.name


@needs_sphinx
def test_cli_reference_matches_the_help(html_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """The subcommands and options the command-line tables list are those ``sb3-mprs --help`` prints."""
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import sb3_mprs_docs
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    from sb3_mprs import cli

    monkeypatch.setenv("COLUMNS", "250")  # no wrapped option names

    def help_text(*argv: str) -> str:
        assert cli.main([*argv, "--help"]) == 0
        return " ".join(re.sub("[\u2500-\u257f]", " ", capsys.readouterr().out).split())  # no box drawing

    top = help_text()
    listed = re.search(r"\{([a-z,]+)\}", top)
    assert listed is not None, top
    assert listed.group(1).split(",") == list(cli.SUBCOMMANDS)
    page = " ".join(_text(html_dir / "experiments.html").split())
    for name in cli.SUBCOMMANDS:
        assert f"sb3-mprs {name}" in page, name
        text = help_text(name)
        for opt in sb3_mprs_docs.cli_options(name):
            assert opt["flag"] in page, (name, opt["flag"])
            if not opt["positional"]:
                assert opt["flag"] in text, (name, opt["flag"])
                assert opt["default"] == "(none)" or f"(default: {opt['default']})" in text, (name, opt)


@needs_sphinx
def test_internal_links_resolve(html_dir: Path) -> None:
    """Every relative link of the pages points to a built file, and every #fragment to an id in it."""
    broken = []
    ids: dict[Path, set[str]] = {}
    for page in [html_dir / f"{p}.html" for p in PAGES]:
        for href in re.findall(r'href="([^"]+)"', page.read_text(encoding="utf-8")):
            parts = urlsplit(html.unescape(href))
            if parts.scheme or parts.netloc or href.startswith("mailto:"):
                continue
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if not target.is_file():
                broken.append(f"{page.name}: {href}")
                continue
            if parts.fragment and target.suffix == ".html":
                if target not in ids:
                    ids[target] = set(re.findall(r'\bid="([^"]+)"', target.read_text(encoding="utf-8")))
                if unquote(parts.fragment) not in ids[target]:
                    broken.append(f"{page.name}: {href} (no such id)")
    assert not broken, "broken links:\n" + "\n".join(broken)


@needs_sphinx
def test_generated_tables_match_the_code(html_dir: Path) -> None:
    from sb3_mprs.envs.config import SCENARIOS, SearchConfig
    from sb3_mprs.shaping.config import PRESET_NAMES, PRESETS

    env_page = _text(html_dir / "env.html")
    for field in dataclasses.fields(SearchConfig):
        assert field.name in env_page, field.name
    for name in SCENARIOS:
        assert f'"{name}"' in env_page, name
    algo_page = _text(html_dir / "mprs_ppo.html")
    for name in PRESETS:
        assert f'"{name}"' in algo_page and PRESET_NAMES[name] in algo_page, name


def test_readme_example_runs_as_written(tmp_path: Path) -> None:
    """The README's one Python block, run unchanged in a scratch directory: it trains, saves, loads and evaluates."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1
    script = tmp_path / "readme.py"
    script.write_text(blocks[0], encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, env=_env(), timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert (tmp_path / "mprs_4v6.zip").is_file()
    lines = proc.stdout.strip().splitlines()
    assert set(ast.literal_eval(lines[0])) == {"edge", "pmax", "pcov"}  # the fusion weights' dict, as printed
    assert re.fullmatch(r"\d\.\d{3} \[\d\.\d{3}, \d\.\d{3}\]", lines[-1]), lines[-1]


def test_api_page_lists_every_public_name() -> None:
    import sb3_mprs

    api = (DOCS / "api.md").read_text(encoding="utf-8")
    for name in sb3_mprs.__all__:
        assert f"sb3_mprs.{name}`" in api or f"`{name}`" in api, name


def test_quickstart_code_runs(tmp_path: Path) -> None:
    """The quick start's Python blocks, run in order as one script (tiny budgets), in a scratch directory."""
    blocks = re.findall(r"```python\n(.*?)```", (DOCS / "quickstart.md").read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 4
    script = tmp_path / "quickstart.py"
    script.write_text("\n\n".join(blocks), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, env=_env(), timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    for name in ("mprs_2v3.zip", "episode.gif", "trajectory.png", "logs/progress.csv"):
        assert (tmp_path / name).is_file(), name
    assert "detection rate" in proc.stdout


def test_every_public_module_has_an_api_section() -> None:
    # a module added without a section on the API page is a module users cannot find
    page = (DOCS / "api.md").read_text()
    documented = set(re.findall(r"\.\. (?:automodule|py:module):: (sb3_mprs[\w.]*)", page))
    documented |= {name.rsplit(".", 1)[0] for name in re.findall(r"\.\. auto\w+:: (sb3_mprs[\w.]*)", page)}
    modules = set()
    for path in (ROOT / "sb3_mprs").rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if not any(p.startswith("_") for p in parts):
            modules.add(".".join(parts))
    assert modules - documented == set()
