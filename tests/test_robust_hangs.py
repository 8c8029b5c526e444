"""Robustness, class 7: no hang, no orphan (docs/robustness.md).

viser takes every bind error for a taken port and tries the next port for ever; ``view`` and ``demo --view``
check the address before any work (pushtrack.viewer.server.check_port). A port that is taken is refused too
(tests/test_live_view.py). Bootstrap's Dask workers end with a parent killed by SIGKILL.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path

import pytest

from pushtrack.cli import main
from tests._robust import error_line, start_paused

NOT_OURS = "192.0.2.1"  # TEST-NET-1 (RFC 5737): never an address of this machine


def test_view_on_an_address_it_cannot_bind_says_so(tiny_set, capsys):
    assert main(["view", str(tiny_set / "trial_0000"), "--host", NOT_OURS, "--port", "8080"]) == 2
    assert error_line(capsys) == (f"pushtrack view: error: --host: cannot listen on {NOT_OURS}:8080: Cannot assign"
                                  " requested address")


def test_view_on_a_name_that_does_not_resolve_says_so(tiny_set, capsys):
    assert main(["view", str(tiny_set / "trial_0000"), "--host", "no-such-host.invalid"]) == 2
    assert "--host: cannot resolve 'no-such-host.invalid'" in error_line(capsys)


@pytest.mark.parametrize("port", ["-1", "0", "70000"])
def test_demo_view_with_a_bad_port_fails_before_the_demo(tmp_path, capsys, port):
    assert main(["demo", "--view", "--port", port, "--out", str(tmp_path / "demo")]) == 2
    assert error_line(capsys) == f"pushtrack demo: error: --port: must be 1-65535, got {port}"
    assert not (tmp_path / "demo").exists()


def _session_members(sid: int) -> list[int]:
    """The processes of session ``sid`` (field 6 of /proc/PID/stat)."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended while we looked
            continue
        if int(fields[3]) == sid:
            members.append(int(stat.parent.name))
    return members


def test_bootstrap_workers_end_with_their_parent(tmp_path, tiny_set):
    # the run stops itself (SIGSTOP) at its second atomic write, the first track after plan.json: the Dask
    # cluster's worker processes are up; then the parent is SIGKILLed, as a scheduler or the OOM killer would
    args = ["bootstrap", str(tiny_set), "--rounds", "0", "--holdout", "1", "--particles", "3", "--jobs", "2",
            "--out", str(tmp_path / "run")]
    proc = start_paused(args, "write:2", new_session=True, timeout=240)
    try:
        workers = [pid for pid in _session_members(proc.pid) if pid != proc.pid]
        assert len(workers) >= 2, "no worker processes beside the parent"
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 60
        while _session_members(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert _session_members(proc.pid) == [], "worker processes outlived their parent by a minute"
    finally:
        for pid in _session_members(proc.pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
