"""Robustness, class 7: no hang (docs/robustness.md).

viser takes every bind error for a taken port and tries the next port for ever; ``view`` and ``demo --view``
check the address before any work (pushtrack/commands/_bind.py). A port that is taken stays fine: the viewer
moves to a free one.
"""

from __future__ import annotations

import socket

import pytest

from pushtrack.cli import main
from tests._robust import error_line

NOT_OURS = "192.0.2.1"  # TEST-NET-1 (RFC 5737): never an address of this machine


def test_view_on_an_address_it_cannot_bind_says_so(tiny_set, capsys):
    assert main(["view", str(tiny_set / "trial_0000"), "--host", NOT_OURS, "--port", "0"]) == 2
    assert error_line(capsys) == (f"pushtrack view: error: --host: cannot listen on {NOT_OURS}:0: Cannot assign"
                                  " requested address")


def test_view_on_a_name_that_does_not_resolve_says_so(tiny_set, capsys):
    assert main(["view", str(tiny_set / "trial_0000"), "--host", "no-such-host.invalid"]) == 2
    assert "--host: cannot resolve 'no-such-host.invalid'" in error_line(capsys)


def test_a_taken_port_is_not_an_error_of_the_check():
    from pushtrack.commands._bind import check_bind

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        check_bind("127.0.0.1", taken.getsockname()[1])  # the viewer moves to the next port and says so


@pytest.mark.parametrize("port", ["-1", "70000"])
def test_demo_view_with_a_bad_port_fails_before_the_demo(tmp_path, capsys, port):
    assert main(["demo", "--view", "--port", port, "--out", str(tmp_path / "demo")]) == 2
    assert error_line(capsys) == f"pushtrack demo: error: --port: must be 0-65535, got {port}"
    assert not (tmp_path / "demo").exists()
