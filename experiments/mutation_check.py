"""Mutation check: the default test tier catches seeded bugs.

Each mutation is one exact source-text replacement (``old`` -> ``new``) in one file of
``hphjax/``: a flipped sign, a wrong factor, an off-by-one, a swapped order, the kind of slip
a developer makes. One mutation at a time, the script

1. copies the repository's tracked files, as they are in the working tree (uncommitted
   edits included), into a fresh scratch folder,
2. applies the replacement there (``old`` must occur exactly once, so that a refactor that
   moves the code makes this script fail loudly instead of silently testing nothing),
3. checks that ``import hphjax`` resolves to the scratch copy (``PYTHONPATH`` = the copy,
   also for the CLI subprocesses the tests start), and
4. runs the default tier against it, single-process and stopping at the first failure::

       python -m pytest -x -q -n 0 -p no:cacheprovider -m "not regression" -rfE \\
           <the mutation's relevant test files> <every other tests/test_*.py>

   with the working directory in the scratch copy, ``JAX_PLATFORMS=cpu`` and one JAX
   compilation cache shared by every mutation (``--cache``).

A mutation is caught when a test fails (or errors) during the run; the first failing test's
node id and the run's wall time are recorded. A collection error (the mutated code does not
even import), a timeout or a clean pass count as not caught. ``tests/test_mutation_check.py``
is left out of the runs: it checks this script's table against the unmutated source, so it
fails on every mutated copy by construction and would prove nothing.

Usage (from the repository root)::

    python experiments/mutation_check.py --list           # the mutations
    python experiments/mutation_check.py --check          # every replacement applies; no tests
    python experiments/mutation_check.py                  # every mutation (long: the tier each)
    python experiments/mutation_check.py --only config_rpm_bound,prandtl_tip_loss
    python experiments/mutation_check.py --baseline       # first the unmutated copy must pass
    python experiments/mutation_check.py --smoke          # --check, then the cheapest mutation

Results: ``--out`` (default ``experiments/results/mutation``) receives ``mutation_check.json``
(one record per mutation: name, file, caught, first_failure, seconds, outcome), the table
``mutation_check.md`` and each run's pytest output under ``logs/``. The exit code is 1 when a
mutation was not caught (or the baseline failed), 2 when a replacement does not apply.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "experiments" / "results" / "mutation"
DEFAULT_CACHE = Path(tempfile.gettempdir()) / "hphjax_mutation_cache"
DEFAULT_TIMEOUT_S = 900.0
# checks this script's own table against the unmutated source: fails on any mutated copy
EXCLUDED_TESTS = ("tests/test_mutation_check.py",)
SMOKE_MUTATION = "grid_axis_order"  # caught by a numpy-only test in seconds
PYTEST_ARGS = ("-x", "-q", "-n", "0", "-p", "no:cacheprovider", "-m", "not regression",
               "-rfE")

log = logging.getLogger("mutation_check")


@dataclasses.dataclass(frozen=True)
class Mutation:
    """One seeded bug: replace ``old`` (exactly once in ``file``) by ``new``."""

    name: str
    file: str  # relative to the repository root
    old: str
    new: str
    what: str  # the bug in a few words
    tests: tuple[str, ...]  # test files most likely to catch it, run first


MUTATIONS: tuple[Mutation, ...] = (
    Mutation(
        "bemt_inflow_root_sign", "hphjax/model/aero/bemt.py",
        "return a / (16.0 * F) * (jnp.sqrt(arg) - 1.0)",
        "return a / (16.0 * F) * (jnp.sqrt(arg) + 1.0)",
        "closed-form inflow (eq. 2.50/2.53): the other root, sqrt(...) + 1",
        ("tests/test_aero.py", "tests/test_inflow.py")),
    Mutation(
        "prandtl_tip_loss", "hphjax/model/aero/bemt.py",
        "f = 0.5 * n_blades * (1.0 - r) / jnp.maximum(jnp.abs(lam), 1e-6)",
        "f = n_blades * (1.0 - r) / jnp.maximum(jnp.abs(lam), 1e-6)",
        "Prandtl tip loss f = Nb (1 - r) / lambda instead of Nb / 2 (1 - r) / lambda",
        ("tests/test_aero.py", "tests/test_inflow.py")),
    Mutation(
        "ground_effect_factor", "hphjax/model/aero/ground.py",
        "return 1.0 / (1.0 + (0.25 / z_over_r) ** 2)",
        "return 1.0 / (1.0 + (0.5 / z_over_r) ** 2)",
        "Atlas kG = 1 / (1 + (R / 2z)^2) instead of (R / 4z)^2",
        ("tests/test_aero.py", "tests/test_ground.py")),
    Mutation(
        "pid_gains_swapped", "hphjax/model/powerplant.py",
        "PIDGains(kp=pp.kp, ki=pp.ki, kd=pp.kd,",
        "PIDGains(kp=pp.kp, ki=pp.kd, kd=pp.ki,",
        "PID speed loop: the integral and derivative gains swapped",
        ("tests/test_mission.py", "tests/test_orbit.py")),
    Mutation(
        "ift_adjoint_sign", "hphjax/analysis/orbit.py",
        "dl = E @ (-_pinv(Rx, opt.rcond) @ Rp)",
        "dl = E @ (_pinv(Rx, opt.rcond) @ Rp)",
        "implicit-function-theorem derivative of the orbit: dx*/dp without its minus sign",
        ("tests/test_gradients.py", "tests/test_orbit.py")),
    Mutation(
        "orbit_newton_step_sign", "hphjax/analysis/orbit.py",
        "dx_m = -_pinv(A, opt.rcond) @",
        "dx_m = _pinv(A, opt.rcond) @",
        "orbit Newton step dx = +(J - I)^+ r: uphill",
        ("tests/test_orbit.py", "tests/test_linearize.py")),
    Mutation(
        "monodromy_chain_order", "hphjax/analysis/orbit.py",
        "M_full = Dy @ J",
        "M_full = J @ Dy",
        "monodromy assembled as J Dy instead of Dy J (chain rule in the wrong order)",
        ("tests/test_linearize.py", "tests/test_orbit.py")),
    Mutation(
        "n4sid_order_off_by_one", "hphjax/analysis/sysid.py",
        "return int(np.argmax(gaps)) + 1",
        "return int(np.argmax(gaps))",
        "N4SID order from the singular-value gap: one state too few (0-based argmax)",
        ("tests/test_sysid.py", "tests/test_identification.py")),
    Mutation(
        "xid_order_off_by_one", "hphjax/analysis/identification.py",
        "order = jnp.argmax(cv <= (1.0 + opts.cv_tol) * best + opts.cv_floor, axis=-1) + 1",
        "order = jnp.argmax(cv <= (1.0 + opts.cv_tol) * best + opts.cv_floor, axis=-1)",
        "designed-excitation identification: held-out order cut one too low (0-based)",
        ("tests/test_identification.py",)),
    Mutation(
        "excitation_pairing", "hphjax/analysis/excitation.py",
        "y = 0.5 * (y[:R] - y[R:])",
        "y = 0.5 * (y[::2] - y[1::2])",
        "paired records taken as interleaved (+u, -u, ...) instead of [all +u; all -u]",
        ("tests/test_excitation.py", "tests/test_identification.py")),
    Mutation(
        "store_hash_check", "hphjax/sweep/store.py",
        "if held != (digest or store_hash(manifest)):",
        "if not held:",
        "resume: a chunk whose done marker holds another sweep's store hash is reused",
        ("tests/test_store.py", "tests/test_sweep.py")),
    Mutation(
        "config_rpm_bound", "hphjax/vehicle/validation.py",
        "ensure(_finite(pp.rpm) and 0 <= pp.rpm <= 2000,",
        "ensure(_finite(pp.rpm) and 0 < pp.rpm <= 2000,",
        "config: powerplant.rpm = 0 (a drop test, rotors at rest) refused",
        ("tests/test_inputs.py", "tests/test_ground.py")),
    Mutation(
        "grid_axis_order", "hphjax/sweep/grid.py",
        'indexing="ij")',
        'indexing="xy")',
        "sweep grid cells in meshgrid 'xy' order instead of C ('ij') storage order",
        ("tests/test_sweep.py", "tests/test_store.py")),
    Mutation(
        "floquet_verdict_threshold", "hphjax/analysis/verdicts.py",
        "(radius > 1.0 + neutral_tol)",
        "(radius > neutral_tol)",
        "Floquet verdict: unstable when rho > tol (a growth-rate threshold) instead of 1 + tol",
        ("tests/test_linearize.py", "tests/test_cli.py", "tests/test_orbit.py")),
    Mutation(
        "neutral_band_sign", "hphjax/analysis/verdicts.py",
        "(radius < 1.0 - neutral_tol)",
        "(radius < 1.0 + neutral_tol)",
        "verdict: |mu| = 1 within the tolerance called stable instead of neutral",
        ("tests/test_linearize.py", "tests/test_orbit.py")),
)


@dataclasses.dataclass
class Outcome:
    """The result of one tier run against one mutated copy."""

    name: str
    file: str
    caught: bool
    first_failure: str | None
    seconds: float
    outcome: str  # caught | survived | collection error | timeout | pytest error
    returncode: int | None


# --------------------------------------------------------------------------- the table


def by_name(names: Sequence[str]) -> list[Mutation]:
    """The mutations named (in table order); unknown names are an error."""
    known = {m.name: m for m in MUTATIONS}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise SystemExit(f"unknown mutation(s) {', '.join(unknown)}: see --list")
    return [m for m in MUTATIONS if m.name in set(names)]


def problems(root: Path, mutations: Sequence[Mutation]) -> list[str]:
    """Why each mutation cannot be applied to the tree at ``root`` (empty: all apply).

    ``old`` must occur exactly once, differ from ``new``, and the mutated file must still
    compile (a mutation that is a SyntaxError proves nothing); relevant test files must exist.
    """
    out = []
    names = [m.name for m in mutations]
    for n in sorted({n for n in names if names.count(n) > 1}):
        out.append(f"{n}: name used twice")
    for m in mutations:
        p = root / m.file
        if not m.file.startswith("hphjax/") or not p.is_file():
            out.append(f"{m.name}: {m.file} is not a file of hphjax/")
            continue
        text = p.read_text()
        k = text.count(m.old)
        if m.old == m.new:
            out.append(f"{m.name}: old and new are the same text")
        elif k != 1:
            out.append(f"{m.name}: the old text occurs {k} times in {m.file}, not once")
        else:
            try:
                compile(text.replace(m.old, m.new), m.file, "exec")
            except SyntaxError as e:
                out.append(f"{m.name}: the mutated {m.file} does not compile ({e.msg})")
        for t in m.tests:
            if not (root / t).is_file():
                out.append(f"{m.name}: relevant test file {t} does not exist")
    return out


# --------------------------------------------------------------------------- scratch copies


def tracked_files(root: Path) -> list[str]:
    """The repository's tracked paths (``git ls-files``) present in the working tree."""
    r = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True, check=True)
    names = [n for n in r.stdout.decode().split("\0") if n]
    return [n for n in names if (root / n).is_file()]


