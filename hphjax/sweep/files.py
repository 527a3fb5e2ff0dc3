"""Files of the sweep's store: complete temporaries under exclusive names, atomic publishing.

A temporary is created with ``O_CREAT | O_EXCL`` beside its target and named after this
host and process (`temporary_owner` reads them back: the leftovers of a killed writer are
found by `hphjax.sweep.claims.remove_leftovers`); `create_exclusive` publishes a complete
file only where the name is free. Also the names of a sweep chunk's marker and claim.
"""

from __future__ import annotations

import hashlib
import os
import socket
import tempfile
from pathlib import Path

import numpy as np

HOST_TAG = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:8]
"""This host in the names of temporaries and claims (a hash of the host name, 8 hex digits)."""


def _umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m


def _write_tmp(path: Path, data: bytes | None = None, arrays: dict | None = None) -> Path:
    """A complete new file beside ``path`` under a fresh, exclusively created name
    (``tempfile.mkstemp``: O_CREAT | O_EXCL, so a planted link is never followed)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.{HOST_TAG}-{os.getpid()}.",
                               suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # as an ordinary file, not mkstemp's 0600
        with os.fdopen(fd, "wb") as f:
            if arrays is not None:
                np.savez(f, **arrays)
            else:
                f.write(data or b"")
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return Path(tmp)


def atomic_write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` to a complete temporary beside ``path``, renamed into place (readers
    see the old file or the new one, never a part)."""
    os.replace(_write_tmp(Path(path), arrays=arrays), path)


def atomic_write_text(path: Path, text: str) -> None:
    """``text`` (UTF-8) to a complete temporary beside ``path``, renamed into place."""
    os.replace(_write_tmp(Path(path), data=text.encode()), path)


def create_exclusive(path: Path, data: bytes) -> bool:
    """Publish a complete file at ``path`` unless the name exists (then False)."""
    path = Path(path)
    tmp = _write_tmp(path, data=data)
    try:
        os.link(tmp, path)  # atomic; fails when the name exists (a link included)
        return True
    except FileExistsError:
        return False
    except OSError:  # no hard links on this file system: O_EXCL, written in place
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666)
        except FileExistsError:
            return False
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        return True
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def temporary_owner(name: str) -> tuple[str, int] | None:
    """(host tag, pid) of the writer of a temporary file named ``name`` by this module
    (None: not such a temporary)."""
    parts = name.split(".")
    if len(parts) < 4 or parts[-1] != "tmp" or "-" not in parts[-3]:
        return None
    tag, _, pid = parts[-3].rpartition("-")
    return (tag, int(pid)) if pid.isdigit() else None


def chunk_path(out: Path, k: int) -> Path:
    """Sweep chunk ``k``'s done marker (its presence: the chunk's data are complete)."""
    return Path(out) / "chunks" / f"chunk_{k:05d}.done"


def claim_path(out: Path, k: int) -> Path:
    return Path(out) / "chunks" / f"chunk_{k:05d}.claim"


def chunk_name(k: int) -> str:
    """Sweep chunk ``k`` as named in messages and files: ``chunk_NNNNN``."""
    return f"chunk_{k:05d}"

