"""Whether the viewer can listen where it is asked to, checked before any work (``view``, ``demo --view``)."""

from __future__ import annotations

import errno
import socket

from predictors.errors import BadInput


def check_bind(host: str, port: int) -> None:
    """Refuse an address this machine cannot listen on; a taken port is fine (the viewer takes the next one).

    viser takes every bind error for a taken port and tries the next port for ever, so an address that is
    not this machine's would hang the command without a word.

    Raises:
        BadInput: ``host`` does not resolve, or is not an address of this machine (named ``--host``).
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise BadInput("--host", f"cannot resolve {host!r}: {exc.strerror}") from None
    problem = None
    for family, kind, proto, _, address in infos:
        with socket.socket(family, kind, proto) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                sock.bind(address)
                return
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    return  # taken: the viewer moves to a free port and says so
                problem = exc
    raise BadInput("--host", f"cannot listen on {host}:{port}: {problem.strerror if problem else 'no address'}")
