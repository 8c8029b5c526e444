"""``--view``, ``--paused``, ``--host`` and ``--port``: watching a run in the browser (pushtrack/viewer/live.py,
docs/viewer.md)."""

from __future__ import annotations

import argparse


def add_view_options(p: argparse.ArgumentParser, *, run: str, updated: str) -> None:
    """The live view's options for a command whose ``run`` (``"the filter"``) is shown ``updated`` (``"every
    frame"``)."""
    p.add_argument("--view", action="store_true",
                   help=f"serve the viewer while {run} runs, updated {updated} (with a pause button), and keep it up"
                        " as the timeline viewer of the finished run until Ctrl-C")
    p.add_argument("--paused", action="store_true",
                   help=f"with --view: start paused, so that {run} waits for the page's resume button")
    p.add_argument("--host", default="127.0.0.1",
                   help="with --view: the address to bind (default: 127.0.0.1, this machine only)")
    p.add_argument("--port", type=int, default=8080, help="with --view: the port (default: 8080)")


def check_view_options(args: argparse.Namespace) -> None:
    """Before any work: the port is free (BadInput otherwise)."""
    if args.view:
        from pushtrack.viewer.server import check_port

        check_port(args.host, args.port)
