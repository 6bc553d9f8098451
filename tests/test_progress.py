"""Progress bars on an interactive terminal only; the plain lines unchanged elsewhere."""

import io

import pytest

from vrs_symbolic.progress import ProgressBar, interactive
from vrs_symbolic.tune.core import Progress


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture
def no_ci(monkeypatch):
    for name in ("CI", "VRS_NO_PROGRESS_BAR"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("TERM", "xterm")


def test_interactive_only_on_a_terminal_outside_ci(no_ci, monkeypatch):
    assert interactive(io.StringIO()) is False
    assert interactive(FakeTerminal()) is True
    monkeypatch.setenv("CI", "true")
    assert interactive(FakeTerminal()) is False
    monkeypatch.setenv("CI", "0")
    assert interactive(FakeTerminal()) is True
    monkeypatch.setenv("VRS_NO_PROGRESS_BAR", "1")
    assert interactive(FakeTerminal()) is False


def test_without_a_terminal_the_lines_are_unchanged(no_ci):
    stream, lines = io.StringIO(), []
    with ProgressBar(3, "demo", log=lines.append, stream=stream) as bar:
        for k in range(3):
            bar.write(f"line {k}")
            bar.update()
    assert lines == ["line 0", "line 1", "line 2"]
    assert stream.getvalue() == ""  # no bar, no control characters


def test_on_a_terminal_a_bar_runs_and_the_lines_still_go_to_log(no_ci):
    term, lines = FakeTerminal(), []
    with ProgressBar(4, "demo", log=lines.append, stream=term) as bar:
        for k in range(4):
            bar.write(f"line {k}")
            bar.update(postfix=f"k={k}")
    assert lines == [f"line {k}" for k in range(4)]
    shown = term.getvalue()
    assert "demo" in shown and "4/4" in shown and "k=3" in shown


def test_tuner_progress_plain_lines_every_tenth(no_ci):
    stream = io.StringIO()
    progress = Progress("ipopt", stream=stream, every=10)
    for it in range(25):
        progress.update(it, 1.0 / (it + 1), 1.0 / (it + 1), {"K_x": 0.6})
    progress.close()
    lines = stream.getvalue().splitlines()
    assert [line.split()[2] for line in lines] == ["0", "10", "20"]
    assert all(line.startswith("[ipopt] it") for line in lines)


def test_tuner_progress_bar_on_a_terminal(no_ci):
    term = FakeTerminal()
    progress = Progress("cma", stream=term, total=5)
    for it in range(5):
        progress.update(it, 2.0, 1.5, {"K_y": 3.2})
    progress.close()
    shown = term.getvalue()
    assert "[cma]" in shown and "5/5" in shown and "best=1.5" in shown
    assert "\n[cma] it" not in shown  # the plain lines are not printed too
