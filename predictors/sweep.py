"""Sweeps of independent pieces of work, run on a Dask cluster or in this process (docs/cluster.md).

Every experiment is a sweep: Fig. 9's objects x folds x configurations, the trials of a recording or of an
evaluation, a bootstrap round's tracks. A :class:`Piece` is a module-level function and its arguments, all
of them data (arrays, bytes, dataclasses; a trial travels as its files' bytes, :func:`pack_directory`), so
that a worker needs no file of the client's and no shared filesystem; it returns its result as data, and
the client writes every output. Results come back in the order the pieces were given, whatever order they
finish in, and each piece draws from its own seed, so the files do not depend on where the pieces ran:
``--jobs 1`` (this process), ``--jobs N`` (an embedded cluster of N worker processes) or ``--scheduler
ADDRESS`` (a cluster of one's own: ``dask scheduler`` and ``dask worker`` on other machines, or
dask-jobqueue on Slurm or PBS).

Dask moves the pieces and results between the client and its workers with its own serialisation (pickle
among them): that is one run's processes talking to each other. Nothing here reads a pickle from a file.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from predictors.errors import BadInput

SCHEDULER_ENV = "PUSHTRACK_SCHEDULER"

#: Dask settings of the workers that run pushtrack's pieces (why: predictors.sweep_nanny), set for the
#: embedded cluster here and handed to a ``dask worker``'s workers by that nanny preload
WORKER_CONFIG = {
    # the nanny leaves the variable unset (distributed.nanny._get_env_variables skips None)
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # no statistical profile (the dashboard's profile page stays empty; its task stream still works)
    "distributed.worker.profile.enabled": False,
    # a piece takes seconds: the memory limit is still enforced, a second late at most
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.disk": False,
    "distributed.admin.tick.interval": "1s",  # the event loop's health check (it only warns)
}


@dataclass(frozen=True)
class Piece:
    """One piece of work of a sweep.

    Attributes:
        name: what it is, for progress and errors ("box fold 3 trial_0012").
        fn: a module-level function (a worker imports it by name).
        args: its arguments: data, and :class:`Shared` handles to data many pieces use.
    """

    name: str
    fn: Callable[..., Any]
    args: tuple = ()


class PieceFailed(RuntimeError):
    """A piece raised: the sweep stopped, keeping the outputs of the pieces that had finished.

    Attributes:
        piece: the piece's name.
        error: the exception, as the worker raised it.
        remote_traceback: the traceback where it was raised (on a worker or here), as text.
    """

    def __init__(self, piece: str, error: BaseException, remote_traceback: str) -> None:
        self.piece, self.error, self.remote_traceback = piece, error, remote_traceback
        super().__init__(f"piece {piece!r} failed: {type(error).__name__}: {error}")

    def __reduce__(self):
        return (type(self), (self.piece, self.error, self.remote_traceback))


@dataclass(frozen=True)
class Shared:
    """Data that many pieces use (a model, a trial), sent to the cluster once; put it in a piece's args."""

    value: Any  # the data itself (in this process) or a Dask future of it


@dataclass(frozen=True)
class DirectoryData:
    """A directory's files as data: what a worker needs of a trial, with no shared filesystem.

    Attributes:
        name: the directory's name (a trial's name).
        files: file name → its bytes (flat: a trial has no subdirectories).
    """

    name: str
    files: dict[str, bytes]


def pack_directory(path: str | os.PathLike, *, hollow: Sequence[str] = ()) -> DirectoryData:
    """A directory's regular files as data (sub-directories and hidden files left out).

    Args:
        path: the directory (a trial).
        hollow: files whose content stays behind: they travel empty, so that a reader that checks they
            exist (the trial reader, for the video meta.json names) still finds them, and a piece that reads
            one fails (``video.mp4`` when the piece reads no video).

    Raises:
        BadInput: no such directory.
    """
    path = Path(path)
    if not path.is_dir():
        raise BadInput(path, "no such directory")
    files = {p.name: b"" if p.name in hollow else p.read_bytes() for p in sorted(path.iterdir())
             if p.is_file() and not p.name.startswith(".")}
    return DirectoryData(name=path.name, files=files)


@contextlib.contextmanager
def unpacked(data: DirectoryData) -> Iterator[Path]:
    """Write a :class:`DirectoryData` into a private temporary directory named like the original; yield it.

    The directory is removed afterwards: a worker keeps nothing of a piece.
    """
    root = Path(tempfile.mkdtemp(prefix="pushtrack-piece-"))
    try:
        folder = root / data.name
        folder.mkdir()
        for name, content in data.files.items():
            (folder / name).write_bytes(content)
        yield folder
    finally:
        shutil.rmtree(root, ignore_errors=True)


def write_directory(data: DirectoryData, path: str | os.PathLike) -> Path:
    """Write a :class:`DirectoryData` to ``path`` atomically (renamed into place when complete)."""
    from predictors.io import atomic_directory

    path = Path(path)
    with atomic_directory(path) as tmp:
        for name, content in data.files.items():
            (tmp / name).write_bytes(content)
    return path


def comparable_outputs(folder: str | os.PathLike) -> dict[str, Any]:
    """A run's files as what must not depend on where its pieces ran: relative path → the file's bytes, but
    JSON without its timing fields (keys containing "seconds") and markdown tables without their last
    column (s/trial). ``--jobs 1``, ``--jobs N`` and a cluster must give equal ones."""

    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if "seconds" not in k}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    import json

    folder = Path(folder)
    out: dict[str, Any] = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        key = str(path.relative_to(folder))
        if path.suffix == ".json":
            out[key] = strip(json.loads(path.read_text()))
        elif path.suffix == ".md":
            out[key] = [line.rsplit("|", 2)[0] if line.startswith("| ") else line
                        for line in path.read_text().splitlines()]
        else:
            out[key] = path.read_bytes()
    return out


