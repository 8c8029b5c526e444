"""Robustness, class 7: no hang (docs/robustness.md).

viser takes every bind error for a taken port and tries the next port for ever; ``view`` and ``demo --view``
check the address before any work (pushtrack.viewer.server.check_port). A port that is taken is refused too
(tests/test_live_view.py).
"""

from __future__ import annotations

import pytest

from pushtrack.cli import main
from tests._robust import error_line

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
