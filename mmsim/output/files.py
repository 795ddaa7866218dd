"""Writing output files whole or not at all: a temporary file beside the target, renamed into place.

The file gets the permissions the user's umask gives any new file (mkstemp alone would make it 0600).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from typing import IO


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class PendingFile:
    """A temporary file beside `path` (same extension), for an output written over a long time (a video):
    commit() renames it to `path` with the umask's permissions, discard() removes it."""

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(self.path))
        fd, self.tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(self.path)[1], dir=folder)
        os.close(fd)

    def commit(self) -> None:
        os.chmod(self.tmp, 0o666 & ~_umask())
        os.replace(self.tmp, self.path)

    def discard(self) -> None:
        if os.path.exists(self.tmp):
            os.unlink(self.tmp)


def write_atomic(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> None:
    """Call write(file) on a temporary file in path's folder, then rename it to path."""
    pending = PendingFile(path)
    try:
        with open(pending.tmp, "wb") as f:
            write(f)
        pending.commit()
    except BaseException:
        pending.discard()
        raise


def write_json_atomic(path: str | os.PathLike, payload: dict) -> None:
    """Strict JSON (a NaN or an infinity is an error: the summary writes null for a missing value)."""
    text = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    write_atomic(path, lambda f: f.write(text.encode()))
