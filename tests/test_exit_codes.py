"""The outcome exit codes of ``hphjax sweep`` and ``hphjax tune`` (hphjax.cli's docstring):
3 when every cell of a sweep diverged, or a tuning run's start has no converged orbit; 4 when
a tuning run's start has no hover trim. The result is still printed (``--json``: on stdout)
and the store written; one error line on stderr. Ctrl-C at any moment of a CLI process: 130
and one line."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
from cli_run import popen_cli
from shapes import TINY, cli_sets

from hphjax import cli
from hphjax.cli import sweep as cli_sweep
from hphjax.cli import tune as cli_tune

# TINY with a 40 ms step and a stiff speed governor: the rotor-speed loop is unstable at this
# step and every cell runs away within the record (the identification window from 1 s holds
# the samples an order-1 model needs, so the sweep is not refused as bad input)
DIVERGING = [*TINY, "powerplant.kp=1e6", "sim.dt=0.04"]


def _errors(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("hphjax: error")]


def test_a_sweep_where_every_cell_diverged_exits_3(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "--preset", "gamera", *cli_sets(DIVERGING), "--grid",
            "dihedral_deg=0:1:2", "--t-start", "1", "--order", "1", "--thumbs", "0",
            "--no-plot", "--out", str(out), "--json"]
    assert cli.main(argv) == cli.EXIT_DIVERGED == 3
    cap = capsys.readouterr()
    res = json.loads(cap.out)  # the summary, as a success prints it
    assert res["n_cells"] == 2 and res["status"]["diverged"] == 2
    assert [c["status"] for c in res["cells"]] == ["diverged", "diverged"]
    assert (out / "zarr.json").is_file() and any((out / "chunks").glob("*.done"))
    assert _errors(cap.err) == ["hphjax: error: every cell of the sweep diverged (2 of 2: "
                                "non-finite or runaway state); the store is written"]


def test_the_sweep_exits_3_only_when_every_cell_diverged():
    summary = {"n_cells": 3, "status": {"ok": 0, "diverged": 3, "left_box": 0}}
    with pytest.raises(cli.Outcome) as o:
        cli_sweep.check_all_diverged(summary)
    assert o.value.code == cli.EXIT_DIVERGED and o.value.result is summary
    for status in ({"ok": 1, "diverged": 2}, {"diverged": 2, "left_box": 1},
                   {"diverged": 2, "not_identified": 1}):
        cli_sweep.check_all_diverged({"n_cells": 3, "status": status})  # no outcome


def test_tune_without_a_hover_trim_at_its_start_exits_4(tmp_path, capsys):
    """Half the rotor speed cannot lift TINY: refused with the trim's result before any
    tuning (nothing written to --out)."""
    out = tmp_path / "tune"
    argv = ["tune", "--preset", "gamera", *cli_sets([*TINY, "powerplant.rpm=10"]),
            "--vary", "dihedral_deg", "--iters", "1", "--out", str(out), "--json"]
    assert cli.main(argv) == cli.EXIT_NO_TRIM == 4
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert res["vary"] == ["dihedral_deg"] and res["start_theta"] == [0.0]
    assert res["start_trim"]["ok"] is False and res["start_trim"]["best_thrust_to_weight"] < 1
    errors = _errors(cap.err)
    assert len(errors) == 1 and "start design: no hover trim: thrust/weight" in errors[0]
    assert not (out / "path.json").exists()


def test_tune_whose_start_has_no_converged_orbit_exits_3():
    """The start row of the tuning history decides (a full tuning run is minutes: the CLI's
    check on the row it returns)."""
    summary = {"vehicle": "gamera", "start_radius": float("nan")}
    with pytest.raises(cli.Outcome) as o:
        cli_tune.check_start_orbit(summary, {"orbit_ok": False, "residual": 0.25}, "floquet")
    assert o.value.code == cli.EXIT_DIVERGED and o.value.result is summary
    assert "no converged periodic orbit at the start design (residual 0.25)" in str(o.value)
    with pytest.raises(cli.Outcome, match="identified model is not finite"):
        cli_tune.check_start_orbit(summary, {"orbit_ok": False, "residual": 0.0}, "sysid")
    cli_tune.check_start_orbit(summary, {"orbit_ok": True, "residual": 1e-12}, "floquet")


def test_the_epilog_names_the_outcomes_of_sweep_and_tune():
    help_text = " ".join(cli.build_parser().format_help().split())
    assert "3 computed: the simulation diverged (sweep: every cell; tune: no converged orbit " \
           "at the start)" in help_text
    assert "4 computed: no hover trim (tune: at the start)" in help_text


# --------------------------------------------------------------------------- Ctrl-C

ROOT = Path(__file__).resolve().parents[1]


def _wait_for_line(stream, needle: bytes, seen: list[bytes]) -> None:
    while needle not in (line := stream.readline()):
        assert line, b"".join(seen).decode()  # the process ended before the line
        seen.append(line)
    seen.append(line)


@pytest.mark.parametrize("moment", ["importing", "compiling", "finished"])
def test_ctrl_c_at_any_moment_exits_130_with_one_line(moment, tmp_path):
    """SIGINT to ``python -m hphjax.cli simulate`` while it imports its modules, inside an
    XLA compile (a cold cache: the main thread is in C, where no Python handler runs) and
    just after it printed its result: exit status 130 and the one line (or, where the
    signal came after the process had ended, its 0), never a traceback, an abort or a
    crash in the teardown, and at once."""
    env = {"HPHJAX_JAX_CACHE": str(tmp_path / "cache")} if moment == "compiling" else {}
    p = popen_cli("simulate", "--preset", "gamera", *cli_sets([*TINY, "sim.duration=2"]),
                  "--json", "--out", str(tmp_path / "out"), env=env, text=False)
    seen: list[bytes] = []
    out = b""
    try:
        if moment == "importing":
            time.sleep(0.5)
        elif moment == "compiling":
            _wait_for_line(p.stderr, b"compiling", seen)
        else:
            out = p.stdout.read(1)
        p.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        rc = p.wait(timeout=60)
        waited = time.monotonic() - t0
    finally:
        p.kill()
        p.wait()
    out += p.stdout.read()
    err = (b"".join(seen) + p.stderr.read()).decode()
    lines = [ln for ln in err.splitlines() if not ln.startswith("[hphjax]")]
    assert "Traceback" not in err and "Fatal" not in err, err
    if moment == "finished":
        assert json.loads(out)["files"], out  # the result, whole
        assert rc in (0, 130), (rc, err)
    else:
        assert rc == 130, (rc, err)
    assert lines == (["hphjax: interrupted"] if rc == 130 else []), err
    assert waited < 5, waited
