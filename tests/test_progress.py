"""Progress of long loops: a bar on a terminal, log lines elsewhere, nothing with --quiet."""

from __future__ import annotations

import io
import sys

import numpy as np

from frontex_sfm.progress import Progress, StageTimer, log, progress, setup_logging


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_log_lines_without_a_terminal(capsys):
    setup_logging()
    with Progress(3, "depth maps") as bar:
        for i in range(3):
            bar.step("  depth map %d/%d: %s", i + 1, 3, f"p{i}.jpg")
    assert capsys.readouterr().err.splitlines() == [f"  depth map {i}/3: p{i - 1}.jpg" for i in (1, 2, 3)]
    assert list(progress(["a", "b"], what="photos rendered", describe=str)) == ["a", "b"]
    assert capsys.readouterr().err.splitlines() == ["  photos rendered 1/2: a", "  photos rendered 2/2: b"]


def test_long_loops_log_every_tenth(capsys):
    setup_logging()
    for _ in progress(range(1000), what="chunks"):
        pass
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f"  chunks {n}/1000" for n in range(100, 1001, 100)]


def test_a_bar_on_a_terminal(monkeypatch):
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    setup_logging()
    with Progress(4, "photos") as bar:
        for i in range(4):
            if i == 2:
                log.warning("skipping photo 3")  # written above the bar, on a line of its own
            bar.step("  photo %d/%d", i + 1, 4)
    out = term.getvalue()
    assert "photos:" in out and "%|" in out and "/4 [" in out  # tqdm's bar, with its count
    assert "  photo 1/4" not in out  # per-item lines give way to the bar
    assert "skipping photo 3\n" in out


def test_quiet_silences_the_bar(monkeypatch):
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    setup_logging(quiet=True)
    with Progress(4, "photos") as bar:
        for i in range(4):
            bar.step("  photo %d/%d", i + 1, 4)
    assert term.getvalue() == ""


def test_stage_timer_records_peak_memory():
    timer = StageTimer()
    with timer.stage("big"):
        block = np.ones(64 * 2**20 // 8)  # 64 MiB, touched
        block.sum()
    with timer.stage("small"):
        pass
    assert timer.peak_bytes["big"] >= 64 * 2**20
    assert set(timer.seconds) == {"big", "small"}
