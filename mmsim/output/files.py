"""Writing output files whole or not at all: a temporary file beside the target, renamed into place.

The temporary file is created with mode 0666 and the kernel applies the user's umask (and a folder's
default ACL), so the result has the permissions any new file gets; mkstemp would make it 0600. A symlink is
followed: its target is the file written (the link stays a link). A target that exists and is not a regular
file (/dev/null, a named pipe, a terminal) is written through, never replaced.
"""

from __future__ import annotations

import json
import os
import secrets
import stat
from collections.abc import Callable
from typing import IO


def output_target(path: str | os.PathLike) -> tuple[str, bool]:
    """(the file an output to `path` writes: a symlink's target, followed; True when that exists and is not a
    regular file, so it is written through rather than replaced)."""
    path = os.fspath(path)
    try:
        through = not stat.S_ISREG(os.stat(path).st_mode)  # (os.stat follows the links itself)
    except OSError:
        through = False
    if through:  # kept as given: /dev/stdout on a pipe resolves to /proc/self/fd/pipe:[N], which cannot be opened
        return path, True
    return os.path.realpath(path), False


def _create_beside(path: str) -> tuple[int, str]:
    """A new file `.tmp-XXXXXXXX<suffix>` in path's folder, open for writing: (fd, its path)."""
    folder = os.path.dirname(os.path.abspath(path))
    suffix = os.path.splitext(path)[1]
    while True:
        tmp = os.path.join(folder, f".tmp-{secrets.token_hex(4)}{suffix}")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666), tmp
        except FileExistsError:
            continue


class PendingFile:
    """A temporary file beside `path` (same extension), for an output written over a long time (a video):
    commit() renames it to `path` (created 0666, so the umask decides its permissions), discard() removes it.
    A path that is not a regular file (/dev/null) is written through: `tmp` is the path itself."""

    def __init__(self, path: str | os.PathLike):
        self.path, self.through = output_target(path)
        if self.through:
            self.tmp = self.path
        else:
            fd, self.tmp = _create_beside(self.path)
            os.close(fd)

    def commit(self) -> None:
        if not self.through:
            os.replace(self.tmp, self.path)

    def discard(self) -> None:
        if not self.through and os.path.exists(self.tmp):
            os.unlink(self.tmp)


def write_atomic(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> None:
    """Call write(file) on a temporary file in path's folder, then rename it to path (a path that is not a
    regular file is written through). OSError (a full disk ...) leaves the target as it was."""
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
