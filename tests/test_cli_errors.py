"""A new user's mistakes end in one line that names the offending value, never a traceback.

Usage errors (bad options, values, input files, output folders) exit 2, failures while running exit 1;
``--debug`` or ``SB3_MPRS_DEBUG=1`` adds the traceback.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import torch

from sb3_mprs.cli import main
from sb3_mprs.experiments import methods

torch.set_num_threads(1)

TRACEBACK = "Traceback (most recent call last)"
SB3_MPRS = str(Path(sys.executable).with_name("sb3-mprs"))
WORLD = ["--scenario", "2v3", "--env", "grid_size=6"]
INTERNAL_NAME = r"\b(RunSpec|ExperimentSpec|SearchConfig|ShapingConfig|Train|Evaluate|Render|Reproduce|Bench)\.\w"
"""A field as the library names it (``RunSpec.env_overrides``, ``Reproduce.workers``): no message of the CLI says it."""


@pytest.fixture(autouse=True)
def _in_a_scratch_folder(tmp_path_factory, monkeypatch):
    """Run each invocation from an empty folder: a bad invocation that is accepted by mistake then trains into
    its default ``outputs/`` there, not into the repository."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A tiny 2v3 model (grid 6 x 6, its spec.json beside it) and the broken files a user may hand over."""
    root = tmp_path_factory.mktemp("files")
    trained = root / "trained"
    assert (
        main(
            [
                "train",
                "--method",
                "none",
                *WORLD,
                "--budget",
                "128",
                "--n-envs",
                "1",
                "--algo",
                "n_steps=64",
                "batch_size=64",
                "--eval-episodes",
                "1",
                "--out-dir",
                str(trained),
                "--no-progress",
            ]
        )
        == 0
    )
    model = trained / "model.zip"
    (root / "bare").mkdir()
    shutil.copy(model, root / "bare" / "model.zip")  # no spec.json beside it: the scenario is inferred
    data = model.read_bytes()
    (root / "truncated.zip").write_bytes(data[: len(data) // 2])  # a partly copied file
    (root / "notes.zip").write_text("not a zip at all\n")
    with zipfile.ZipFile(root / "foreign.zip", "w") as archive:
        archive.writestr("readme.txt", "a zip, but no model")
    with zipfile.ZipFile(root / "garbled.zip", "w") as archive:
        archive.writestr("data", "{not json")
        archive.writestr("policy.pth", b"")
    (root / "model.pt").write_bytes(b"\0")
    (root / "a_file").write_text("x")
    (root / "a_folder").mkdir()
    return root


def test_load_model_gives_library_users_the_same_diagnostics(files):
    """``methods.load_model`` checks the file (and, given a world, its spaces) before SB3 unpickles it."""
    from sb3_mprs.envs import make_config
    from sb3_mprs.experiments.model_file import ModelFileError

    for name, piece in [
        ("truncated.zip", "not a complete zip archive"),
        ("foreign.zip", "not a Stable-Baselines3 model"),
        ("garbled.zip", "no readable observation/action space"),
    ]:
        with pytest.raises(ModelFileError, match=piece):
            methods.load_model(files / name)
    with pytest.raises(ModelFileError, match=r"trained on 2v3 --env grid_size=6 .* the given config needs 263"):
        methods.load_model(files / "trained" / "model.zip", make_config("6v9"))
    with pytest.raises(ModelFileError, match="match 2v3 --env grid_size=6"):
        methods.load_model(files / "bare" / "model.zip", make_config("6v9"), "scenario 6v9")
    model = methods.load_model(files / "trained" / "model.zip", make_config("2v3", grid_size=6))
    assert model.observation_space is not None


def run_cli(argv, capsys) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# (argv with {root} for the files' folder, exit code, pieces the message must hold)
BAD = [
    # model files: unreadable, truncated, not SB3, another scenario
    (["evaluate", "{root}/truncated.zip", *WORLD], 2, ["truncated.zip", "not a complete zip archive", "copy it again"]),
    (["evaluate", "{root}/notes.zip", *WORLD], 2, ["notes.zip", "not a complete zip archive"]),
    (["evaluate", "{root}/foreign.zip", *WORLD], 2, ["foreign.zip", "not a Stable-Baselines3 model", "readme.txt"]),
    (["evaluate", "{root}/garbled.zip", *WORLD], 2, ["garbled.zip", "no readable observation/action space"]),
    (
        ["evaluate", "{root}/trained/model.zip", "--scenario", "6v9"],
        2,
        [
            "trained on 2v3 --env grid_size=6",
            "local observation size 62",
            "scenario 6v9 needs 263",
            "--scenario 2v3 --env grid_size=6",
        ],
    ),
    (
        ["evaluate", "{root}/bare/model.zip", "--scenario", "6v9"],
        2,
        ["bare/model.zip", "local observation size 62", "6v9 needs 263", "match 2v3 --env grid_size=6", "inferred"],
    ),
    (
        ["evaluate", "{root}/trained/model.zip", "--scenario", "2v3", "--cooperative", "1"],
        2,
        ["trained on 2v3 --env grid_size=6", "scenario 2v3 needs 251"],
    ),
    (
        ["render", "{root}/trained/model.zip", "--scenario", "4v6", "--gif", "{root}/e.gif"],
        2,
        ["trained on 2v3", "4v6 needs 257"],
    ),
    (["evaluate", "{root}/missing.zip"], 2, ["missing.zip", "scanline"]),
    (["evaluate", "{root}/model.pt"], 2, ["model.pt", "saved model"]),
    # unknown method / scenario / experiment / preset / override key / option
    (["train", "--method", "foo"], 2, ["'foo'", "mprs"]),
    (["train", "--method", "greedy"], 2, ["'greedy'", "mprs"]),  # a heuristic is not trained
    (["train", "--scenario", "9v9"], 2, ["'9v9'", "2v3"]),
    (["evaluate", "scanline", "--scenario", "3v3"], 2, ["'3v3'", "4v6"]),
    (["reproduce", "table9"], 2, ["'table9'", "table3"]),
    (["reproduce", "table3", "--methods", "mprs", "foo"], 2, ["'foo'", "scanline"]),
    (["train", "--env", "gridsize=6"], 2, ["gridsize", "grid_size"]),
    (["train", "--algo", "lr=0.1"], 2, ["'lr'", "learning_rate"]),
    (["train", "--shaping", "warmup=1"], 2, ["'warmup'", "warmup_rollouts"]),
    (["train", "--method", "masac", "--benchmarl", "max_n_frames=5"], 2, ["max_n_frames"]),
    (["reproduce", "table3", "--shaping", "warmup=1"], 2, ["'warmup'", "warmup_rollouts"]),
    (["reproduce", "table3", "--overwrite"], 2, ["--overwrite"]),  # a train option
    (["fly"], 2, ["fly", "train"]),
    # values of the wrong type or out of range
    (["train", "--budget", "abc"], 2, ["--budget", "'abc'"]),
    (["train", "--budget", "0"], 2, ["--budget must be", "got 0"]),
    (["train", "--algo", "learning_rate=-1"], 2, ["--algo learning_rate", "(0, inf)", "got -1"]),
    (["train", "--algo", "n_steps=1.5"], 2, ["--algo n_steps", "got 1.5"]),
    (["train", "--algo", "gamma=2"], 2, ["--algo gamma", "(0, 1]", "got 2"]),
    (["train", "--algo", "normalize_advantage=yes"], 2, ["--algo normalize_advantage", "'yes'"]),
    (["train", "--shaping", "eta=abc"], 2, ["eta", "'abc'"]),
    (["evaluate", "scanline", "--env", "grid_size=abc"], 2, ["grid_size", "'abc'"]),
    (["evaluate", "scanline", "--env", "grid_size=-3"], 2, ["--env grid_size must be", "got -3"]),
    (["evaluate", "scanline", "--episodes", "-1"], 2, ["--episodes must be", "got -1"]),
    (["evaluate", "scanline", "--seed", "x"], 2, ["--seed", "'x'"]),
    (["evaluate", "scanline", "--cooperative", "9"], 2, ["--cooperative (UAVs of 4v6)", "got 9"]),
    (
        ["evaluate", "scanline", "--heuristic", "pattern=spiral"],
        2,
        ["--heuristic pattern", "'rings', 'rows'", "'spiral'"],
    ),
    (["evaluate", "scanline", "--heuristic", "inset=-2"], 2, ["--heuristic inset", "[0, inf)", "got -2"]),
    (["evaluate", "greedy", "--heuristic", "pattern=rows"], 2, ["'greedy' has no option 'pattern'"]),
    (
        ["render", "{root}/trained/model.zip", "--scenario", "2v3", "--heuristic", "pattern=rows"],
        2,
        ["--heuristic applies to a heuristic"],
    ),
    (
        ["reproduce", "table3", "--methods", "greedy", "--heuristic", "pattern=rows"],
        2,
        ["'pattern', an option of none"],
    ),
    (["train", "--heuristic", "pattern=rows"], 2, ["--heuristic applies to heuristic methods only"]),
    (["reproduce", "table3", "--workers", "-1"], 2, ["--workers must be", "-1"]),
    (["reproduce", "table3", "--workers", "0", "--backend", "ray"], 2, ["--workers 0 (in this process)", "--backend"]),
    (["reproduce", "table3", "--checkpoint-every", "-1"], 2, ["--checkpoint-every must be", "got -1"]),
    (["bench", "--timesteps", "0"], 2, ["--timesteps must be", "got 0"]),
    # the library's messages name the flags the user typed, not the spec's fields (RunSpec.env_overrides)
    (["train", "--env", "foo=1"], 2, ["--env: unknown key(s) ['foo']", "grid_size"]),
    (["train", "--env", "grid_size=abc"], 2, ["--env grid_size must be an int", "'abc'"]),
    (["train", "--n-envs", "0"], 2, ["--n-envs must be an int in [1, inf), got 0"]),
    (["train", "--final-eval-episodes", "1"], 2, ["--final-eval-episodes must be None or an int in [21, inf)"]),
    (["train", "--shaping", "eta=-1"], 2, ["--shaping eta must be", "got -1"]),
    (["train", "--algo", "warm_start=greedy", "--env", "local_obs=paper"], 2, ["--algo warm_start='greedy' flies"]),
    (["reproduce", "table3", "--seeds", "-1"], 2, ["--seeds must be an int", "got -1"]),
    (["reproduce", "table3", "--seeds", "0", "0"], 2, ["--seeds has duplicates"]),
    (["reproduce", "table3", "--budget", "0"], 2, ["--budget must be", "got 0"]),
    (["reproduce", "table3", "--eval-episodes", "0"], 2, ["--eval-episodes must be", "got 0"]),
    (["reproduce", "table3", "--env", "grid_size=-3"], 2, ["--env grid_size must be", "got -3"]),
    (["render", "scanline", "--seed", "-1"], 2, ["--seed must be", "got -1"]),
    # seeds past train's bound reached numpy ("Seed must be between 0 and 2**32 - 1", exit 1) or named
    # trajectory's episode_seed (issue 28, sweep 3)
    (
        ["evaluate", "scanline", "--episodes", "2", "--seed", "4294967296"],
        2,
        ["--seed must be an int in [0, 2147483647], got 4294967296"],
    ),
    (["render", "scanline", "--seed", "2147483648"], 2, ["--seed must be an int in [0, 2147483647], got 2147483648"]),
    (["evaluate", "scanline", "--episodes", "2147483648"], 2, ["--episodes must be an int in [1, 2147483647]"]),
    # an empty path was Path('.'): train --out-dir '' trained into the current folder (issue 28, sweep 3)
    (["train", "--out-dir", ""], 2, ["--out-dir is empty ('')", "give a folder path"]),
    (["train", "--out-dir="], 2, ["--out-dir is empty ('')"]),
    (["reproduce", "table3", "--report-dir", " "], 2, ["--report-dir is empty (' ')"]),
    (["evaluate", "scanline", "--out", ""], 2, ["--out is empty ('')", "give a file path"]),
    (["render", "scanline", "--gif", ""], 2, ["--gif is empty ('')"]),
    # the PNG silently overwrote the GIF (issue 28, sweep 3)
    (
        ["render", "scanline", "--gif", "{root}/same.gif", "--png", "{root}/./same.gif"],
        2,
        ["--gif and --png are the same path", "same.gif"],
    ),
    # output paths that are files, folders or cannot be created
    (["train", "--out-dir", "{root}/a_file"], 2, ["a_file", "is a file, not a folder"]),
    (["train", "--out-dir", "{root}/a_file/sub"], 2, ["a_file/sub", "cannot be created", "is a file"]),
    (["reproduce", "table3", "--out-dir", "{root}/a_file"], 2, ["a_file", "is a file"]),
    (["reproduce", "table3", "--report-dir", "{root}/a_file"], 2, ["--report-dir", "a_file"]),
    (["evaluate", "scanline", "--out", "{root}/a_folder"], 2, ["--out", "a_folder", "is a folder"]),
    (["render", "scanline", "--gif", "{root}/a_file/e.gif"], 2, ["--gif", "a_file", "is a file"]),
    # another spec under an existing train --out-dir
    (
        ["train", "--method", "none", "--scenario", "4v6", "--out-dir", "{root}/trained"],
        2,
        ["holds a run of another spec", "scenario: '2v3' -> '4v6'", "--overwrite"],
    ),
]


@pytest.mark.parametrize(("argv", "code", "pieces"), BAD, ids=[" ".join(a)[:60] for a, _, _ in BAD])
def test_bad_invocation_is_one_line_without_traceback(files, argv, code, pieces, capsys):
    argv = [a.replace("{root}", str(files)) for a in argv]
    got, _, err = run_cli(argv, capsys)
    assert got == code, err
    assert TRACEBACK not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sb3-mprs: error: "), err
    for piece in pieces:
        assert piece.replace("{root}", str(files)) in lines[0], (piece, lines[0])
    assert not re.search(INTERNAL_NAME, lines[0]), lines[0]  # the flag the user typed, not the field behind it
    assert "---" not in lines[0] and "│" not in lines[0] and "For full helptext" not in lines[0]  # no box left


@pytest.mark.parametrize("argv", [["train", "--budget", "abc"], ["fly"], ["train", "--budget", "0"]])
def test_ascii_boxes_become_one_line_too(argv, monkeypatch, capsys):
    """With a stdout that is not UTF-8 tyro draws its box in ASCII; the line is the same."""
    code = main(argv)
    utf8 = capsys.readouterr().err
    monkeypatch.setattr(sys, "stdout", io.StringIO())  # no encoding: tyro's ASCII box
    assert main(argv) == code == 2
    assert capsys.readouterr().err == utf8 and "---" not in utf8


def test_not_writable_out_dir(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root may write anywhere")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    code, _, err = run_cli(["train", "--out-dir", str(locked / "run")], capsys)
    assert code == 2 and "not writable" in err and TRACEBACK not in err


def test_a_failed_run_exits_1_with_one_line_per_run(monkeypatch, tmp_path, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(methods.HEURISTIC, "run", broken)
    code, _, err = run_cli(
        [
            "reproduce",
            "table3",
            "--methods",
            "scanline",
            "--seeds",
            "0",
            "--eval-episodes",
            "1",
            "--env",
            "grid_size=6",
            "--workers",
            "0",
            "--out-dir",
            str(tmp_path),
            "--no-report",
            "--no-progress",
        ],
        capsys,
    )
    assert code == 1 and TRACEBACK not in err
    assert "1 run(s) failed" in err and "RuntimeError: simulated crash" in err


def test_an_unexpected_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    from sb3_mprs.cli import commands

    def broken(args, argv):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setitem(commands.HANDLERS, commands.Bench, broken)
    code, _, err = run_cli(["bench"], capsys)
    assert code == 1 and TRACEBACK not in err
    assert err.strip() == (
        "sb3-mprs: error: ZeroDivisionError: division by zero (rerun with --debug for the traceback)"
    )
    code, _, err = run_cli(["bench", "--debug"], capsys)
    assert code == 1 and TRACEBACK in err and err.strip().endswith("division by zero")
    monkeypatch.setenv("SB3_MPRS_DEBUG", "1")
    code, _, err = run_cli(["bench"], capsys)
    assert code == 1 and TRACEBACK in err


def test_debug_is_in_the_help(capsys):
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--debug" in text and "SB3_MPRS_DEBUG=1" in text
    assert main(["train", "--help"]) == 0
    assert "--debug" in capsys.readouterr().out


def test_overwrite_replaces_a_run_of_another_spec(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "spec.json").write_text(json.dumps({"method": "none", "scenario": "4v6"}))
    from sb3_mprs import cli

    with pytest.raises(ValueError, match="holds a run of another spec"):
        cli.Train(out_dir=out)
    cli.Train(out_dir=out, overwrite=True)  # accepted


# ------------------------------------------------------------------------------ the installed command
@pytest.mark.parametrize(
    ("argv", "pieces"),
    [
        (["evaluate", "{root}/truncated.zip", *WORLD], ["truncated.zip", "not a complete zip archive"]),
        (["evaluate", "{root}/trained/model.zip", "--scenario", "6v9"], ["trained on 2v3", "6v9 needs 263"]),
        (["train", "--method", "foo"], ["'foo'"]),
    ],
)
def test_installed_command_prints_one_line(files, argv, pieces):
    argv = [a.replace("{root}", str(files)) for a in argv]
    proc = subprocess.run(
        [SB3_MPRS, *argv],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "OMP_NUM_THREADS": "1", "SB3_MPRS_DEBUG": ""},
    )
    assert proc.returncode == 2, proc.stderr
    assert TRACEBACK not in proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("sb3-mprs: error: ") and all(p in line for p in pieces), proc.stderr


def test_installed_command_debug_env_shows_the_traceback(files):
    proc = subprocess.run(
        [SB3_MPRS, "evaluate", str(files / "truncated.zip"), *WORLD],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "OMP_NUM_THREADS": "1", "SB3_MPRS_DEBUG": "1"},
    )
    assert proc.returncode == 2
    assert TRACEBACK in proc.stderr and "BadZipFile" in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("sb3-mprs: error: ")


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["train", "--budget", "999999999", "--budget", "128"], "--budget"),
        (["train", "--budget=999999999", "--budget", "128"], "--budget"),
        (["reproduce", "table3", "--seeds", "0", "1", "--seeds", "2"], "--seeds"),
        (["evaluate", "scanline", "--episodes", "5", "--episodes=1"], "--episodes"),
        (["train", "--no-progress", "--no-progress"], "--no-progress"),
    ],
)
def test_an_option_given_twice_is_a_usage_error_not_the_last_one_silently(tmp_path, capsys, argv, option):
    """tyro, as argparse, keeps the last of a repeated option: ``--budget 999999999 --budget 128`` trained 128."""
    code, _, err = run_cli([*argv, "--out-dir", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"sb3-mprs: error: {option} is given 2 times, and only the last would count; give it once")
    assert not (tmp_path / "o").exists()


def test_a_second_train_into_a_busy_out_dir_is_refused(tmp_path, capsys):
    from sb3_mprs.cli import TRAIN_LOCK
    from sb3_mprs.experiments.lock import RunLock

    with RunLock(tmp_path / TRAIN_LOCK, heartbeat=0):  # another train, alive, writing there
        code, _, err = run_cli(["train", *WORLD, "--budget", "64", "--out-dir", str(tmp_path), "--no-progress"], capsys)
    assert code == 2 and TRACEBACK not in err
    assert f"is being written by another sb3-mprs train (pid {os.getpid()}" in err
    assert not (tmp_path / "spec.json").exists()  # nothing touched


def _as_from_a_terminal(*ignored: signal.Signals):
    """A ``preexec_fn``: the child starts with SIGINT and SIGHUP at their default action, as a command typed at a
    terminal does, then ignores ``ignored``. Without it the child inherits pytest's dispositions, which are
    "ignored" when the suite itself runs in the background (``cmd &`` ignores SIGINT, ``nohup`` SIGHUP)."""

    def preexec() -> None:
        for sig in (signal.SIGINT, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN if sig in ignored else signal.SIG_DFL)

    return preexec


@pytest.mark.parametrize(
    ("sig", "delay"),
    [(signal.SIGINT, 0.3), (signal.SIGINT, 1.0), (signal.SIGINT, 4.0), (signal.SIGHUP, 0.3), (signal.SIGHUP, 4.0)],
)
def test_a_ctrl_c_or_a_hangup_at_any_moment_is_one_line_and_130(tmp_path, sig, delay):
    """The installed command catches SIGINT from its first instant: during the imports, and after them; SIGHUP (the
    terminal closed) ends it as a Ctrl-C does."""
    argv = [SB3_MPRS, "train", "--method", "none", "--scenario", "2v3", "--budget", "100000", "--no-progress"]
    proc = subprocess.Popen(
        argv + ["--out-dir", str(tmp_path / "run")], stderr=subprocess.PIPE, text=True, preexec_fn=_as_from_a_terminal()
    )
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "sb3-mprs: interrupted" in err, err


def test_a_hangup_the_command_was_started_to_ignore_stays_ignored(tmp_path):
    """Under ``nohup`` (SIGHUP ignored from the start) a hangup does not stop the command; a Ctrl-C still does."""
    argv = [SB3_MPRS, "train", "--method", "none", "--scenario", "2v3", "--budget", "100000", "--no-progress"]
    proc = subprocess.Popen(
        argv + ["--out-dir", str(tmp_path / "run")],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_as_from_a_terminal(signal.SIGHUP),
    )
    for delay in (0.3, 3.0):  # during the imports, then while it trains
        time.sleep(delay)
        proc.send_signal(signal.SIGHUP)
    time.sleep(1.0)
    assert proc.poll() is None, proc.communicate()[1]  # still training
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and err.strip().splitlines() == [
        "sb3-mprs: interrupted (finished runs are kept; rerun to resume)"
    ], err


def _stop_reproduce(tmp_path, signals, ignored=()) -> None:
    """Start a two-worker reproduce, send ``signals`` (0.3 s apart) to its process alone once both runs train, and
    check: one line, 130, no worker left training, no lock left, both ``.partial`` folders kept."""
    out = tmp_path / "out"
    argv = [SB3_MPRS, "reproduce", "table3", "--methods", "none", "--seeds", "0", "1", "--budget", "10000000"]
    argv += ["--eval-every", "5000000", "--eval-episodes", "1", "--n-envs", "1", "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(
        [*argv, "--no-report", "--out-dir", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_as_from_a_terminal(*ignored),
    )
    deadline = time.time() + 120
    while len(list((out / "runs").glob("*.partial"))) < 2 and time.time() < deadline:
        time.sleep(0.5)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    workers = [pid for pid in children if b"resource_tracker" not in Path(f"/proc/{pid}/cmdline").read_bytes()]
    assert workers, "the pool had not started"
    for n, sig in enumerate(signals):
        if n:
            time.sleep(0.3)
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and err.strip().splitlines() == [
        "sb3-mprs: interrupted (finished runs are kept; rerun to resume)"
    ], err
    deadline = time.time() + 30
    while [pid for pid in workers if Path(f"/proc/{pid}").exists()] and time.time() < deadline:
        time.sleep(0.5)
    assert not [pid for pid in workers if Path(f"/proc/{pid}").exists()]  # no orphan left training
    assert not list((out / "runs").glob("*.lock")) and len(list((out / "runs").glob("*.partial"))) == 2


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signal_to_reproduce_alone_stops_its_workers(tmp_path, sig):
    """SIGTERM, SIGINT or SIGHUP to the command's process only (not its group): its pool workers stop too, locks
    go."""
    _stop_reproduce(tmp_path, [sig])


def test_a_background_reproduce_stops_its_workers_though_it_ignores_ctrl_c(tmp_path):
    """A job started in the background of a script (``cmd &``) ignores SIGINT, and its pool workers inherited that:
    the SIGINT the runner stops them with did nothing, and ``kill <pid>`` waited for their runs to end (hours)."""
    _stop_reproduce(tmp_path, [signal.SIGTERM], ignored=(signal.SIGINT,))


def test_a_second_kill_while_reproduce_stops_is_let_go(tmp_path):
    """``kill`` twice: the second, while the workers stop, broke the stop off (4 lines: a false 'had finished',
    leaked semaphores); now it is let go, and the stop ends as the first asked."""
    _stop_reproduce(tmp_path, [signal.SIGTERM, signal.SIGTERM])


def test_the_cli_names_the_flag_and_the_library_keeps_its_field(capsys):
    """The library's message names the Python field; the CLI's, the flag the user typed (at the CLI boundary)."""
    from sb3_mprs.cli.flags import as_flags
    from sb3_mprs.experiments import RunSpec

    with pytest.raises(ValueError, match=r"^RunSpec.env_overrides: unknown key\(s\) \['foo'\]"):
        RunSpec("none", "2v3", 0, 128, 0, 1, env_overrides={"foo": 1})
    with pytest.raises(TypeError, match=r"^RunSpec.algo_overrides\['gamma'\] must be a finite number"):
        RunSpec("none", "2v3", 0, 128, 0, 1, algo_overrides={"gamma": "x"})
    code, _, err = run_cli(["train", "--env", "foo=1"], capsys)
    assert code == 2 and err.startswith("sb3-mprs: error: --env: unknown key(s) ['foo']") and "RunSpec" not in err
    from sb3_mprs.cli import Evaluate, Reproduce, Train

    assert as_flags("RunSpec.algo_overrides['gamma'] must be", Train) == "--algo gamma must be"
    assert as_flags("ExperimentSpec.seeds[...] must be", Reproduce) == "--seeds must be"
    assert as_flags("RunSpec.seed must be", Reproduce) == "RunSpec.seed must be"  # no --seed: left as it is
    assert as_flags("ShapingConfig.eta must be", Evaluate) == "ShapingConfig.eta must be"  # evaluate has no --shaping


def test_a_run_of_another_spec_is_named_by_its_first_differences_on_a_short_line(files, capsys):
    """The differences run to thousands of characters (the resolved world, the algorithm's arguments): the line
    names the run's identity first, a few fields, each cut short, and how many more."""
    argv = ["train", "--method", "none", "--scenario", "4v6", "--seed", "3", "--out-dir", str(files / "trained")]
    code, _, err = run_cli(argv, capsys)
    line = err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and len(line) < 500, line
    assert "(scenario: '2v3' -> '4v6'; seed: 0 -> 3; budget: 128 -> 1000000; and " in line
    assert re.search(r"; and \d+ more\); give a new --out-dir", line)
    from sb3_mprs.cli.options import first_differences

    resolved = "resolved: {" + "'x': 1, " * 100 + "} -> {}"
    assert first_differences([resolved, "n_envs: 1 -> 8"]) == f"n_envs: 1 -> 8; {resolved[:97]}..."


LATE_SIGNAL = """
import atexit, os, signal, sys, time
import sb3_mprs.cli
sb3_mprs.cli.main = lambda argv=None: print("report: written") or 0  # the command, over
from _sb3_mprs_launcher import main  # as the console script does


def ctrl_c():
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(1.0)


class Late:  # freed with the modules, after the interpreter has put the signals' default actions back
    def __del__(self):
        ctrl_c()


if sys.argv[1] == "atexit":
    atexit.register(ctrl_c)
else:
    sys.modules["late"] = Late()
sys.exit(main())
"""


@pytest.mark.parametrize("when", ["atexit", "teardown"])
def test_a_ctrl_c_while_the_interpreter_exits_is_one_line_and_130_or_nothing(tmp_path, when):
    """A Ctrl-C just after the command (``reproduce --report-only``'s report written): the interpreter's shutdown
    took half a second and more with torch loaded, and a Ctrl-C there killed the process without a word (the
    shell said 130) or printed a traceback from an atexit callback."""
    script = tmp_path / "console_script.py"
    script.write_text(LATE_SIGNAL)
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, str(script), when],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        preexec_fn=_as_from_a_terminal(),
    )
    assert proc.stdout == "report: written\n"
    if when == "atexit":  # Python code still runs: the one line and 130
        assert proc.returncode == 130 and proc.stderr.splitlines() == [
            "sb3-mprs: interrupted (while exiting: the command had finished)"
        ], proc
    else:  # the process has ended with the command's status before the modules are freed
        assert (proc.returncode, proc.stderr) == (0, ""), proc


def test_an_empty_out_dir_writes_nothing_where_one_stands(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = [
        "train",
        "--method",
        "none",
        "--scenario",
        "2v3",
        "--env",
        "grid_size=6",
        "--budget",
        "128",
        "--out-dir",
        "",
    ]
    code, out, err = run_cli(argv, capsys)
    assert code == 2 and err.startswith("sb3-mprs: error: --out-dir is empty ('')") and len(err.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # it trained into '.' (model.zip, results.csv, ... where one stood)
