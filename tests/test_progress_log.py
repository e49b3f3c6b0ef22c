"""A finished run's training log is stored gzip-compressed and read back, in either form, as the very log SB3 wrote."""

from __future__ import annotations

import gzip

import pytest

from sb3_mprs.experiments import progress_log
from sb3_mprs.experiments.progress_log import COMPRESSED, PLAIN
from sb3_mprs.experiments.storage import read_rows

LOG = (
    "time/fps,eval/global_return,rollout/ep_rew_mean,train/loss,train/approx_kl,time/total_timesteps\n"
    "2016,277.0006835993639,264.3931294950517,,,6144\n"
    "3300,,305.45893796408404,112.35145568847656,0.0020272194,12288\n"
    '4123,,-1e-05,"7.5,quoted",nan,18432\n'
)
"""A log as SB3's CSV logger writes it: empty cells, shortest-repr floats, a quoted cell, ``nan``."""


def _run_folder(tmp_path, name="run", log=LOG):
    folder = tmp_path / name
    folder.mkdir()
    (folder / PLAIN).write_text(log, encoding="utf-8")
    return folder


def test_a_compressed_log_reads_back_identically(tmp_path):
    folder = _run_folder(tmp_path)
    plain_rows = read_rows(folder / PLAIN, {})
    assert progress_log.read_progress(folder) == plain_rows  # the plain form, before
    assert progress_log.compress(folder) is True
    assert not (folder / PLAIN).exists() and (folder / COMPRESSED).is_file()
    assert gzip.decompress((folder / COMPRESSED).read_bytes()) == LOG.encode()  # byte for byte
    assert progress_log.find(folder) == folder / COMPRESSED
    assert progress_log.read_text(folder) == LOG
    assert progress_log.read_progress(folder) == plain_rows
    assert read_rows(folder / COMPRESSED, {}) == plain_rows  # read_rows opens a .gz path itself
    assert progress_log.read_progress(folder, {"time/fps": int})[1]["time/fps"] == 3300


def test_compressing_is_idempotent_and_deterministic(tmp_path):
    first, second = _run_folder(tmp_path, "a"), _run_folder(tmp_path, "b")
    progress_log.compress(first)
    packed = (first / COMPRESSED).read_bytes()
    assert progress_log.compress(first) is False  # nothing left to do
    assert (first / COMPRESSED).read_bytes() == packed
    progress_log.compress(second)
    assert (second / COMPRESSED).read_bytes() == packed  # no name, no time in the header: same log, same file
    assert packed[4:8] == b"\0\0\0\0"  # mtime 0


def test_a_conversion_cut_short_is_finished(tmp_path):
    folder = _run_folder(tmp_path)
    (folder / COMPRESSED).write_bytes(progress_log.compress_bytes(LOG.encode())[:20])  # truncated
    assert progress_log.compress(folder) is True
    assert progress_log.read_text(folder) == LOG
    # a stale compressed log beside a newer plain one (a resumed run's) gives way to the plain one
    (folder / PLAIN).write_text(LOG + "5000,,1.0,2.0,0.1,24576\n")
    progress_log.compress(folder)
    assert progress_log.read_text(folder).endswith("24576\n") and not (folder / PLAIN).exists()


def test_no_log_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"holds no training log \(progress.csv or progress.csv.gz\)"):
        progress_log.find(tmp_path)
    assert progress_log.compress(tmp_path) is False


def test_only_finished_runs_are_converted(tmp_path, capsys):
    runs = tmp_path / "out" / "runs"
    runs.mkdir(parents=True)
    done = _run_folder(runs, "mprs-2v3-s0-aaaa")
    (done / "done.json").write_text("{}")
    partial = _run_folder(runs, "mprs-2v3-s1-bbbb.partial")  # still training: its log is being written
    unmarked = _run_folder(runs, "mprs-2v3-s2-cccc")
    assert progress_log.compress_finished(tmp_path / "out") == [done]
    assert (done / COMPRESSED).is_file() and not (done / PLAIN).exists()
    assert (partial / PLAIN).is_file() and (unmarked / PLAIN).is_file()
    assert progress_log.compress_finished(tmp_path / "out") == []  # idempotent
    assert progress_log.main([str(tmp_path / "out")]) == 0
    assert "compressed 0 training log(s)" in capsys.readouterr().out
    assert progress_log.main([str(tmp_path / "missing"), str(tmp_path / "out")]) == 2  # the others still done
    captured = capsys.readouterr()
    assert "missing has no runs/ folder" in captured.err and "compressed 0 training log(s)" in captured.out
