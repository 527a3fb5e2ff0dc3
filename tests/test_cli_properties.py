"""Every command over random (often hostile) flag values: exit 0, 2 or a documented
computed-outcome code, one error line and no traceback, and nothing written when refused.

In-process `hphjax.cli.main` calls. An input that passes every check stops where the
command would start JAX (`setup_jax`, the sweep's and the bench's device split, the render's
model): so no example compiles anything, and "accepted" means "validated".
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hphjax import cli
from hphjax.sweep import store

COMMANDS = ("simulate", "performance", "export-mjcf", "presets", "stability", "sweep", "plot",
            "trim", "tune", "sensitivity", "render", "mission", "bench")
EXAMPLES = 15  # per command
OUTCOME_CODES = {cli.EXIT_OK, cli.EXIT_BAD_INPUT, cli.EXIT_DIVERGED, cli.EXIT_NO_TRIM,
                 cli.EXIT_NOT_IDENTIFIED}


class Validated(Exception):
    """Raised where the command would start JAX: every check passed."""


def _stop(*args, **kwargs):
    raise Validated


@pytest.fixture(autouse=True)
def no_compute(monkeypatch):
    import hphjax.cli.bench
    import hphjax.cli.core
    import hphjax.cli.mission
    import hphjax.cli.render
    import hphjax.cli.stability
    import hphjax.cli.sweep
    import hphjax.cli.trim
    import hphjax.cli.tune

    for mod in (cli, hphjax.cli.core, hphjax.cli.stability, hphjax.cli.sweep, hphjax.cli.trim,
                hphjax.cli.tune, hphjax.cli.bench, hphjax.cli.mission):
        monkeypatch.setattr(mod, "setup_jax", _stop)
    monkeypatch.setattr(hphjax.cli.sweep, "split_host_devices", _stop)
    monkeypatch.setattr(hphjax.cli.bench, "split_host_devices", _stop)
    monkeypatch.setattr(hphjax.cli.render, "render_model", _stop)


def _flags(command: str) -> list:
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    return [a for a in sub.choices[command]._actions if a.option_strings and a.dest != "help"]


NUMBERS = st.one_of(st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1", "3", "2.5", "1e308",
                                     "1e-300", "100000000000", "", " ", "0x10", "1_0"]),
                    st.integers(-10**4, 10**6).map(str), st.floats(-1e4, 1e4).map(repr))
PATHS = st.sampled_from(["", " ", "o", "o/sub", "FILE", "FILE/x", "x" * 300,
                         "/".join(["d"] * 2100), "/proc/hphjax-no", "-"])
TEXTS = st.sampled_from(["", " ", "x", "a=b", "gamera", "coaxial", "nope", "../presets/gamera",
                         "dihedral_deg", "dihedral_deg,carrier_z_m", "dihedral_deg=-5:5:3",
                         "dihedral_deg=0:inf:3", "dihedral_deg=1e400", "rotors.all.n_elements=3",
                         "sim.duration=1.37", "sim.dt=0.003", "powerplant.rpm=0",
                         "ground.enabled=false", "host:99999", "localhost:1234", "rollout",
                         "peers,map", "bogus", "0,5", "1,2", "map,vmap", "dihedral_deg=-1:1"])


def _value(action):
    if action.dest in cli.PATH_FLAGS:
        return PATHS
    if action.choices:
        return st.one_of(st.sampled_from(list(action.choices)), st.sampled_from(["", "bogus"]))
    if action.type in (int, float) or getattr(action.type, "__name__", "") == "_optional_float":
        return NUMBERS
    return TEXTS


@st.composite
def argvs(draw, command: str) -> list[str]:
    argv = [command, draw(PATHS)] if command == "plot" else [command]  # plot DIR
    flags = _flags(command)
    for a in draw(st.lists(st.sampled_from(flags), max_size=4, unique_by=lambda a: a.dest)):
        if a.nargs == 0:
            argv.append(a.option_strings[-1])
        elif a.nargs in ("+", 2):
            n = 2 if a.nargs == 2 else draw(st.integers(1, 3))
            argv += [a.option_strings[-1], *draw(st.lists(NUMBERS, min_size=n, max_size=n))]
        else:
            argv += [a.option_strings[-1], draw(_value(a))]
    if command == "tune" and "--vary" not in argv:
        argv += ["--vary", "dihedral_deg"]
    return argv


def _run(argv: list[str], folder: Path) -> tuple[int | None, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = cli.main(argv)
        except SystemExit as e:  # argparse refused the text (one line, `_Parser.error`)
            rc = e.code
        except Validated:
            rc = None
    return rc, err.getvalue()


def _tree(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_flag_value_is_run_or_refused_in_one_line(command):
    @settings(max_examples=EXAMPLES, deadline=None, database=None)
    @given(argv=argvs(command))
    def check(argv):
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            (folder / "FILE").write_text("keep")
            before = _tree(folder)
            cwd = os.getcwd()
            os.chdir(folder)
            try:
                rc, err = _run(argv, folder)
            finally:
                os.chdir(cwd)
            if rc is None:  # validated: stopped before JAX
                return
            assert rc in OUTCOME_CODES, (argv, rc, err)
            assert "Traceback" not in err and "Warning" not in err, (argv, err)
            if rc == cli.EXIT_BAD_INPUT:
                lines = [x for x in err.splitlines()
                         if not x.startswith(("[hphjax]", "hphjax: warning:"))]
                assert len(lines) == 1 and lines[0].startswith("hphjax: error: "), (argv, err)
                assert _tree(folder) == before, (argv, _tree(folder) - before)
                assert (folder / "FILE").read_text() == "keep"
    check()


# --------------------------------------------------------------------------- named cases


def _one_line(argv: list[str], tmp_path: Path) -> tuple[int | None, str]:
    rc, err = _run(argv, tmp_path)
    lines = [x for x in err.splitlines() if not x.startswith("[hphjax]")]
    assert len(lines) == 1, err
    return rc, lines[0]


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--set", "ground.enabled=false", "--duration", "1.37"],
     "sim.duration=1.37 is invalid: allowed a multiple of sim.sample_dt=0.05 s"),
    (["simulate", "--set", "sim.dt=0.003"],
     "sim.dt=0.003 is invalid: allowed a divisor of sim.sample_dt=0.05 s"),
    (["stability", "--set", "sim.duration=10.37"], "sim.duration=10.37 is invalid"),
    (["stability", "--float32"], "--float32 has no effect here"),
    (["stability", "--settle", "3", "--no-floquet"], "--settle=3.0 has no effect here"),
    (["stability", "--exc-records", "5"], "--exc-records=5 has no effect here: allowed with "
                                          "--excite"),
    (["sweep", "--grid", "dihedral_deg=-5:5:3", "--samples", "5"],
     "--samples=5 has no effect here: allowed with --sampling random | lhs"),
    (["sweep", "--grid", "dihedral_deg=-5:inf:3"], "values must be finite"),
    (["sweep", "--grid", "dihedral_deg=0", "--force-claims"], "--force-claims has no effect"),
    (["sweep", "--grid", "dihedral_deg=0", "--float32"], "--float32 has no effect here: "
                                                         "allowed without --float32"),
    (["tune", "--vary", "dihedral_deg", "--float32"], "--float32 has no effect here"),
    (["sensitivity", "--float32"], "--float32 has no effect here"),
    (["sweep", "--grid", "dihedral_deg=0", "--coordinator", "host", "--num-processes", "1",
      "--process-id", "0"], "--coordinator='host' is invalid: allowed HOST:PORT"),
    (["export-mjcf", "--float32"], "--float32 has no effect here"),
    (["render", "--speed", "2"], "--speed=2.0 has no effect here: allowed with --results"),
    (["tune", "--vary", "dihedral_deg", "--spinup", "3"], "allowed with --path sysid"),
    (["bench", "--host-devices", "2"], "--host-devices=2 has no effect here"),
    (["performance", "--no-out", "--out", "x"], "--out=x has no effect here"),
])
def test_refused_before_any_compute(argv, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, line = _one_line([*argv, *(["--out", "out"] if "--out" not in argv and
                                   argv[0] not in ("export-mjcf", "performance") else [])],
                         tmp_path)
    assert rc == 2 and line.startswith("hphjax: error: ") and needle in line, line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["simulate", "sweep", "trim", "stability", "performance",
                                     "bench", "render", "tune"])
def test_an_empty_out_is_never_the_current_folder(command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    extra = ["--vary", "dihedral_deg"] if command == "tune" else []
    rc, line = _one_line([command, "--out", "", *extra], tmp_path)
    assert rc == 2 and line == ("hphjax: error: --out='' is invalid: allowed a non-empty path "
                                "(an empty value is never taken as the current folder)"), line
    assert list(tmp_path.iterdir()) == []


def test_path_limits_and_plot_places(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, line = _one_line(["simulate", "--out", "x" * 300], tmp_path)
    assert rc == 2 and "allowed file names of at most 255 bytes (one is 300)" in line, line
    rc, line = _one_line(["simulate", "--out", "/".join(["d"] * 2100)], tmp_path)
    assert rc == 2 and "allowed a path shorter than" in line, line
    rc, line = _one_line(["plot", str(tmp_path / "none")], tmp_path)
    assert rc == 2 and "DIR=" in line and "allowed a sweep's --out folder" in line, line
    assert list(tmp_path.iterdir()) == []


def test_bench_batch_beyond_memory(tmp_path, capsys, monkeypatch):
    """The memory check needs the devices: JAX starts (no compile), the batch is refused."""
    monkeypatch.undo()
    monkeypatch.chdir(tmp_path)
    rc, line = _one_line(["bench", "--batch", "100000000000", "--out", "b"], tmp_path)
    assert rc == 2 and line.startswith("hphjax: error: --batch=100000000000 is invalid: "
                                       "100,000,000,000 vehicles of 2000 steps need at least")
    assert "allowed at most" in line and not (tmp_path / "b").exists()


@pytest.mark.parametrize("var, value, needle", [
    ("JAX_PLATFORMS", "cpu;rm", "JAX_PLATFORMS='cpu;rm' is invalid: allowed comma-separated"),
    ("HPHJAX_SWEEP_THROTTLE_S", "soon", "HPHJAX_SWEEP_THROTTLE_S='soon' is invalid"),
    ("HPHJAX_SWEEP_THROTTLE_S", "nan", "allowed 0..3600 s"),
    ("HPHJAX_JAX_CACHE", "x" * 300, "HPHJAX_JAX_CACHE='xxx"),
    ("MUJOCO_GL", "bogus", "MUJOCO_GL='bogus' is invalid"),
])
def test_environment_is_checked_first(var, value, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(var, value)
    rc, line = _one_line(["sweep", "--grid", "dihedral_deg=0", "--out", "o"], tmp_path)
    assert rc == 2 and line.startswith("hphjax: error: ") and needle in line, line
    assert list(tmp_path.iterdir()) == []


def test_a_platform_this_machine_lacks_is_one_line_and_no_out(tmp_path, monkeypatch):
    """JAX's backend error (as ``JAX_PLATFORMS=cuda`` raises on a machine without it)
    becomes one line, and --out is not created."""
    import jax

    def no_backend():
        raise RuntimeError("Unable to initialize backend 'cuda': no CUDA-capable device")

    monkeypatch.undo()  # the real setup_jax
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAX_PLATFORMS", "cuda")
    monkeypatch.setattr(jax, "devices", no_backend)
    rc, line = _one_line(["trim", "--out", "o"], tmp_path)
    assert rc == 2 and line == ("hphjax: error: JAX_PLATFORMS='cuda' is invalid: allowed a "
                                "platform this machine has, e.g. cpu, or unset (Unable to "
                                "initialize backend 'cuda': no CUDA-capable device)"), line
    assert list(tmp_path.iterdir()) == []


def test_render_keeps_mesa_caches_under_out(tmp_path, monkeypatch):
    from hphjax.cli.render import keep_caches_in

    for var in ("MESA_SHADER_CACHE_DIR", "MESA_GLSL_CACHE_DIR"):
        monkeypatch.delenv(var, raising=False)
    keep_caches_in(tmp_path / "r")
    assert os.environ["MESA_SHADER_CACHE_DIR"] == str(tmp_path / "r" / ".cache")
    monkeypatch.setenv("MESA_GLSL_CACHE_DIR", "/mine")
    keep_caches_in(tmp_path / "s")
    assert os.environ["MESA_GLSL_CACHE_DIR"] == "/mine"  # the user's own choice is kept


def test_the_parsers_import_neither_jax_nor_mujoco():
    """Building every command's parser (all in `hphjax.cli.parsers`: what ``hphjax --help``
    builds) imports neither JAX nor MuJoCo: a command imports its implementation when it
    runs."""
    code = ("import argparse, importlib, sys\n"
            "import hphjax.cli as cli\n"
            "sub = argparse.ArgumentParser().add_subparsers()\n"
            "mods = list(cli.PARSERS)\n"
            "assert all(m.startswith('hphjax.cli.parsers.') for m in mods), mods\n"
            "for m in mods:\n"
            "    importlib.import_module(m).register(sub)\n"
            "assert len(mods) >= 9 and len(sub.choices) >= 14, (mods, list(sub.choices))\n"
            "bad = [m for m in ('jax', 'mujoco') if m in sys.modules]\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert r.returncode == 0, r.stderr


# --------------------------------------------------------------------------- exit codes


def test_a_computed_outcome_prints_its_result_and_its_code(tmp_path, capsys, monkeypatch):
    def diverged(args):
        raise cli.Outcome(cli.EXIT_DIVERGED, "simulation diverged", {"finite": False})

    monkeypatch.setattr("hphjax.cli.core.cmd_simulate", diverged)
    assert cli.main(["simulate", "--json", "--out", str(tmp_path / "o")]) == 3
    out = capsys.readouterr()
    assert json.loads(out.out) == {"finite": False}
    assert out.err == "hphjax: error: simulation diverged\n"
    assert len({cli.EXIT_OK, cli.EXIT_BAD_INPUT, cli.EXIT_DIVERGED, cli.EXIT_NO_TRIM,
                cli.EXIT_NOT_IDENTIFIED, cli.EXIT_INTERRUPTED}) == 6
    assert "exit codes: 0 ok; 2 bad input" in cli.build_parser().format_help()


@pytest.mark.parametrize("swallowed", [False, True])
def test_ctrl_c_is_one_line_and_130(swallowed, tmp_path, capsys, monkeypatch):
    """Ctrl-C inside a command gives 130 and one line, also where a callback swallowed the
    KeyboardInterrupt (JAX's gc callbacks do) and the command ran on to the end."""
    def interrupted(args):
        try:
            signal.raise_signal(signal.SIGINT)
            time.sleep(0.01)
        except KeyboardInterrupt:
            if not swallowed:
                raise
        return {"done": True}

    monkeypatch.setattr("hphjax.cli.core.cmd_simulate", interrupted)
    assert cli.main(["simulate", "--json", "--out", str(tmp_path / "o")]) == 130
    out = capsys.readouterr()
    assert out.err == "hphjax: interrupted\n" and out.out == ""
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_the_cli_lines_go_through_its_logger_to_stderr_once(tmp_path, capsys, caplog):
    """`hphjax.cli.log` carries the CLI's lines; `main` writes each once on stderr with its
    prefix (progress, error, argparse's error), and a program's own root handlers (here
    pytest's) do not get them a second time; the logger is left as it was."""
    caplog.set_level(logging.DEBUG)
    assert cli.main(["simulate", "--set", "env.rho=inf", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hphjax: error: env.rho=inf is invalid: ") and err.count("\n") == 1
    with pytest.raises(SystemExit) as e:
        cli.main(["simulate", "--bogus"])
    assert e.value.code == 2
    assert capsys.readouterr().err == "hphjax: error: unrecognized arguments: --bogus\n"
    with cli._stderr_logging():
        cli.progress("compiling ...")
    assert capsys.readouterr().err == "[hphjax] compiling ...\n"
    assert not [r for r in caplog.records if r.name == cli.log.name]
    assert not cli.log.handlers and cli.log.propagate and cli.log.level == logging.NOTSET


# --------------------------------------------------------------------------- stale claims


def _remote_claim(tmp_path: Path, age_s: float) -> Path:
    (tmp_path / "chunks").mkdir(exist_ok=True)
    path = store.claim_path(tmp_path, 0)
    made = time.time() - age_s
    path.write_text(json.dumps({"pid": 4242, "host": "another-host", "token": "t",
                                "time": made}))
    os.utime(path, (made, made))  # written then, as a real claim file
    return path


def test_a_claim_from_another_host_is_taken_over_after_the_timeout(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="hphjax")
    path = _remote_claim(tmp_path, 120.0)
    claim, who = store.try_claim(tmp_path, 0)
    assert claim is None and path.exists()
    assert who.startswith("process 4242 on another-host, claimed 2m0") and \
        "taken over once 1h00m old, or now with --resume --force-claims" in who, who
    path.unlink()
    _remote_claim(tmp_path, store.CLAIM_TIMEOUT_S + 60)
    claim, _ = store.try_claim(tmp_path, 0)
    assert claim is not None
    store.release(claim)
    err = caplog.text
    assert "chunk 0: the claim of process 4242 on another-host (claimed 1h01m ago, cannot be " \
           "checked from this host) is taken over" in err, err


def test_force_claims_takes_a_fresh_remote_claim_over(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="hphjax")
    _remote_claim(tmp_path, 5.0)
    try:
        store.claim_policy(force=True)
        store.remove_stale_claims(tmp_path)
    finally:
        store.claim_policy(force=False)
    assert not store.claim_path(tmp_path, 0).exists()
    assert "chunk_00000.claim: the claim of process 4242 on another-host (claimed 5s ago, " \
           "cannot be checked from this host, --force-claims) is taken over" in \
        caplog.text
