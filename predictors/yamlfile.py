"""Reading a YAML configuration file that must hold a mapping, with one-line errors that name the file."""

from __future__ import annotations

import os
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
