"""Reading a JSON file, with one-line errors that name the file."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from predictors.errors import BadInput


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
