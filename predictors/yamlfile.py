"""Reading a YAML configuration file that must hold a mapping, and its values into a dataclass, with one-line
errors that name the file."""

from __future__ import annotations

import math
import os
from dataclasses import fields
from pathlib import Path
from typing import Any

import yaml

from predictors.errors import BadInput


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
                           exclude: frozenset[str] = frozenset()) -> Any:
    """A configuration dataclass from a mapping, each value checked against its field's default.

    A string default takes strings, a bool true/false, an int an integer (at least 1, or at least 0 when the
    default is 0), anything else a finite non-negative number (stored as float). Fields missing from the
    mapping keep their defaults.

    Args:
        cls: the dataclass.
        raw: the mapping (None: all defaults).
        where: the file, for the messages.
        prefix: the section's name and a dot, for the messages (``"de."``).
        exclude: fields the file may not set.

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
                raise BadInput(where, f"{prefix}{key} must be a non-negative number, got {value!r}")
            value = float(value)
        values[key] = value
    return cls(**values)
