"""Files in and out: atomic writes, JSON, YAML and .npz readers with one-line errors, the shipped configuration.

Atomic writes: a crash never leaves a half-written file that looks whole. Readers raise
:class:`~predictors.errors.BadInput` naming the file. The shipped configuration (the repository's
``configs/``) is installed as the package ``pushtrack_configs`` and found through importlib.resources.
"""

from __future__ import annotations

import contextlib
import importlib.resources
import io
import json
import math
import os
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: Path, mode: int) -> None:
    """mkstemp/mkdtemp create private files; give the result the permissions a plain open() would."""
    os.chmod(path, mode & ~_umask())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it into place only if the block succeeds.

    Args:
        path: the final file.
        suffix: the temporary file's ending (a video writer picks its container by it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        _publish_mode(tmp_path, 0o666)
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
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
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        yield tmp
        _publish_mode(tmp, 0o777)
        if path.exists():
            old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".old"))
            os.rmdir(old)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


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
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise BadInput(path, missing) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInput(path, f"not valid JSON: {exc}") from None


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
