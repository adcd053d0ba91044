"""Helpers of the tests that drive the real command in real processes (campaign, reproduce):
the command, the processes below one (from Linux /proc), whether they are still alive."""

import sys
import time
from pathlib import Path

import pytest

needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")


def drake_pfl_command() -> list[str]:
    script = Path(sys.executable).with_name("drake-pfl")
    return [str(script)] if script.exists() else [sys.executable, "-m", "drake_pfl.apps.cli"]


def _parents() -> dict[int, int]:
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    return parents


def children(pid) -> list[int]:
    """The child processes of `pid`."""
    return [p for p, parent in _parents().items() if parent == pid]


def descendants(pid) -> list[int]:
    """The processes below `pid`, at any depth."""
    parents = _parents()
    found, frontier = [], {pid}
    while frontier:
        kids = [p for p, parent in parents.items() if parent in frontier]
        found += kids
        frontier = set(kids)
    return found


def cmdline(pid) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def alive(pids, within=5.0) -> list[int]:
    """Those of `pids` still running after `within` seconds."""
    deadline = time.monotonic() + within
    while (left := [p for p in pids if Path(f"/proc/{p}").exists()]) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left