def default_jobs() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _data(value: Any) -> Any:
    """The task that holds a :class:`Shared` value on the cluster."""
    return value


def _resolve(value: Any) -> Any:
    """``value`` with every :class:`Shared` replaced by its data (in this process) or its future (Dask)."""
    if isinstance(value, Shared):
        return value.value
    if isinstance(value, tuple):
        return tuple(_resolve(v) for v in value)
    if isinstance(value, list):
        return [_resolve(v) for v in value]
    if isinstance(value, dict):
        return {k: _resolve(v) for k, v in value.items()}
    return value


class Sweep:
    """Where a sweep's pieces run. A context manager; the cluster starts on the first sweep that needs it.

    Args:
        jobs: worker processes of an embedded local cluster (default: one per core); 1 runs every piece
            in this process, one after another (for debugging: breakpoints and plain tracebacks work).
        scheduler: the address of an existing Dask scheduler (``tcp://host:8786``) to use instead; default
            the environment variable ``PUSHTRACK_SCHEDULER``, when set and ``jobs`` is not given.

    Raises:
        BadInput: ``jobs`` below 1, or both ``jobs`` and ``scheduler`` given (named by these settings; the
            command line reports them by its flags).
    """

    def __init__(self, *, jobs: int | None = None, scheduler: str | None = None) -> None:
        if jobs is not None and jobs < 1:
            raise BadInput("jobs", f"must be at least 1, got {jobs}")
        if jobs is not None and scheduler:
            raise BadInput("scheduler", "give either jobs (a local cluster) or a scheduler (an existing one)")
        if scheduler is None and jobs is None:
            scheduler = os.environ.get(SCHEDULER_ENV) or None
        self.scheduler = scheduler
        self.jobs = jobs if jobs is not None else (None if scheduler else default_jobs())
        self._client: Any = None
        self._cluster: Any = None

    @property
    def local(self) -> bool:
        """Whether pieces run in this process."""
        return self.scheduler is None and self.jobs == 1

    def __enter__(self) -> "Sweep":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect from the cluster (and stop it, when it is the embedded one)."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def _connect(self) -> Any:
        if self._client is not None:
            return self._client
        import logging

        import dask
        from distributed import Client, LocalCluster

        # for the embedded cluster's nannies and workers, now and when a nanny restarts its worker
        dask.config.set(WORKER_CONFIG)

        if self.scheduler:
            try:
                self._client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise BadInput("scheduler", f"no Dask scheduler answers at {self.scheduler}: {exc}") from None
        else:
            # one thread per worker: the pieces are numpy and pybullet code that holds the GIL; the nanny
            # pins BLAS to one thread per worker (distributed's pre-spawn-environ). The workers' own logs
            # stay quiet: a piece's error reaches the command, which reports it once.
            self._cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                         dashboard_address=":0", silence_logs=logging.CRITICAL)
            self._client = Client(self._cluster)
        return self._client

    def share(self, value: Any) -> Shared:
        """Send data that many pieces use to the cluster once (in this process: keep it)."""
        if self.local:
            return Shared(value)
        # a task that returns the data, not scattered data: the scheduler keeps the task, so a worker that
        # dies holding the only copy costs a re-run of the task, where scattered data would be lost for good
        return Shared(self._connect().submit(_data, value, key=f"data-{uuid.uuid4().hex}", pure=False))

    def share_each(self, values: Sequence[Any]) -> list[Shared]:
        """:meth:`share` for each of ``values``."""
        return [self.share(v) for v in values]

    def run(self, pieces: Sequence[Piece], *,
            on_done: Callable[[int, Piece, Any], None] | None = None) -> list[Any]:
        """Run every piece; call ``on_done(index, piece, result)`` here as each finishes.

        ``on_done`` is where the client writes a piece's outputs and counts progress: it sees every piece
        that finished, in the order they finished, before a failure stops the sweep. A worker that dies has
        its pieces run again elsewhere (Dask does this).

        Returns:
            The results, in the order of ``pieces``.

        Raises:
            BadInput: a piece raised it (as itself: the command reports it in one line).
            PieceFailed: a piece raised anything else; the pieces not yet finished are cancelled.
        """
        pieces = list(pieces)
        results: list[Any] = [None] * len(pieces)
        # one piece and no cluster yet: starting the embedded one would only cost time
        alone = len(pieces) <= 1 and self._client is None and not self.scheduler
        if self.local or alone:
            for i, piece in enumerate(pieces):
                try:
                    results[i] = piece.fn(*_resolve(piece.args))
                except BadInput:
                    raise
                except Exception as exc:
                    raise PieceFailed(piece.name, exc, traceback.format_exc()) from exc
                if on_done is not None:
                    on_done(i, piece, results[i])
            return results
        from distributed import as_completed

        client = self._connect()
        futures = {}
        for i, piece in enumerate(pieces):
            key = f"{piece.fn.__name__.strip('_') or 'piece'}-{uuid.uuid4().hex}"
            futures[client.submit(piece.fn, *_resolve(piece.args), key=key, pure=False)] = i
        try:
            # results come back in batches as they finish; an error arrives as (type, exception, traceback)
            for future, result in as_completed(futures, with_results=True, raise_errors=False):
                i = futures[future]
                if future.status == "error":
                    _, error, tb = result
                    if isinstance(error, BadInput):
                        raise error
                    text = "".join(traceback.format_exception(type(error), error, tb))
                    raise PieceFailed(pieces[i].name, error, text) from error
                results[i] = result
                if on_done is not None:
                    on_done(i, pieces[i], result)
        except BaseException:
            client.cancel(list(futures))
            raise
        return results
