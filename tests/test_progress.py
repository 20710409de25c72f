"""The one progress implementation (wbc.progress): a few whole lines on a stream that is not a
terminal (a log file, a pipe), a one-line bar redrawn in place on a terminal; and every closed-loop
run uses it (a humanoid run used to write 101 ``\\r`` updates as one 4.6 kB line to a log).
"""

from __future__ import annotations

import io
import subprocess
import sys

import pytest

from wbc.progress import MARKS, Progress


class _FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_log_stream_gets_one_line_per_mark():
    out = io.StringIO()
    with Progress(2000, stream=out) as bar:
        for _ in range(2000):
            bar.update()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert len(lines) == len(MARKS) == 4, lines
    for pct, line in zip((25, 50, 75, 100), lines):  # 500, 1000, 1500, 2000 of 2000 by hand
        assert f"{pct:3d}% ({pct * 20}/2000 ticks)" in line, line


def test_log_stream_run_stopped_early_says_where():
    out = io.StringIO()
    bar = Progress(2000, stream=out)
    for _ in range(740):  # a fall at tick 740: 37 %
        bar.update()
    bar.close()
    bar.close()  # a second close adds nothing
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "25% (500/2000" in lines[0], lines
    assert "37% (740/2000 ticks) stopped" in lines[1], lines


def test_fraction_percent_and_postfix_on_a_log():
    out = io.StringIO()
    with Progress(100, stream=out, unit="%", desc="flying") as bar:
        bar.postfix("done 1")
        for f in (0.1, 0.3, 0.3, 0.2, 0.99, 1.0):  # the count never moves back
            bar.fraction(f)
        bar.write("a message")
    lines = out.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines[:4]] == ["  flying:  25%", "  flying:  50%", "  flying:  75%",
                                                      "  flying: 100%"], lines
    assert all(ln.endswith("done 1") for ln in lines[:4]) and lines[4] == "a message"


def test_terminal_gets_one_redrawn_line():
    tty = _FakeTty()
    with Progress(300, stream=tty) as bar:
        for _ in range(300):
            bar.update()
    text = tty.getvalue()
    assert "\r" in text and "300/300" in text
    assert text.count("\n") == 1 and text.endswith("\n"), repr(text)  # one line, finished on close


def test_disabled_or_empty_prints_nothing():
    for kw in ({"enabled": False}, {"total": 0}):
        out = _FakeTty()
        with Progress(**{"total": 10, **kw}, stream=out) as bar:
            bar.update(10)
        assert out.getvalue() == ""


@pytest.mark.slow
def test_humanoid_run_logs_a_few_lines(tmp_path):
    """``wbc run stand_push`` (Talos) with stderr a pipe: the four progress lines, no ``\\r``
    (on main: one line of 50 ``\\r`` updates for these 50 ticks, one per 2 %)."""
    r = subprocess.run([sys.executable, "-m", "wbc.cli", "run", "stand_push", "--duration", "0.05",
                        "--out", str(tmp_path / "o")], capture_output=True, timeout=600)  # bytes: "\r" kept
    err = r.stderr.decode()
    assert r.returncode == 0, err
    assert "\r" not in err, repr(err[:300])
    lines = [ln for ln in err.splitlines() if "simulating" in ln]
    assert len(lines) == 4 and "100% (50/50 ticks)" in lines[-1], err