def make_copy(root: Path, dest: Path, files: Sequence[str]) -> None:
    """Copy the working-tree versions of ``files`` from ``root`` into ``dest``."""
    for n in files:
        target = dest / n
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / n, target)


def apply(copy: Path, m: Mutation) -> None:
    """Apply ``m`` to the scratch copy (its ``old`` exactly once, as in `problems`)."""
    p = copy / m.file
    text = p.read_text()
    if text.count(m.old) != 1:
        raise RuntimeError(f"{m.name}: the old text occurs {text.count(m.old)} times in "
                           f"the copy's {m.file}")
    p.write_text(text.replace(m.old, m.new))


def run_env(copy: Path, cache: Path) -> dict[str, str]:
    """The tier's environment: ``import hphjax`` resolves to ``copy``, CPU, shared cache."""
    env = dict(os.environ)
    env.pop("PYTEST_ADDOPTS", None)
    env.update(PYTHONPATH=str(copy), JAX_PLATFORMS="cpu", HPHJAX_JAX_CACHE=str(cache))
    return env


def module_name(file: str) -> str:
    """``hphjax/model/aero/bemt.py`` -> ``hphjax.model.aero.bemt``."""
    parts = list(Path(file).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def verify_import(copy: Path, env: dict[str, str], module: str = "hphjax") -> None:
    """Abort unless ``import hphjax`` (and ``module``) resolve inside ``copy``.

    Run from a neutral directory, so that only ``PYTHONPATH`` can point at the copy: the
    editable install of the main tree must not win in the tests' subprocesses either.
    """
    code = (f"import hphjax, {module} as m; print(hphjax.__file__); print(m.__file__)"
            if module != "hphjax" else "import hphjax; print(hphjax.__file__)")
    r = subprocess.run([sys.executable, "-c", code], cwd=tempfile.gettempdir(), env=env,
                       capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        raise RuntimeError(f"import {module} failed in the scratch copy:\n{r.stderr[-2000:]}")
    base = copy.resolve()
    for line in r.stdout.split():
        if not Path(line).resolve().is_relative_to(base):
            raise RuntimeError(f"import {module} resolves to {line}, not to the scratch copy "
                               f"{copy}: the tests would run the unmutated package")


# --------------------------------------------------------------------------- tier runs


def tier_files(root: Path, first: Sequence[str]) -> list[str]:
    """``first``, then every other ``tests/test_*.py`` (sorted), without `EXCLUDED_TESTS`."""
    every = sorted(p.relative_to(root).as_posix() for p in (root / "tests").glob("test_*.py"))
    head = [t for t in first if t not in EXCLUDED_TESTS]
    return head + [t for t in every if t not in head and t not in EXCLUDED_TESTS]


# FAILED/ERROR <node id>[ - <message>]: a node id may hold spaces only inside its [params]
_SUMMARY = re.compile(r"^(FAILED|ERROR) (?P<id>[^\s\[]+(?:\[.*?\])?)(?: - .*)?$")


def first_failure(output: str) -> tuple[str | None, str | None]:
    """(kind, node id) of the first FAILED / ERROR line of pytest's short summary."""
    for line in output.splitlines():
        m = _SUMMARY.match(line.strip())
        if m:
            return m.group(1), m.group("id")
    return None, None


def run_tier(copy: Path, files: Sequence[str], env: dict[str, str], timeout: float,
             log_path: Path) -> tuple[int | None, str, float]:
    """pytest on ``files`` in ``copy``: (return code or None on timeout, output, seconds).

    The run is its own process group, so a timeout also ends the CLI subprocesses the
    tests started.
    """
    cmd = [sys.executable, "-m", "pytest", *PYTEST_ARGS, *files]
    t0 = time.perf_counter()
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as fh:
        fh.write(" ".join(cmd) + "\n\n")
        fh.flush()
        p = subprocess.Popen(cmd, cwd=copy, env=env, stdout=fh, stderr=subprocess.STDOUT,
                             start_new_session=True)
        try:
            rc: int | None = p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            rc = None
        finally:
            try:
                os.killpg(p.pid, signal.SIGKILL)  # leftovers of the run's own group
            except ProcessLookupError:
                pass
            p.wait()
    seconds = time.perf_counter() - t0
    return rc, log_path.read_text(errors="replace"), seconds


def classify(rc: int | None, output: str) -> tuple[bool, str | None, str]:
    """(caught, first failing node id, outcome) of one run."""
    kind, node = first_failure(output)
    if rc is None:
        return False, node, "timeout"
    if rc == 0:
        return False, None, "survived"
    if rc == 1 and node is not None:
        return True, node, "caught"
    if "error during collection" in output or "errors during collection" in output:
        return False, node, "collection error"
    return False, node, f"pytest error (exit {rc})"


def check_one(root: Path, files: Sequence[str], m: Mutation | None, cache: Path,
              timeout: float, logs: Path) -> Outcome:
    """One scratch copy, ``m`` applied (None: the unmutated baseline), the tier run."""
    name = m.name if m else "baseline"
    with tempfile.TemporaryDirectory(prefix=f"hphjax_mutation_{name}_") as tmp:
        copy = Path(tmp) / "repo"
        make_copy(root, copy, files)
        if m is not None:
            apply(copy, m)
        env = run_env(copy, cache)
        verify_import(copy, env, module_name(m.file) if m else "hphjax")
        order = tier_files(copy, m.tests if m else ())
        rc, output, seconds = run_tier(copy, order, env, timeout, logs / f"{name}.log")
    caught, node, outcome = classify(rc, output)
    if m is None and outcome == "survived":
        outcome = "passed"
    return Outcome(name=name, file=m.file if m else "-", caught=caught, first_failure=node,
                   seconds=round(seconds, 1), outcome=outcome, returncode=rc)


# --------------------------------------------------------------------------- reports


def write_results(out: Path, results: Sequence[Outcome]) -> None:
    """``mutation_check.json`` and the markdown table ``mutation_check.md`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "mutation_check.json").write_text(
        json.dumps([dataclasses.asdict(r) for r in results], indent=1) + "\n")
    rows = ["| mutation | file | first failing tier-1 test | time s |",
            "|---|---|---|---:|"]
    for r in results:
        first = f"`{r.first_failure}`" if r.caught else f"**not caught** ({r.outcome})"
        rows.append(f"| {r.name} | {r.file} | {first} | {r.seconds:.1f} |")
    caught = sum(r.caught for r in results if r.name != "baseline")
    total = sum(r.name != "baseline" for r in results)
    (out / "mutation_check.md").write_text(
        "# Mutation check\n\n"
        f"{caught} of {total} mutations caught by the default tier "
        "(`pytest -x -n 0 -m \"not regression\"`, the mutation's relevant files first).\n\n"
        + "\n".join(rows) + "\n")


def print_list(mutations: Sequence[Mutation]) -> None:
    for m in mutations:
        print(f"{m.name}  ({m.file})\n    {m.what}\n    - {m.old}\n    + {m.new}\n"
              f"    first: {' '.join(m.tests)}")


# --------------------------------------------------------------------------- main


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description="Apply seeded bugs one at a time to a scratch copy of the repository "
                    "and check that the default test tier catches each.")
    ap.add_argument("--only", default=None,
                    help="comma-separated mutation names (default: every mutation)")
    ap.add_argument("--list", action="store_true", help="print the mutations and exit")
    ap.add_argument("--check", action="store_true",
                    help="only check that every replacement applies (no test runs)")
    ap.add_argument("--smoke", action="store_true",
                    help=f"--check, then the cheapest mutation ({SMOKE_MUTATION}) end to end")
    ap.add_argument("--baseline", action="store_true",
                    help="first run the tier on an unmutated copy: it must pass")
    ap.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S,
                    help=f"seconds per mutation's tier run (default {DEFAULT_TIMEOUT_S:g})")
    ap.add_argument("--out", type=Path, default=None,
                    help="results folder (default experiments/results/mutation; with "
                         "--smoke a temporary folder)")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                    help=f"JAX compilation cache shared by every run (default {DEFAULT_CACHE})")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s",
                        datefmt="%H:%M:%S")
    args = parse_args(argv)
    if args.smoke:
        mutations = by_name([SMOKE_MUTATION])
    elif args.only:
        mutations = by_name([n.strip() for n in args.only.split(",") if n.strip()])
    else:
        mutations = list(MUTATIONS)
    if args.list:
        print_list(mutations)
        return 0
    bad = problems(ROOT, MUTATIONS if args.check or args.smoke else mutations)
    for line in bad:
        log.error("%s", line)
    if bad:
        return 2
    if args.check or args.smoke:
        log.info("all %d replacements apply (old text once, new text compiles)",
                 len(MUTATIONS))
    if args.check:
        return 0
    out = args.out or (Path(tempfile.mkdtemp(prefix="hphjax_mutation_smoke_")) if args.smoke
                       else DEFAULT_OUT)
    args.cache.mkdir(parents=True, exist_ok=True)
    files = tracked_files(ROOT)
    logs = out / "logs"
    results: list[Outcome] = []
    if args.baseline:
        r = check_one(ROOT, files, None, args.cache, args.timeout, logs)
        results.append(r)
        ok = r.outcome == "passed"
        log.info("baseline (unmutated): %s in %.1f s%s", "passes" if ok else r.outcome,
                 r.seconds, "" if ok else f" (first failure {r.first_failure})")
        if not ok:
            write_results(out, results)
            log.error("the unmutated tier does not pass: mutation results would mean nothing")
            return 1
    for k, m in enumerate(mutations, 1):
        r = check_one(ROOT, files, m, args.cache, args.timeout, logs)
        results.append(r)
        write_results(out, results)
        if r.caught:
            log.info("%d/%d %s: caught by %s in %.1f s", k, len(mutations), m.name,
                     r.first_failure, r.seconds)
        else:
            log.info("%d/%d %s: NOT CAUGHT (%s) after %.1f s", k, len(mutations), m.name,
                     r.outcome, r.seconds)
    write_results(out, results)
    missed = [r.name for r in results if r.name != "baseline" and not r.caught]
    log.info("%d of %d mutations caught; results in %s", len(mutations) - len(missed),
             len(mutations), out)
    if missed:
        log.error("not caught: %s", ", ".join(missed))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
