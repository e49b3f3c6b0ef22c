"""Paths and options that cannot do what they say: usage errors (exit 2, one line) before anything runs or is written.

An output that is the command's own model, a folder to make that is a symbolic link to nothing or a file, an
empty or repeated ``bench --experiments``, ``--report-only --no-report``, ``--shaping`` on runs that do not shape.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import torch

from sb3_mprs import cli
from sb3_mprs.cli import main

torch.set_num_threads(1)

WORLD = ["--scenario", "2v3", "--env", "grid_size=6"]
TRAIN = ["train", *WORLD, "--n-envs", "1", "--budget", "128", "--no-progress"]
REPRODUCE = ["reproduce", "table3", "--seeds", "0", "--eval-episodes", "1", "--env", "grid_size=6", "--workers", "0"]


@pytest.fixture(autouse=True)
def _in_a_scratch_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A tiny 2v3 model (grid 6 x 6), its spec.json beside it."""
    out = tmp_path_factory.mktemp("trained")
    argv = [*TRAIN, "--method", "none", "--algo", "n_steps=64", "batch_size=64", "--eval-episodes", "1"]
    assert main([*argv, "--out-dir", str(out)]) == 0
    return out / "model.zip"


def run_cli(argv, capsys) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert err.count("\n") <= 1, err
    return code, err


def a_model(trained: Path) -> Path:
    """A copy of the tiny model in the current folder, to hand to a command that must not touch it."""
    Path("m").mkdir()
    return Path(shutil.copy(trained, "m/model.zip"))


# ------------------------------------------------------------------------------ an output onto the model


@pytest.mark.parametrize("via", ["same", "symlink", "hardlink"])
def test_evaluate_out_onto_the_model_is_refused_and_the_model_kept(trained, capsys, via):
    model = a_model(trained)
    before = model.read_bytes()
    out = {"same": model, "symlink": Path("link.zip"), "hardlink": Path("hard.zip")}[via]
    if via == "symlink":
        out.symlink_to(model.resolve())
    elif via == "hardlink":
        os.link(model, out)
    code, err = run_cli(["evaluate", model, *WORLD, "--episodes", "1", "--out", out], capsys)
    assert code == 2
    assert f"--out '{out}' is the model being evaluated" in err and "destroy the model" in err
    assert model.read_bytes() == before


@pytest.mark.parametrize("option", ["--gif", "--png"])
def test_render_output_onto_the_model_is_refused_and_the_model_kept(trained, capsys, option):
    model = a_model(trained)
    before = model.read_bytes()
    other = "--png" if option == "--gif" else "--gif"
    code, err = run_cli(["render", model, *WORLD, option, model, other, "None"], capsys)
    assert code == 2 and f"{option} '{model}' is the model being rendered" in err
    assert model.read_bytes() == before


def test_evaluate_out_beside_the_model_is_written(trained, capsys):
    model = a_model(trained)
    before = model.read_bytes()
    code, _ = run_cli(["evaluate", model, *WORLD, "--episodes", "1", "--out", "m/episodes.csv"], capsys)
    assert code == 0 and len(Path("m/episodes.csv").read_text().splitlines()) == 2  # a header, one episode
    assert model.read_bytes() == before


# ------------------------------------------------------------------------------ folders that cannot be made


@pytest.mark.parametrize(
    ("make", "out_dir", "piece"),
    [
        (lambda: os.symlink("/nonexistent/target", "o"), "o", "--out-dir 'o' is a broken symbolic link (to "),
        (lambda: os.symlink("o", "o"), "o", "--out-dir 'o' is a symbolic link loop (o -> o)"),
        (
            lambda: os.symlink("/nonexistent/target", "o"),
            "o/sub",
            "--out-dir 'o/sub' cannot be created: 'o' is a broken symbolic link",
        ),
    ],
    ids=["dangling", "loop", "under-dangling"],
)
def test_train_out_dir_that_is_a_link_to_nothing_is_a_usage_error(capsys, make, out_dir, piece):
    make()
    code, err = run_cli([*TRAIN, "--method", "none", "--out-dir", out_dir], capsys)
    assert code == 2 and piece in err, err
    assert "File exists" not in err
    assert sorted(os.listdir(".")) == ["o"]  # nothing made


