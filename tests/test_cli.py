"""CLI: one-line errors with exit code 2; JSON outputs; MJCF export; simulate and stability
end to end on ``shapes.TINY`` (the ``--set`` list of the tests' shared programs)."""

import json

import mujoco
import pytest
from cli_run import run_cli
from shapes import cli_sets

from hphjax import cli


def run(*args, timeout=300):
    return run_cli(*args, timeout=timeout)


@pytest.mark.parametrize("args, field", [
    (["--set", "rotors.0.radius=-1"], "rotors[0].radius"),
    (["--set", "rotors.all.n_elements=0"], "rotors[0].n_elements"),
    (["--set", "rotors.1.pitch_deg=nan"], "rotors[1].pitch_deg"),
    (["--set", "rotors.0.no_such_field=3"], "rotors.0.no_such_field"),
    (["--set", "sim.durashun=3"], "sim.durashun"),
    (["--pitch-deg", "30"], "rotors[0].pitch_deg"),
    (["--height-ratio", "-1"], "height_ratio"),
    (["--preset", "nope"], "preset"),
])
def test_bad_input_one_line_exit_2(args, field, capsys):
    """In-process (fast): main() returns 2 with one stderr line naming the field."""
    try:
        rc = cli.main(["performance", *args])
    except SystemExit as e:  # argparse-level errors
        rc = e.code
    err = capsys.readouterr()
    assert rc == 2, err.err
    lines = [ln for ln in err.err.splitlines() if ln.strip()]
    assert len(lines) == 1, err.err
    assert field in lines[0]
    assert err.out == ""


def test_bad_input_subprocess_no_traceback():
    """The real process: exit code 2, one line, no traceback."""
    r = run("simulate", "--set", "rotors.0.radius=-1")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "rotors[0].radius" in r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_pitch_beyond_airfoil_table(tmp_path):
    """A tabulated airfoil: pitch outside the table's alpha range is refused, naming it."""
    cfg = tmp_path / "table.toml"
    cfg.write_text("""
name = "one"
[[rotors]]
pitch_deg = 9.0
[rotors.airfoil.table]
alpha_deg = [-4.0, 0.0, 4.0, 8.0]
reynolds = [5e5]
cl = [[-0.4, 0.0, 0.45, 0.9]]
cd = [[0.012, 0.010, 0.013, 0.02]]
""")
    r = run("performance", "--config", str(cfg))
    assert r.returncode == 2 and "rotors[0].pitch_deg" in r.stderr
    assert "table" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_performance_json():
    r = run("performance", "--preset", "gamera", "--rpm", "18", "--pitch-deg", "5",
            "--height-ratio", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for k in ("thrust_N", "torque_Nm", "power_W", "CT", "CP", "figure_of_merit"):
        assert k in out
    # coefficients consistent with their definitions (thesis/Leishman) and FM < 1
    rho, R, om = 1.225, 6.5, 18 * 2 * 3.141592653589793 / 60
    A = 3.141592653589793 * R**2
    assert abs(out["CT"] - out["thrust_N"] / (rho * A * (om * R) ** 2)) < 1e-12
    assert abs(out["power_W"] - out["torque_Nm"] * om) < 1e-9
    assert 0 < out["figure_of_merit"] < 1


def test_export_mjcf_loads_in_mujoco(tmp_path):
    path = tmp_path / "gamera.xml"
    r = run("export-mjcf", "--preset", "gamera", "--out", str(path))
    assert r.returncode == 0, r.stderr
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nbody == 6 and m.nsite == 80 and m.nu == 4


def test_simulate_end_to_end(tmp_path):
    """The real process: TINY's rollout (6 s, the first step's torque peak above 1000 N m),
    the trajectory files and both figures written, progress on stderr."""
    r = run("simulate", "--preset", "gamera", *cli_sets(), "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["finite"] and out["peak_torque_Nm"] > 1000
    for name in ("trajectory.npz", "trajectory.json", "time_response.png", "rotors.png"):
        assert (tmp_path / name).stat().st_size > 1000
    assert "simulated" in r.stderr  # progress on stderr


def test_stability_command(tmp_path, capsys):
    """simulate -> identify -> eigenvalues beside the Floquet multipliers; z-plane written.
    TINY flown 12 s: the default window from 5 s holds the 176 samples that N4SID's block
    rows need at order 3; the Floquet multipliers from the hover trim (TINY's program)."""
    rc = cli.main(["stability", "--preset", "gamera", *cli_sets(), "--set", "sim.duration=12",
                   "--order", "3", "--out", str(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    ident, fl = out["identified"], out["floquet"]
    assert out["order"] == 3 and len(ident["eigenvalues"]) == 3
    assert ident["verdict"] in ("stable", "unstable") and len(ident["modes"]) >= 2
    assert fl["available"] and fl["verdict"] == "stable" and fl["orbit_residual"] < 1e-8
    assert "x" in fl["neutral_directions_removed"]
    assert len(fl["agreement"]) == 3
    assert (tmp_path / "zplane.png").stat().st_size > 10_000


def test_stability_bad_order_and_settle(capsys):
    assert cli.main(["stability", "--order", "0"]) == 2
    assert "--order" in capsys.readouterr().err
    assert cli.main(["stability", "--settle", "-1"]) == 2
    assert "--settle" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["stability", "sweep"])
@pytest.mark.parametrize("args, flag, allowed", [
    (["--exc-records", "1"], "--exc-records", ">= 2"),
    (["--exc-amplitude", "0.5"], "--exc-amplitude", "(0, 0.1)"),
    (["--xid-lifted", "--exc-samples-per-period", "4", "--exc-hold", "2"], "--exc-records",
     "= 9 with identify.lifted"),  # (4 / 2) x 4 channels + 1
    (["--xid-lifted", "--exc-samples-per-period", "4", "--exc-hold", "3"], "--exc-hold",
     "a divisor of excitation.samples_per_period=4"),
    (["--xid-lifted", "--exc-periods", "2"], "--exc-periods", ">= 3 with identify.lifted"),
    (["--xid-lifted", "--exc-periods", "3", "--exc-records", "5"], "--xid-max-order",
     "= 3 with identify.lifted"),  # min(1 x 6 outputs, 1 x 4 inputs) - 1
    (["--exc-periods", "20"], "--exc-periods", ">= 25 with excitation.records=4"),  # N4SID columns
    (["--xid-max-order", "0"], "--xid-max-order", "1..40"),
])
def test_excitation_flags_one_line_errors(command, args, flag, allowed, capsys, tmp_path):
    """The excitation flags (one set, shared by stability and sweep) are checked before any
    compute: exit 2, one line naming the flag and the allowed range."""
    extra = ["--grid", "dihedral_deg=-1:1:2", "--out", str(tmp_path / "s")] \
        if command == "sweep" else ["--out", str(tmp_path / "s")]
    rc = cli.main([command, "--preset", "gamera", "--excite", *args, *extra])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"hphjax: error: {flag}:") and allowed in lines[0], lines[0]
