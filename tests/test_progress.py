"""Progress: a bar on a terminal, silence in logs."""

import io

from robotom.progress import TerminalProgress


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_bar_on_a_terminal_with_time_left():
    s = FakeTTY()
    bar = TerminalProgress(s, width=10)
    bar("runs", 1, 4)
    bar("runs", 4, 4)
    bar.close()
    out = s.getvalue()
    assert "runs" in out and "1/4" in out and "4/4" in out and "left" in out
    assert "[" + "#" * 10 + "]" in out and out.endswith("\n")


def test_quiet_when_not_a_terminal():
    s = io.StringIO()
    bar = TerminalProgress(s)
    bar("observer", 3, 12)
    bar.close()
    assert s.getvalue() == ""
