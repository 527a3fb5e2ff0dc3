"""README.md's and the docs site's numbers against a fresh run of the commands they name, and
the Quickstart's times.

    python experiments/readme_check.py                 # every number check (CPU: minutes)
    python experiments/readme_check.py --quick         # the fast checks only (CI runs these)
    python experiments/readme_check.py --quickstart    # time every Quickstart command
    python experiments/readme_check.py --smoke         # = --quick

A number check is (command, JSON key, README text with the value in it, format): the command
runs with ``--json``, the value at the key is formatted as README shows it, and the README
must contain the text with that value. A check fails when README's value and the fresh one
disagree at the precision README prints, so README cannot drift from the tool silently. "README"
here is README.md and every page of the docs site (docs/**/*.md), read as one text.

``--quickstart`` runs each line of the Quickstart block (docs/getting-started.md) as written
(in a scratch folder; ``runs/...`` outputs land there), records its wall time and exit code in
``OUT/quickstart_times_<machine>.json`` and compares it with the time the comment on that line
states (``# ... (N s)`` or ``(N min)``), if any.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
QUICKSTART = ROOT / "docs" / "getting-started.md"  # the page with the "## Quickstart" block
NOGROUND = "--preset gamera --set ground.enabled=false"


@dataclass(frozen=True)
class Check:
    """One README number: ``text`` contains ``{}`` where ``fmt`` of the fresh value goes."""

    name: str
    command: str  # hphjax subcommand line, without --json / --out
    key: str  # dotted path into the command's JSON (list indices as numbers)
    text: str
    fmt: str
    quick: bool = False
    scale: float = 1.0  # README's unit / JSON's unit


CHECKS = [
    Check("trim height", f"trim {NOGROUND}", "height_m",
          "hover equilibrium: {} m", "{:.3f}", quick=True),
    Check("trim power", f"trim {NOGROUND}", "power_W", "`hphjax trim`: 60.204 N m, {} W",
          "{:.2f}", quick=True),
    Check("trim torque", f"trim {NOGROUND}", "rotors.0.drive_torque",
          "`hphjax trim`: {} N m", "{:.3f}", quick=True),
    Check("simulate peak torque", f"simulate {NOGROUND}", "peak_torque_Nm",
          "peak drive torque | {} N m", "{:.0f}"),
    Check("simulate torque settle", f"simulate {NOGROUND}", "torque_settle_time_s",
          "torque within 2 % of steady from {} s", "{:.2f}"),
    Check("stability exact radius", f"stability {NOGROUND} --order 3", "floquet.spectral_radius",
          "stable, max multiplier {} per 1.5 s", "{:.3f}"),
    Check("stability identified radius", f"stability {NOGROUND} --order 3",
          "identified.spectral_radius",  # ill-conditioned (README): two decimals
          "max abs(z) {} per 0.05 s", "{:.2f}"),
]


def doc_text() -> str:
    """README.md and every docs page, one text (what the number checks search)."""
    pages = sorted((ROOT / "docs").rglob("*.md"))
    return "\n".join(p.read_text() for p in [README, *pages])


def _get(obj, key: str):
    for part in key.split("."):
        obj = obj[int(part)] if isinstance(obj, list) else obj[part]
    return obj


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _hphjax(line: str, out: Path, timeout: float) -> tuple[int, str, str, float]:
    """Run ``hphjax LINE`` (a shell-free argv), return (rc, stdout, stderr, wall s)."""
    argv = [sys.executable, "-m", "hphjax.cli", *shlex.split(line)]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=out)
        rc, so, se = r.returncode, r.stdout, r.stderr
    except subprocess.TimeoutExpired as e:
        rc, so, se = 124, e.stdout or "", (e.stderr or "") if isinstance(e.stderr, str) else ""
    return rc, so, se, time.perf_counter() - t0


def run_checks(quick: bool, timeout: float, scratch: Path, readme: str | None = None,
               cache: dict[str, dict] | None = None) -> list[dict]:
    """Run every (or every quick) check; one row per check with README's and the fresh text
    (``readme``: the text to check, default `doc_text`; ``cache``: command -> JSON of
    commands already run, filled in here)."""
    readme = doc_text() if readme is None else readme
    cache = {} if cache is None else cache
    rows = []
    for c in CHECKS:
        if quick and not c.quick:
            continue
        if c.command not in cache:
            out = scratch / f"run{len(cache)}"
            out.mkdir(parents=True, exist_ok=True)
            rc, so, se, wall = _hphjax(f"{c.command} --json --out {out / 'o'}", out, timeout)
            if rc != 0:
                raise SystemExit(f"readme_check: `hphjax {c.command}` exited {rc}: "
                                 f"{se.strip().splitlines()[-1] if se.strip() else ''}")
            cache[c.command] = json.loads(so)
            print(f"  ran hphjax {c.command}  ({wall:.0f} s)", file=sys.stderr)
        fresh = c.fmt.format(float(_get(cache[c.command], c.key)) * c.scale)
        want = c.text.format(fresh)
        pattern = re.escape(c.text).replace(r"\{\}", r"(-?[0-9.eE+-]+)")
        m = re.search(pattern, readme)
        rows.append(dict(name=c.name, command=f"hphjax {c.command} --json", key=c.key,
                         fresh=fresh, readme=m.group(1) if m else None,
                         ok=want in readme))
    return rows


def _quickstart_lines() -> list[str]:
    """The Quickstart block's commands (continuation lines joined), comments kept apart."""
    section = QUICKSTART.read_text().split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    block = re.findall(r"```bash\n(.*?)```", section, flags=re.S)[0]
    lines, cur = [], ""
    for raw in block.splitlines():
        cur += raw.rstrip("\\").rstrip() + " " if raw.rstrip().endswith("\\") else raw
        if not raw.rstrip().endswith("\\"):
            if cur.strip() and not cur.strip().startswith("#"):
                lines.append(cur.strip())
            cur = ""
    return lines


