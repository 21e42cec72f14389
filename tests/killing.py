"""Killing a command the moment a file appears (the resume tests of reproduce), and an EEA run
after a given cycle (the checkpoint tests)."""

import signal
import subprocess
import time
from pathlib import Path

from robotom.eea import Hook


def kill_when(cmd: list[str], path: Path, timeout: float = 120.0) -> None:
    """Start ``cmd``, SIGKILL it as soon as ``path`` exists (or it ends, or ``timeout`` s pass),
    and assert that ``path`` appeared before the kill."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert path.exists(), f"{path.name} did not appear before the kill"


class Killed(Exception):
    """What :class:`KillAfter` raises: the run stops as a killed process would, its checkpoint kept."""


class KillAfter(Hook):
    """An EEA hook that kills the run once cycle ``cycles`` is done (and checkpointed before it)."""

    def __init__(self, cycles: int) -> None:
        self.cycles = cycles

    def after_cycle(self, observer, state) -> None:
        if state.cycle == self.cycles:
            raise Killed
