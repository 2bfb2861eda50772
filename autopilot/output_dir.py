"""An output directory named on a command line or in a config, checked before any work is done.

One place for the checks that the service's log directory, the demo's and calibrate's --out and the log
tools' plot and export directories each had a copy of: mkdir's own EEXIST says only 'File exists', and a
directory found unusable after minutes of Monte Carlo or a whole flight throws that work away.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def prepare_output_dir(path: Path, label: str, purpose: str, error: Callable[[str], Exception]) -> bool:
    """Make `path` a directory this user can write into, creating it and its parents if missing.

    Raises `error(sentence)` with one sentence starting with `label` (the option or setting that named the
    path) when `path` is a file, cannot be created, or is not writable; `purpose` says what is written there.
    Returns whether the directory was created here (a caller that then fails may remove it again).
    """
    if path.exists() and not path.is_dir():
        raise error(f"{label}: exists and is not a directory ({purpose})")
    created = not path.exists()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise error(f"{label}: cannot create the directory ({exc.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise error(f"{label}: the directory is not writable by this user ({purpose})")
    return created
