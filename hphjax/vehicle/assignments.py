"""``NAME=VALUE`` text from the command line and scripts: ``--set path=value`` (a TOML value at
a dotted path), ``--bounds NAME=LOW:HIGH``, the sweep's ``NAME=LO:HI:N`` axes and field
overrides typed like the field's default. One split (`split_assignment`) under all of them,
so that every such flag refuses a malformed item with the same one-line `ConfigError`
``<flag> '<item>' is invalid: allowed <form>``.
"""

from __future__ import annotations

import tomllib
from typing import Any

from hphjax.vehicle.errors import ConfigError

SET_FORM = "path=value, e.g. sim.duration=20"


def split_assignment(text: str, flag: str, allowed: str) -> tuple[str, str]:
    """``"NAME=VALUE"`` -> (NAME without surrounding blanks, VALUE as written), split at the
    first ``=``. `ConfigError` ``{flag} {text!r} is invalid: allowed {allowed}`` without an
    ``=`` or with an empty NAME."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise ConfigError(f"{flag} {text!r} is invalid: allowed {allowed}")
    return name.strip(), value


def parse_override(text: str) -> tuple[list[str | int], Any]:
    """``"rotors.0.pitch_deg=5.25"`` -> (["rotors", 0, "pitch_deg"], 5.25): the dotted path
    (digit parts as int indices) and the value in TOML syntax (a bare word: that string)."""
    key, raw = split_assignment(text, "--set", SET_FORM)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # bare string
    except RecursionError:
        raise ConfigError(f"--set {key}: value nested too deeply") from None
    parts: list[str | int] = [int(p) if p.isdigit() else p for p in key.split(".")]
    return parts, value


def parse_range(text: str, flag: str, example: str) -> tuple[str, tuple[float, float]]:
    """``"NAME=LOW:HIGH"`` -> (NAME, (LOW, HIGH)) as floats (order not checked). `ConfigError`
    ``{flag} {text!r} is invalid: allowed NAME=LOW:HIGH, e.g. {example}`` otherwise."""
    allowed = f"NAME=LOW:HIGH, e.g. {example}"
    name, rng = split_assignment(text, flag, allowed)
    lo, sep, hi = rng.partition(":")
    try:
        if not sep:
            raise ValueError
        return name, (float(lo), float(hi))
    except ValueError:
        raise ConfigError(f"{flag} {text!r} is invalid: allowed {allowed}") from None


def parse_like(name: str, text: str, like: Any) -> Any:
    """Value text ``text`` of field ``name`` as the type of its default ``like``: bool
    (true | false | 1 | 0, any case), tuple (comma-separated strings, blanks dropped), str,
    float, else int (also for a default of None). `ConfigError` ``{name}={text!r} is invalid:
    allowed a(n) <type>`` when it does not convert."""
    kind = "int" if like is None else type(like).__name__
    try:
        if isinstance(like, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.lower() in ("true", "1")
        if isinstance(like, tuple):
            return tuple(v.strip() for v in text.split(",") if v.strip())
        if isinstance(like, str):
            return text
        if isinstance(like, float):
            return float(text)
        return int(text)
    except ValueError:
        article = "an" if kind[0] in "aeiou" else "a"
        raise ConfigError(f"{name}={text!r} is invalid: allowed {article} {kind}") from None
