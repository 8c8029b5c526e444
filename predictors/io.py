"""Files in and out: atomic writes, JSON, YAML and .npz readers with one-line errors, the shipped configuration.

Atomic writes: a crash never leaves a half-written file that looks whole. Readers raise
:class:`~predictors.errors.BadInput` naming the file. The shipped configuration (the repository's
``configs/``) is installed as the package ``pushtrack_configs`` and found through importlib.resources.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import importlib.resources
import io
import json
import math
import multiprocessing
import os
import re
import shutil
import signal
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from predictors.errors import BadInput

CONFIG_PACKAGE = "pushtrack_configs"


def config_path(*parts: str) -> Path:
    """The path of a configuration file shipped with pushtrack, e.g. ``config_path("worlds", "real.yaml")``."""
    path = importlib.resources.files(CONFIG_PACKAGE)
    for part in parts:
        path = path.joinpath(part)
    return Path(str(path))


# -- atomic writes -------------------------------------------------------------------------------------
#
# A temporary file or directory of ours is named ``.NAME.pushtrack-PID-RANDOM.tmp`` (``.old`` for a directory
# being replaced; a video keeps its container's ending after ``.tmp``), beside NAME. The PID is the writing
# process's: a temporary whose process is gone was left by a killed run, and the next write of NAME removes
# it (:func:`clean_stale_temporaries`). Temporaries of live processes (a concurrent run) are left alone.

_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.pushtrack-(?P<pid>\d+)-[^.]+\.(tmp|old)(\.[A-Za-z0-9]+)?$")
# A test hook (docs/robustness.md): PUSHTRACK_TEST_KILL_AT="POINT" or "POINT:N" makes the process send itself
# a signal (SIGKILL, or PUSHTRACK_TEST_SIGNAL, e.g. SIGSTOP) the Nth time (default: the first) it reaches
# POINT: "write" (an atomic write, complete but not yet renamed into place), "publish" (a group's member
# renamed into place) or "plan" (bootstrap's plan.json written), so that tests kill or pause a run at a
# chosen moment. Unset, it does nothing. It acts in the command's own process only: a sweep's worker processes
# (started by multiprocessing) inherit the variable, and their private writes must not count.
KILL_HOOK_ENV = "PUSHTRACK_TEST_KILL_AT"
SIGNAL_HOOK_ENV = "PUSHTRACK_TEST_SIGNAL"
_hook_counts: dict[str, int] = {}


def kill_point(point: str) -> None:
    """The test hook: signal this process here when ``$PUSHTRACK_TEST_KILL_AT`` names ``point``."""
    spec = os.environ.get(KILL_HOOK_ENV)
    if not spec or multiprocessing.parent_process() is not None:
        return
    name, _, nth = spec.partition(":")
    if name != point:
        return
    _hook_counts[point] = _hook_counts.get(point, 0) + 1
    if _hook_counts[point] == int(nth or 1):
        os.kill(os.getpid(), getattr(signal, os.environ.get(SIGNAL_HOOK_ENV, "SIGKILL")))


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def clean_stale_temporaries(directory: str | os.PathLike, name: str | None = None) -> list[Path]:
    """Remove the temporaries of our own naming that killed runs left in ``directory``.

    Args:
        directory: where to look.
        name: only the temporaries of this output (None: of every output).

    Returns:
        What was removed.
    """
    directory = Path(directory)
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        match = _TEMPORARY.match(entry.name)
        if match is None or (name is not None and match["name"] != name) or _pid_alive(int(match["pid"])):
            continue
        path = Path(entry.path)
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
        removed.append(path)
    return removed


def _temporary_prefix(path: Path) -> str:
    return f".{path.name}.pushtrack-{os.getpid()}-"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: Path, mode: int) -> None:
    """mkstemp/mkdtemp create private files; give the result the permissions a plain open() would."""
    os.chmod(path, mode & ~_umask())


def _cannot_write(path: Path, exc: OSError, *, there: bool = False) -> BadInput:
    return BadInput(path, f"cannot write{' there' if there else ''}: {exc.strerror or exc}")


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _cannot_write(path, exc, there=True) from None
    clean_stale_temporaries(path.parent, path.name)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it into place only if the block succeeds.

    Inside :func:`output_group` the rename of a member of the group waits for the group to be complete.

    Args:
        path: the final file.
        suffix: the temporary file's ending after ``.tmp`` (a video writer picks its container by it).

    Raises:
        BadInput: the file cannot be written (its folder cannot be made, the disk is full, ...); nothing is
            left behind.
    """
    path = Path(path)
    _make_parent(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path),
                                   suffix=".tmp" if suffix == ".tmp" else f".tmp{suffix}")
    except OSError as exc:
        raise _cannot_write(path, exc, there=True) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        try:
            yield tmp_path
            _publish_mode(tmp_path, 0o666)
            kill_point("write")
            group = _GROUP.get()
            if group is not None and group.holds(path):
                group.stage(path, tmp_path)
                tmp_path = None  # the group renames it (or removes it)
            else:
                os.replace(tmp_path, path)
        except OSError as exc:
            raise _cannot_write(path, exc) from None
    finally:
        if tmp_path is not None and tmp_path.exists():
            tmp_path.unlink()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write text to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def atomic_write_json(path: str | os.PathLike, obj: object) -> None:
    """Write JSON to ``path`` atomically, indented for people."""
    atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def atomic_savez(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """``np.savez_compressed`` atomically. Arrays must not be object arrays (no pickles, ever)."""
    buffer = io.BytesIO()
    for name, value in arrays.items():
        if np.asarray(value).dtype == object:
            raise ValueError(f"{name}: object arrays would need pickle; refusing")
    np.savez_compressed(buffer, **arrays)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getvalue())


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary directory beside ``path``; rename it to ``path`` only if the block succeeds.

    An existing ``path`` is replaced only after the new one is complete.

    Args:
        path: the final directory.

    Raises:
        BadInput: the directory cannot be written (the disk is full, ...); nothing is left behind.
    """
    path = Path(path)
    _make_parent(path)
    try:
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=_temporary_prefix(path), suffix=".tmp"))
    except OSError as exc:
        raise _cannot_write(path, exc, there=True) from None
    try:
        try:
            yield tmp
            _publish_mode(tmp, 0o777)
            kill_point("write")
            if path.exists():
                old = Path(tempfile.mkdtemp(dir=path.parent, prefix=_temporary_prefix(path), suffix=".old"))
                os.rmdir(old)
                os.replace(path, old)
                os.replace(tmp, path)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, path)
        except OSError as exc:
            raise _cannot_write(path, exc) from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


# -- groups of outputs -----------------------------------------------------------------------------------


class _Group:
    def __init__(self, primary: Path, members: list[Path], stale: list[Path]) -> None:
        self.primary, self.members, self.stale = primary, members, stale
        self.staged: dict[Path, Path] = {}

    def holds(self, path: Path) -> bool:
        return _key(path) in {_key(m) for m in self.members}

    def stage(self, path: Path, tmp: Path) -> None:
        self.staged[_key(path)] = tmp

    def publish(self) -> None:
        with _locked(self.primary.parent / f".{self.primary.name}.pushtrack.lock", wait=True):
            # the old primary goes first and the new one comes last: a reader that finds the primary finds
            # beside it only files of the same run (a kill in between leaves no primary, never a mixture)
            self.primary.unlink(missing_ok=True)
            for path in self.stale:
                if _key(path) not in self.staged:
                    path.unlink(missing_ok=True)
            order = [m for m in self.members if _key(m) != _key(self.primary)] + [self.primary]
            for member in order:
                tmp = self.staged.pop(_key(member), None)
                if tmp is not None:
                    os.replace(tmp, member)
                    kill_point("publish")

    def discard(self) -> None:
        for tmp in self.staged.values():
            tmp.unlink(missing_ok=True)


def _key(path: Path) -> str:
    return os.path.abspath(path)


_GROUP: contextvars.ContextVar[_Group | None] = contextvars.ContextVar("pushtrack_output_group", default=None)


@contextlib.contextmanager
def output_group(primary: str | os.PathLike, members: Sequence[str | os.PathLike | None] = (), *,
                 stale: Sequence[str | os.PathLike] = ()) -> Iterator[None]:
    """Write the files of one run as a group: each member's atomic write (:func:`atomic_path`) inside the
    block is held back, and when the block succeeds all are renamed into place, ``primary`` last, after the
    old ``primary`` was removed. A reader that finds the primary (a track, a prediction) finds beside it only
    files of the same run; a failed block publishes nothing.

    Args:
        primary: the group's main file.
        members: the other files of the group (None entries are ignored).
        stale: files of the group's naming that this run may not write (``P.samples.npz`` without
            ``--samples``): left from an older run, they are removed when the group is published.
    """
    primary = Path(primary)
    paths = [Path(m) for m in members if m is not None]
    group = _Group(primary, [primary, *paths], [Path(s) for s in stale])
    created = sorted({a for p in group.members for a in _missing_folders(p)}, key=lambda a: -len(a.parts))
    token = _GROUP.set(group)
    try:
        yield
        try:
            group.publish()
        except OSError as exc:
            raise _cannot_write(primary, exc) from None
    except BaseException:
        group.discard()
        _remove_empty(created)  # a failed run leaves no empty folders of its own making
        raise
    finally:
        _GROUP.reset(token)
        group.discard()


def _missing_folders(path: Path) -> list[Path]:
    """The folders above ``path`` that do not exist yet, innermost first."""
    missing, folder = [], Path(os.path.abspath(path)).parent
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    return missing


def _remove_empty(folders: Sequence[Path]) -> None:
    for folder in folders:  # innermost first
        with contextlib.suppress(OSError):
            folder.rmdir()  # only when empty


# -- output checks and locks -----------------------------------------------------------------------------


def check_output_files(outputs: Sequence[str | os.PathLike | None], *,
                       inputs: Sequence[str | os.PathLike | None] = (),
                       suffixes: dict[str | os.PathLike, Sequence[str]] | None = None) -> None:
    """Refuse, before any work starts, output files that the run could not write or must not replace.

    Args:
        outputs: the files the run will write (None entries are ignored).
        inputs: the files and directories it reads (a directory stands for every file in it).
        suffixes: output → the endings it may have (``{".mp4"}`` for a video).

    Raises:
        BadInput: an output is a directory, is given twice, is one of the inputs, has an ending its writer
            cannot write, or lies under a file or in a folder that cannot be written.
    """
    read: set[tuple[int, int]] = set()
    for item in inputs:
        if item is None:
            continue
        item = Path(item)
        for p in (item.iterdir() if item.is_dir() else [item]):
            with contextlib.suppress(OSError):
                st = p.stat()
                read.add((st.st_dev, st.st_ino))
    seen: set[str] = set()
    allowed = {_key(Path(k)): [s.lower() for s in v] for k, v in (suffixes or {}).items()}
    for out in outputs:
        if out is None:
            continue
        out = Path(out)
        if _key(out) in seen:
            raise BadInput(out, "is given as two of the outputs")
        seen.add(_key(out))
        if out.is_dir():
            raise BadInput(out, "is a directory; give a file name")
        if out.exists():
            st = out.stat()
            if (st.st_dev, st.st_ino) in read:
                raise BadInput(out, "is one of this command's inputs; refusing to replace it")
        ends = allowed.get(_key(out))
        if ends is not None and out.suffix.lower() not in ends:
            raise BadInput(out, f"must end in {' or '.join(ends)} (the only format written), got"
                                f" {out.suffix or 'no ending'!r}")
        _check_writable_folder(out)


def _check_writable_folder(out: Path) -> None:
    """The nearest existing folder of ``out`` is a folder we may write in."""
    folder = out.parent
    while not folder.exists():
        if folder.is_symlink():
            raise BadInput(out, f"cannot write there: {folder} is a broken link")
        folder = folder.parent
    if not folder.is_dir():
        raise BadInput(out, f"cannot write there: {folder} is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise BadInput(out, f"cannot write there: {folder} is not writable")


@contextlib.contextmanager
def _locked(path: Path, *, wait: bool = False, what: str = "") -> Iterator[None]:
    """Hold an exclusive lock (flock) on ``path`` for the block; the kernel drops it when the process dies,
    so a killed run never leaves a lock that blocks the next one."""
    import fcntl

    while True:
        try:
            fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise _cannot_write(path.parent, exc) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
            os.close(fd)
            raise BadInput(path.parent, f"is being written by another pushtrack process (pid {holder or '?'})"
                                        f"{what}; wait for it to finish or choose another directory") from None
        # the file we locked must still be the one at ``path`` (a finishing holder unlinks it)
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)


LOCK_NAME = ".pushtrack.lock"


@contextlib.contextmanager
def output_directory(out: str | os.PathLike, *, ours: Callable[[Path], bool] | None = None,
                     what: str = "pushtrack output") -> Iterator[Path]:
    """Check, create and lock a command's output directory for the block.

    Before any work: ``out`` must not be a file, and a non-empty ``out`` must be ``ours`` (a set of trials,
    a run's directory), so that nothing of someone else's is overwritten. While the block runs, another
    process that asks for the same directory is refused (an flock on ``OUT/.pushtrack.lock``). A block that
    fails leaves no directory behind that it created and left empty.

    Args:
        out: the directory.
        ours: whether a non-empty directory holds what this command writes (None: refuse every non-empty one).
        what: what the command writes there, for the message.

    Raises:
        BadInput: ``out`` is a file, holds something else, cannot be created, or is in use.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInput(out, "exists and is not a directory")
    if out.is_dir() and _visible(out) and not (ours is not None and ours(out)):
        raise BadInput(out, f"holds files that are not a {what}; refusing to write into it (choose an empty"
                            " or new directory)")
    created = [out, *_missing_folders(out)] if not out.exists() else []
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(out, f"cannot write there: {exc.strerror or exc}") from None
    try:
        with _locked(out / LOCK_NAME):
            clean_stale_temporaries(out)
            yield out
    except BaseException:
        _remove_empty(created)
        raise


def _visible(folder: Path) -> list[str]:
    return [name for name in os.listdir(folder) if not name.startswith(".")]


def directory_hash(path: str | os.PathLike) -> str:
    """SHA-256 over a directory's visible files, names and contents (a trial's identity: what a resumed run
    checks has not changed)."""
    digest = hashlib.sha256()
    for file in sorted(Path(path).iterdir()):
        if file.name.startswith(".") or not file.is_file():
            continue
        digest.update(file.name.encode() + b"\0")
        with file.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        digest.update(b"\0")
    return digest.hexdigest()


# -- readers -------------------------------------------------------------------------------------------


def read_json(path: str | os.PathLike, *, missing: str = "no such file") -> Any:
    """The value a JSON file holds.

    Args:
        path: the file.
        missing: the message when it does not exist.

    Raises:
        BadInput: the file is missing, unreadable, or not JSON.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise BadInput(path, missing) from None
    except UnicodeDecodeError:
        raise BadInput(path, "not valid JSON: not UTF-8 text") from None
    except OSError as exc:  # a directory, no permission, an I/O error: the file is not read, let alone parsed
        raise BadInput(path, f"cannot read: {exc.strerror or exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadInput(path, f"not valid JSON: {exc}") from None
    except RecursionError:
        raise BadInput(path, "not valid JSON for pushtrack: nested too deeply") from None


def read_npz(path: str | os.PathLike, *, what: str = "file") -> dict[str, np.ndarray]:
    """The arrays of an .npz archive, loaded without pickles (an object array is refused, never unpickled).

    Args:
        path: the file.
        what: what the file is, for the message when it does not exist ("model file", "particle log", ...).

    Returns:
        array name → array, all read into memory.

    Raises:
        BadInput: the file is missing, is not an .npz archive (a single .npy array is not one either), or
            holds pickled data.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInput(path, f"no such {what}")
    try:
        with path.open("rb") as f:
            magic = f.read(6)
    except OSError as exc:
        raise BadInput(path, f"cannot read: {exc.strerror or exc}") from None
    # np.load takes anything it does not recognise for a pickle: name what the file is instead
    if magic == b"\x93NUMPY":
        raise BadInput(path, "not a readable .npz without pickles: a single .npy array, not an .npz archive")
    if not magic.startswith(b"PK\x03\x04"):
        raise BadInput(path, f"not a readable .npz: not a zip archive ({'empty' if not magic else 'other data'})")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise BadInput(path, "not a readable .npz without pickles: a single .npy array, not an .npz archive")
        with data:
            return {key: data[key] for key in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise BadInput(path, f"not a readable .npz without pickles: {exc}") from None


def read_yaml_mapping(path: str | os.PathLike, *, what: str, empty_ok: bool = False) -> dict[str, Any]:
    """The mapping a YAML file holds.

    Args:
        path: the file.
        what: what the file is, for the messages ("world profile", "physics configuration", ...).
        empty_ok: an empty file is an empty mapping (otherwise it is bad input).

    Raises:
        BadInput: the file is missing, is not YAML, or does not hold a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInput(path, f"no such {what}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise BadInput(path, f"malformed YAML: {str(exc).splitlines()[0]}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(path, f"cannot read: {exc}") from None
    if raw is None and empty_ok:
        return {}
    if not isinstance(raw, dict):
        raise BadInput(path, f"a {what} must be a mapping")
    return raw


def dataclass_from_mapping(cls: type, raw: Any, where: str | os.PathLike, *, prefix: str = "",
                           exclude: frozenset[str] = frozenset(), positive: frozenset[str] = frozenset()) -> Any:
    """A configuration dataclass from a mapping, each value checked against its field's default.

    A string default takes strings, a bool true/false, an int an integer (at least 1, or at least 0 when the
    default is 0), anything else a finite non-negative number (stored as float; positive for the fields in
    ``positive``). Fields missing from the mapping keep their defaults.

    Args:
        cls: the dataclass.
        raw: the mapping (None: all defaults).
        where: the file, for the messages.
        prefix: the section's name and a dot, for the messages (``"de."``).
        exclude: fields the file may not set.
        positive: number fields that must be greater than 0.

    Raises:
        BadInput: not a mapping, an unknown key, or a value of the wrong kind.
    """
    if raw is None:
        return cls()
    if not isinstance(raw, dict):
        raise BadInput(where, f"{prefix} must be a mapping")
    known = {f.name: f for f in fields(cls) if f.name not in exclude}
    values = {}
    for key, value in raw.items():
        if key not in known:
            raise BadInput(where, f"unknown key {prefix}{key}")
        default = known[key].default
        if isinstance(default, str):
            if not isinstance(value, str):
                raise BadInput(where, f"{prefix}{key} must be a string, got {value!r}")
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise BadInput(where, f"{prefix}{key} must be true or false, got {value!r}")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if default == 0 else 1):
                kind = "a non-negative" if default == 0 else "a positive"  # a count that may be off, or not
                raise BadInput(where, f"{prefix}{key} must be {kind} integer, got {value!r}")
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                kind = "a positive" if key in positive else "a non-negative"
                raise BadInput(where, f"{prefix}{key} must be {kind} number, got {value!r}")
            if value == 0 and key in positive:
                raise BadInput(where, f"{prefix}{key} must be a positive number, got {value!r}")
            value = float(value)
        values[key] = value
    return cls(**values)