def _stated_seconds(comment: str) -> float | None:
    m = re.search(r"\(([0-9.]+)\s*(s|min)\b[^)]*\)", comment)
    if not m:
        return None
    return float(m.group(1)) * (60.0 if m.group(2) == "min" else 1.0)


def run_quickstart(timeout: float, scratch: Path) -> list[dict]:
    rows = []
    for line in _quickstart_lines():
        cmd, _, comment = line.partition("#")
        cmd = cmd.strip()
        if not cmd.startswith("hphjax "):
            continue
        print(f"  {cmd}", file=sys.stderr, flush=True)
        cpu0 = _cpu_children()
        rc, _, se, wall = _hphjax(cmd[len("hphjax "):], scratch, timeout)
        # CPU time (user + system, all threads) does not grow with other jobs' load as wall
        # time does; on an idle 2-core machine the wall time lies between cpu_s / 2 and cpu_s
        cpu = _cpu_children() - cpu0
        stated = _stated_seconds(comment)
        rows.append(dict(command=cmd, rc=rc, wall_s=round(wall, 1), cpu_s=round(cpu, 1),
                         load_avg=round(os.getloadavg()[0], 2), stated_s=stated,
                         within=None if stated is None else wall <= stated,
                         error=se.strip().splitlines()[-1] if rc and se.strip() else ""))
        print(f"    rc {rc}, {wall:.1f} s wall, {cpu:.1f} s CPU"
              + ("" if stated is None else f" (README: {stated:g} s)"), file=sys.stderr, flush=True)
    return rows


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="only the fast checks (CI)")
    p.add_argument("--smoke", action="store_true", help="= --quick")
    p.add_argument("--quickstart", action="store_true",
                   help="time every Quickstart command instead of checking numbers")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds per command")
    p.add_argument("--out", default="experiments/results", help="where the JSON goes")
    return p.parse_args(argv)


def main(argv=None) -> int:
    a = parse(argv)
    scratch = Path(tempfile.mkdtemp(prefix="readme_check_"))
    try:
        if a.quickstart:
            rows = run_quickstart(a.timeout, scratch)
            machine = os.environ.get("HPHJAX_MACHINE", f"cpu{os.cpu_count()}")
            out = Path(a.out) / f"quickstart_times_{machine}.json"
            from hphjax.io.results import write_json

            write_json(out, dict(machine=machine, rows=rows))
            print(f"wrote {out}")
            for r in rows:
                print(f"{r['wall_s']:8.1f} s wall {r['cpu_s']:8.1f} s CPU  rc {r['rc']}  "
                      f"{r['command']}")
            return 0 if all(r["rc"] == 0 for r in rows) else 1
        rows = run_checks(a.quick or a.smoke, a.timeout, scratch)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    bad = [r for r in rows if not r["ok"]]
    for r in rows:
        print(f"{'ok ' if r['ok'] else 'BAD'}  {r['name']}: README {r['readme']}, "
              f"fresh {r['fresh']}  ({r['command']} -> {r['key']})")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
