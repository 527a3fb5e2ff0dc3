"""Chunk claims of the sweep's store: one process computes a chunk at a time.

A run computes a chunk only after creating its claim file (pid, host, process start time,
token) exclusively; claims of processes of this host that no longer run are taken over,
and so are those of processes on another host (which cannot be checked) once
`CLAIM_TIMEOUT_S` old, or at once with `claim_policy` ``force``. Each take-over is a
logged line. Also the removal of temporaries left by killed processes of this host.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import secrets
import socket
import time
from pathlib import Path
from typing import Literal

from hphjax.io.results import CLAIM_TIMEOUT_S
from hphjax.sweep.files import HOST_TAG, claim_path, create_exclusive, temporary_owner

log = logging.getLogger(__name__)

_HELD: set[str] = set()  # tokens of the claims this process holds


def _proc_stat(pid: int) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            text = f.read()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()  # fields from the state on




def remove_leftovers(out: Path) -> None:
    """Delete temporary files of dead processes of this host (killed mid-write), and
    zarr's temporary metadata files (``*.partial``) older than a minute (a write takes
    milliseconds; those of chunk data go when the chunk is written again)."""
    for folder in (Path(out), Path(out) / "chunks"):
        for t in folder.glob("*.tmp"):
            who = temporary_owner(t.name)
            if who is not None and who[0] == HOST_TAG and not _alive(who[1], None):
                try:
                    t.unlink()
                except OSError:
                    pass
    for t in [*Path(out).glob("*.partial"), *Path(out).glob("*/*.partial")]:
        try:
            if time.time() - t.lstat().st_mtime > 60.0:
                t.unlink()
        except OSError:
            pass


def _alive(pid: int, start: str | None) -> bool:
    """Whether process ``pid`` of this host still runs (and is the one that started at
    ``start``, when known: pids are reused)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    except OSError:
        return True
    st = _proc_stat(pid)
    if st is not None:
        if st[0] in ("Z", "X"):  # killed, not yet reaped
            return False
        if start is not None and len(st) > 19 and st[19] != start:
            return False
    return True


def _read_claim(path: Path) -> dict | Literal["missing"] | None:
    """The claim's content (dict), None when it is unreadable, or "missing"."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except FileNotFoundError:
        return "missing"
    except OSError:  # a planted link (ELOOP), ...
        return None
    try:
        with os.fdopen(fd, "rb") as f:
            d = json.loads(f.read(4096))
        return d if isinstance(d, dict) else None
    except (OSError, ValueError):
        return None


_FORCE_CLAIMS = False  # `claim_policy`: take such claims over at once


def claim_policy(force: bool = False) -> None:
    """How this process treats claims it cannot check: with ``force`` they are taken over at
    once (``hphjax sweep --resume --force-claims``), else after `CLAIM_TIMEOUT_S`."""
    global _FORCE_CLAIMS
    _FORCE_CLAIMS = bool(force)


def _age_text(s: float) -> str:
    s = max(0, int(s))
    return (f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else
            f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


def _claim_age(held: dict, path: Path) -> float:
    """s since the claim was made: the younger of its own ``time`` and the file's mtime
    (another host's clock may run ahead or behind)."""
    now = time.time()
    ages = []
    t = held.get("time")
    if isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t):
        ages.append(now - t)
    try:
        ages.append(now - os.lstat(path).st_mtime)
    except OSError:
        pass
    return max(0.0, min(ages)) if ages else 0.0


def _claim_stale(held: dict | Literal["missing"] | None, path: Path) -> tuple[bool, str, str]:
    """(stale, who, why): whether the claim may be taken over, who holds it, and why
    (for the line that says it is taken over)."""
    if path.is_symlink():  # never one of ours: planted
        return True, "a symbolic link", "planted"
    if not isinstance(held, dict):
        try:
            age = time.time() - os.lstat(path).st_mtime
        except OSError:
            return True, "an unreadable claim", "unreadable"
        return age > 30.0, "an unreadable claim", "unreadable"
    pid, host = held.get("pid"), held.get("host")
    who = f"process {pid}" + ("" if host == socket.gethostname() else f" on {host}")
    if not isinstance(pid, int):
        return True, who, "no process id"
    if host != socket.gethostname():  # cannot be checked from here
        age = _claim_age(held, path)
        why = f"claimed {_age_text(age)} ago, cannot be checked from this host"
        if _FORCE_CLAIMS or age > CLAIM_TIMEOUT_S:
            return True, who, why + (", --force-claims" if age <= CLAIM_TIMEOUT_S else "")
        return False, (f"{who}, claimed {_age_text(age)} ago; taken over once "
                       f"{_age_text(CLAIM_TIMEOUT_S)} old, or now with --resume "
                       "--force-claims"), why
    if pid == os.getpid():
        return held.get("token") not in _HELD, who, "no longer running"
    return not _alive(pid, held.get("start")), who, "no longer running"


@dataclasses.dataclass(frozen=True)
class Claim:
    path: Path
    token: str


def try_claim(out: Path, k: int) -> tuple[Claim | None, str]:
    """Claim chunk ``k`` for this process: (the claim, "") or (None, who holds it).

    A claim left by a process that no longer runs is taken over (a line says so).
    """
    path = claim_path(out, k)
    me = _proc_stat(os.getpid())
    for _ in range(4):
        token = secrets.token_hex(8)
        info = {"pid": os.getpid(), "host": socket.gethostname(), "token": token,
                "start": me[19] if me is not None and len(me) > 19 else None,
                "time": time.time()}
        if create_exclusive(path, json.dumps(info).encode()):
            _HELD.add(token)
            return Claim(path, token), ""
        held = _read_claim(path)
        if held == "missing":
            continue  # released meanwhile
        stale, who, why = _claim_stale(held, path)
        if not stale:
            return None, who
        if _read_claim(path) == held:  # still the stale one: remove it, then claim anew
            try:
                path.unlink()
            except OSError:
                pass
            log.info("chunk %d: the claim of %s (%s) is taken over", k, who, why)
    return None, "another process"


def release(claim: Claim) -> None:
    """Remove the claim file if it is still this claim."""
    _HELD.discard(claim.token)
    held = _read_claim(claim.path)
    if isinstance(held, dict) and held.get("token") == claim.token:
        try:
            claim.path.unlink()
        except OSError:
            pass


def remove_stale_claims(out: Path) -> None:
    """Delete claim files of processes of this host that no longer run, and of processes
    elsewhere that cannot be checked once `CLAIM_TIMEOUT_S` old (or forced: `claim_policy`),
    a line with the claim's age for those."""
    for c in (Path(out) / "chunks").glob("chunk_*.claim"):
        held = _read_claim(c)
        if held == "missing":
            continue
        stale, who, why = _claim_stale(held, c)
        if stale and _read_claim(c) == held:
            try:
                c.unlink()
            except OSError:
                continue
            if "cannot be checked" in why:
                log.info("%s: the claim of %s (%s) is taken over", c.name, who, why)