@pytest.mark.parametrize("kind", ["file", "dangling"])
def test_reproduce_experiment_folder_that_is_a_file_is_refused_before_any_run(capsys, kind):
    Path("exp").mkdir()
    if kind == "file":
        Path("exp/table3").write_text("x")
    else:
        os.symlink("/nonexistent/table3", "exp/table3")
    argv = [*REPRODUCE, "--methods", "scanline", "--out-dir", "exp", "--no-report", "--no-progress"]
    code, err = run_cli(argv, capsys)
    what = "a file" if kind == "file" else "a broken symbolic link (to /nonexistent/table3)"
    assert code == 2 and f"'exp/table3' is {what} where the command keeps the experiment's folder" in err, err
    assert sorted(os.listdir("exp")) == ["table3"]  # no run made


def test_reproduce_report_dir_that_is_a_link_loop_is_a_usage_error(capsys):
    os.symlink("rep", "rep")
    code, err = run_cli([*REPRODUCE, "--out-dir", "exp", "--report-dir", "rep", "--report-only"], capsys)
    assert code == 2 and "--report-dir 'rep' is a symbolic link loop" in err, err


# ------------------------------------------------------------------------------ options that say nothing


@pytest.mark.parametrize(
    ("names", "piece"),
    [([], "--experiments must not be empty"), (["table3", "table3"], "--experiments has duplicates: table3")],
    ids=["empty", "duplicates"],
)
def test_bench_experiments_empty_or_repeated_is_a_usage_error(capsys, names, piece):
    argv = ["bench", "--experiments", *names, "--workers", "1", "--timesteps", "64", "--episodes", "1"]
    code, err = run_cli(argv, capsys)
    assert code == 2 and piece in err, err


def test_report_only_with_no_report_is_a_usage_error(capsys):
    with pytest.raises(ValueError, match="--report-only .* --no-report"):
        cli.Reproduce("table3", report_only=True, report=False)
    code, err = run_cli([*REPRODUCE, "--report-only", "--no-report", "--out-dir", "exp"], capsys)
    assert code == 2 and "--no-report writes none: give one of them" in err, err
    assert not Path("exp").exists()


@pytest.mark.parametrize("method", ["none", "ippo"])
def test_shaping_on_a_method_that_does_not_shape_is_refused(capsys, method):
    argv = [*TRAIN, "--method", method, "--shaping", "eta=0.9", "--out-dir", "o"]
    code, err = run_cli(argv, capsys)
    assert code == 2 and f"--shaping eta=0.9 has no effect on --method {method}" in err, err
    assert "mprs, no_warmup, fixed, edge, pmax, pcov" in err
    assert not Path("o").exists()
    code, err = run_cli([*REPRODUCE, "--methods", "none", "ippo", "--shaping", "eta=0.9", "--out-dir", "e"], capsys)
    assert code == 2 and "has no effect on table3's runs: the shaping of none, ippo is off" in err, err


def test_shaping_that_acts_is_still_taken():
    """A shaping method takes --shaping; a grid that holds one hands it to its shaping runs, and its MAPPO runs keep
    their ids; --shaping that turns MAPPO's shaping on acts, so it is taken."""
    assert cli.Train(method="mprs", shaping=("eta=0.9",), out_dir=Path("a")).run_spec().shaping_config()[0].eta == 0.9
    turned_on = cli.Train(method="none", shaping=('fields=["edge"]',), out_dir=Path("b")).run_spec()
    assert turned_on.shaping_config()[0].enabled
    runs = {r.method: r for r in cli.Reproduce("table5", shaping=("eta=0.9",)).experiment_spec().runs() if r.seed == 0}
    assert runs["mprs"].shaping_overrides == {"eta": 0.9}
    assert runs["none"].shaping_overrides == {}  # MAPPO's shaping stays off: its runs keep their ids
