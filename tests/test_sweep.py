"""Sweeps: grid parsing and validation, the parameter map, chunked evaluation, status,
the on-disk store (kill + resume), sharded and multi-process runs against an unsharded one.

Cheap on purpose: the TINY Gamera (``shapes.TINY``: 3 elements per blade, dt = 20 ms,
samples every 40 ms, no ground) in the thesis's roll-5 deg case, over 8 s (the order-3
identification window from 1 s needs 167 samples), 6 cells. Forced host devices and
jax.distributed need their own processes (`subprocess` + the CLI), since the device count
is fixed when the backend starts; a 1-device CLI run loads the in-process reference's
programs from the persistent compile cache.

Equality is exact (``assert_array_equal``) wherever the per-device batch is the same: a
cell's vmap lane then computes bit for bit the same trajectory whatever the device count,
and the identification runs as the same single-device program (see `hphjax.sweep`).
"""

from __future__ import annotations

import dataclasses
import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from cli_run import ROOT, cli_env, popen_cli, run_cli
from shapes import TINY, cli_sets

from hphjax import cli as cli_mod
from hphjax import sweep
from hphjax.analysis.excitation import Excitation
from hphjax.io import plots_sweep
from hphjax.model import rollout
from hphjax.sweep.grid import apply_values
from hphjax.vehicle import config
from hphjax.vehicle.errors import ConfigError

ENV = cli_env()

FLOQUET_SETS = [*TINY, "sim.duration=8"]  # level start
SETS = [*FLOQUET_SETS, "initial.roll_deg=5"]
GRID = ["dihedral_deg=-4:4:3", "carrier_z_m=-0.5,0.5"]
ANALYSIS = sweep.Analysis(t_start=1.0, thumb_samples=20)
CLI_ARGS = ["--preset", "gamera", *cli_sets(SETS), *sum((["--grid", g] for g in GRID), []),
            "--t-start", "1", "--thumbs", "20", "--no-plot", "--json"]


def cli(*args, env=None, timeout=400):
    return run_cli(*args, env=env, timeout=timeout)


def _assert_same(a: dict, b: dict, skip=()):
    keys = sorted(k for k in a if k not in skip)
    assert keys == sorted(k for k in b if k not in skip)
    for k in keys:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# --------------------------------------------------------------------------- no compute


def test_parse_axis_forms():
    a = sweep.parse_axis("dihedral_deg=-5:5:11")
    assert a.name == "dihedral_deg" and len(a.values) == 11
    assert a.values[0] == -5 and a.values[-1] == 5 and a.values[5] == 0
    assert sweep.parse_axis("carrier_z_m=-1,0,0.5").values == (-1.0, 0.0, 0.5)
    assert sweep.parse_axis("mass_scale.1=1.1").values == (1.1,)


@pytest.mark.parametrize("text, needle", [
    ("dihedral_deg", "allowed NAME=LO:HI:N"),
    ("dihedral_deg=1:2", "allowed NAME=LO:HI:N"),
    ("dihedral_deg=a,b", "allowed NAME=LO:HI:N"),
    ("dihedral_deg=1:2:0", "allowed NAME=LO:HI:N"),
    ("wingspan=1:2:3", "unknown"),
    ("carrier_z_m.2=1", "not per rotor"),
])
def test_parse_axis_errors(text, needle):
    with pytest.raises(ConfigError, match=needle) as e:
        sweep.parse_axis(text)
    assert "\n" not in str(e.value)


def test_grid_factorial_order_and_samples():
    g = sweep.make_grid(["dihedral_deg=-1:1:3", "carrier_z_m=0,1"])
    assert g.dims == ("dihedral_deg", "carrier_z_m") and g.shape == (3, 2) and g.n_cells == 6
    vals = g.cell_values()
    np.testing.assert_array_equal(vals[:, 0], [-1, -1, 0, 0, 1, 1])  # C order
    np.testing.assert_array_equal(vals[:, 1], [0, 1, 0, 1, 0, 1])
    lhs = sweep.make_grid(["dihedral_deg=-5:5:2", "carrier_z_m=-1:1:2"], sampling="lhs",
                          n_samples=8, seed=3)
    x = lhs.cell_values()
    assert lhs.dims == ("sample",) and x.shape == (8, 2)
    for j, (lo, hi) in enumerate([(-5, 5), (-1, 1)]):  # one point per stratum, per dim
        strata = np.floor((x[:, j] - lo) / (hi - lo) * 8).astype(int)
        assert sorted(strata) == list(range(8))
    np.testing.assert_array_equal(x, lhs.cell_values())  # deterministic
    r = sweep.make_grid(["dihedral_deg=-5:5:2"], sampling="random", n_samples=5).cell_values()
    assert np.all((r >= -5) & (r <= 5))
    with pytest.raises(ConfigError, match="--samples"):
        sweep.make_grid(["dihedral_deg=-5:5:2"], sampling="lhs")
    assert sweep.Grid.from_dict(g.to_dict()) == g


@pytest.mark.parametrize("spec, needle", [
    ("dihedral_deg=-40:0:3", "grid dihedral_deg=-40 is outside the valid range [-30, 30] deg"),
    ("carrier_z_m=0,11", "grid carrier_z_m=11 is outside the valid range [-10, 10] m"),
    ("mass_scale.7=1.1", "rotor 7 does not exist"),
    ("pitch_scale=0.01", "outside the valid range [0.1, 3]"),
    ("rpm=0", "grid rpm=0 is outside the valid range"),
])
def test_validate_one_line(spec, needle):
    v = config.load_vehicle(preset="gamera")
    with pytest.raises(ConfigError) as e:
        sweep.validate(sweep.make_grid([spec]), v)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_validate_vehicle_specific():
    dv = config.load_vehicle(preset="da_vinci_iii")
    with pytest.raises(ConfigError, match="not driven"):
        sweep.validate(sweep.make_grid(["rpm.0=6"]), dv)
    with pytest.raises(ConfigError, match="mounted on a blade"):
        sweep.validate(sweep.make_grid(["dihedral_deg.1=3"]), dv)
    sweep.validate(sweep.make_grid(["carrier_z_m=-1:1:11", "rpm=300:400:3"]), dv)
    g = config.load_vehicle(preset="gamera")
    with pytest.raises(ConfigError, match="--floquet"):
        sweep.validate(sweep.make_grid(["rpm=18:22:3"]), g,
                       sweep.Analysis(floquet=sweep.FloquetOptions()))
    for h in (-1.0, 0.0, float("nan")):  # the Floquet settle must start above the ground
        with pytest.raises(ConfigError, match=r"floquet\.start_height=.*allowed \(0, 1000\]"):
            sweep.validate(sweep.make_grid(["dihedral_deg=0"]), g,
                           sweep.Analysis(floquet=sweep.FloquetOptions(start_height=h)))


def test_cli_out_of_range_fails_before_compute(tmp_path, capsys):
    """One stderr line, exit code 2, nothing written, within seconds."""
    t0 = time.perf_counter()
    rc = cli_mod.main(["sweep", "--preset", "gamera", "--grid", "dihedral_deg=-5:45:11",
                       "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == ["hphjax: error: grid dihedral_deg=35 is outside the valid range "
                     "[-30, 30] deg"], err
    assert not (tmp_path / "s").exists()
    assert time.perf_counter() - t0 < 10


def test_parameter_map_writes_the_design():
    """Each named parameter lands in its Design leaf, in SI units (eager, no jit)."""
    v = config.load_vehicle(preset="gamera",
                            overrides=["sim.duration=1", "initial.rotor_speed_fraction=0.5"])
    sim = rollout.make_simulator(v)
    base = sim.default_design()
    # (per rotor: two axes on the same Design entries, dihedral_deg and dihedral_deg.2,
    # are refused)
    names = ("dihedral_deg.0", "dihedral_deg.1", "dihedral_deg.2", "dihedral_deg.3",
             "carrier_z_m", "mass_scale.1", "pitch_scale", "roll_deg", "pitch_deg", "height_m",
             "vy_m_s", "rpm", "rotor_spacing_m")
    vals = jnp.array([3.0, 3.0, -2.0, 3.0, 0.4, 1.1, 1.05, 5.0, -2.0, 2.5, 0.1, 22.0, 10.0])
    d = apply_values(sim, base, names, vals)
    with pytest.raises(ConfigError, match="write the same entries of Design.dihedral"):
        apply_values(sim, base, ("dihedral_deg", "dihedral_deg.2"),
                     jnp.array([3.0, -2.0]))
    np.testing.assert_allclose(d.dihedral, np.radians([3, 3, -2, 3]))
    assert float(d.carrier_z) == pytest.approx(0.4)
    np.testing.assert_allclose(d.mass_scale, [1, 1.1, 1, 1])
    np.testing.assert_allclose(d.pitch_scale, [1.05] * 4)
    np.testing.assert_allclose(d.attitude, np.radians([5, -2, 0]))
    assert float(d.height) == pytest.approx(2.5)
    np.testing.assert_allclose(d.velocity, [0, 0.1, 0])
    np.testing.assert_allclose(d.omega_cmd, [22 * 2 * np.pi / 60] * 4)
    np.testing.assert_allclose(d.omega0, 0.5 * np.asarray(d.omega_cmd))  # scaled with rpm
    np.testing.assert_allclose(np.linalg.norm(d.rotor_pos[:, :2], axis=1), [10.0] * 4)
    np.testing.assert_allclose(d.rotor_pos[:, 2], base.rotor_pos[:, 2])
    np.testing.assert_allclose(np.sign(d.rotor_pos[:, :2]), np.sign(base.rotor_pos[:, :2]))


def test_plots_on_synthetic_results(tmp_path):
    """1-D curves with Floquet panels, a 2-D map and thumbnails, from numpy arrays alone."""
    x = np.linspace(-5, 5, 11)
    eig = (1 + 0.001 * x[:, None] * np.array([1, 0.5, -0.2])) * np.exp(1j * 0.1)
    mu = np.stack([0.95 + 0.01 * x, 0.8 + 0 * x], axis=1).astype(complex)
    p = plots_sweep.eigen_curves(x, eig, tmp_path / "a.png", xlabel="dihedral (deg)",
                                 status=np.array([0, 1, 2, 3] + [0] * 7), mu_fl=mu,
                                 dt_sample=0.05, period=1.5)
    rho = 1 + 0.01 * (x[:, None] + np.linspace(-3, 3, 7)[None, :])
    rho[2, 3] = np.nan
    q = plots_sweep.stability_map(x, np.linspace(-1, 1, 7), rho, tmp_path / "b.png",
                                  status=np.where(np.isnan(rho), 3, 0))
    t = np.linspace(0, 10, 20)
    pos = np.random.default_rng(0).normal(size=(5, 20, 3))
    r = plots_sweep.thumbnails(t, pos, pos * 0.01, [f"c{i}" for i in range(5)],
                               tmp_path / "c.png")
    for f in (p, q, r):
        assert f.stat().st_size > 5000


def test_plots_do_not_import_jax():
    code = "import sys, hphjax.io.plots_sweep; assert 'jax' not in sys.modules, 'jax imported'"
    r = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr


# --------------------------------------------------------------------------- compiled


@pytest.fixture(scope="module")
def vehicle():
    return config.load_vehicle(preset="gamera", overrides=SETS)


@pytest.fixture(scope="module")
def sim(vehicle):
    return rollout.make_simulator(vehicle)


@pytest.fixture(scope="module")
def evaluator(sim):
    """The reference's compiled stages (2 cells per device), built once for the tests that
    evaluate cells directly: one trace, the programs from the reference's compile."""
    return sweep.make_evaluator(sim, sweep.make_grid(GRID), ANALYSIS, batch=2)


@pytest.fixture(scope="module")
def reference(vehicle, tmp_path_factory):
    """The uninterrupted, unsharded run: one device, 2 cells per device and per chunk."""
    out = tmp_path_factory.mktemp("ref")
    events = []
    res = sweep.run_sweep(vehicle, sweep.make_grid(GRID), out, ANALYSIS, batch=2, chunk_size=2,
                          progress=events.append)
    return res, out, events


def test_reference_store_layout(reference, vehicle):
    res, out, events = reference
    a, m = res.arrays, res.meta
    assert m["dims"] == ["dihedral_deg", "carrier_z_m"] and m["shape"] == [3, 2]
    assert a["rho_id"].shape == (3, 2) and a["eig_id"].shape == (3, 2, 3)
    assert a["thumb_pos"].shape == (3, 2, 20, 3) and a["coord:thumb_time"].shape == (20,)
    assert m["fields"]["eig_id"]["dims"] == ["dihedral_deg", "carrier_z_m", "mode"]
    np.testing.assert_array_equal(a["coord:dihedral_deg"], [-4, 0, 4])
    assert len(list((out / "chunks").glob("chunk_*.done"))) == 3
    man = sweep.read_manifest(out / "zarr.json")
    assert man["vehicle"] == config.to_dict(vehicle) or \
        json.loads(json.dumps(config.to_dict(vehicle))) == man["vehicle"]
    assert "jax" in man["versions"] and "git_revision" in man
    assert man["identification"]["inputs"][0].startswith("torque[0]")
    # thesis case: every cell drifts out of the 10 m box but is identified, finite
    assert set(np.unique(a["status"])) <= {sweep.OK, sweep.LEFT_BOX}
    assert np.all(np.isfinite(a["rho_id"])) and np.all(a["identified"])
    assert np.all(a["finite"]) and not np.any(a["runaway"])
    # progress: a start event and one event per chunk with rate and ETA
    assert events[0]["event"] == "start" and events[0]["cells_total"] == 6
    assert [e["cells_done"] for e in events[1:]] == [2, 4, 6]
    assert all(np.isfinite(e["cells_per_s"]) for e in events[1:])
    assert events[-1]["eta_s"] == 0
    # reload from disk: the same arrays
    _assert_same(sweep.load(out).arrays, a)


def test_plot_command(reference, tmp_path, capsys):
    """`hphjax plot DIR`: the 2-D map and the thumbnails of chosen cells, from the store."""
    _, out, _ = reference
    rc = cli_mod.main(["plot", str(out), "--cells", "0,3,5", "--out", str(tmp_path), "--json"])
    info = json.loads(capsys.readouterr().out)
    assert rc == 0
    names = sorted(Path(f).name for f in info["figures"])
    assert names == ["stability_map.png", "thumbnails.png"]
    assert all(Path(f).stat().st_size > 5000 for f in info["figures"])
    assert cli_mod.main(["plot", str(out), "--cells", "6"]) == 2


def test_compiles_once_and_matches_a_different_chunking(reference, evaluator):
    """Another chunking (4 + 2 cells, lanes as in the reference): one compile per stage,
    identical numbers."""
    res, _, _ = reference
    ev = evaluator
    vals = sweep.make_grid(GRID).cell_values()
    parts = [ev.evaluate(vals[0:4]), ev.evaluate(vals[4:6])]
    assert ev.stage1()._cache_size() == 1 and ev.stage2()._cache_size() == 1
    flat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    ref = {k: v.reshape((6,) + v.shape[2:]) for k, v in res.arrays.items()
           if not k.startswith("coord:")}
    _assert_same(flat, ref)


def test_bad_cell_does_not_contaminate(evaluator):
    """A NaN design in one lane: that cell is 'diverged' with NaN results; the other lane's
    numbers are bit for bit those of a batch without the bad cell."""
    ev = evaluator  # cells (dihedral_deg, carrier_z_m)
    good = ev.evaluate(np.array([[0.0, 0.5], [2.0, 0.5]]))
    bad = ev.evaluate(np.array([[0.0, 0.5], [np.nan, 0.5]]))
    assert bad["status"][1] == sweep.DIVERGED and not bad["finite"][1]
    assert np.isnan(bad["rho_id"][1]) and not bad["identified"][1]
    assert np.all(np.isnan(bad["thumb_pos"][1])) and np.isnan(bad["steady_height_m"][1])
    for k in good:
        np.testing.assert_array_equal(bad[k][0], good[k][0], err_msg=k)
    assert good["status"][0] in (sweep.OK, sweep.LEFT_BOX)


def test_below_ground_counts_as_leaving_the_box(reference, sim):
    """Ground contact off (the thesis set-up): a rotor speed too low to hover lets the
    carrier fall through the ground plane; that cell is flagged, the hovering one (level
    start: its spin-up drop bottoms out at about 0.4 m) is not."""
    a = reference[0].arrays
    np.testing.assert_array_equal(a["below_ground"], a["min_height_m"] < 0.0)
    ev = sweep.make_evaluator(sim, sweep.make_grid(["rpm=10,20", "roll_deg=0"]), ANALYSIS,
                              batch=2)
    res = ev.evaluate(np.array([[10.0, 0.0], [20.0, 0.0]]))
    np.testing.assert_array_equal(res["below_ground"], res["min_height_m"] < 0.0)
    assert res["below_ground"][0] and res["min_height_m"][0] < 0.0
    assert res["status"][0] == sweep.LEFT_BOX and res["finite"][0]
    assert not res["below_ground"][1] and res["min_height_m"][1] > 0.0


def test_resume_guards(reference, tmp_path):
    _, out, _ = reference
    v = config.load_vehicle(preset="gamera", overrides=SETS)
    with pytest.raises(ConfigError, match="already holds a sweep"):
        sweep.run_sweep(v, sweep.make_grid(GRID), out, ANALYSIS, batch=2, chunk_size=2)
    with pytest.raises(ConfigError, match="grid") as e:
        sweep.run_sweep(v, sweep.make_grid(["dihedral_deg=-4:4:3", "carrier_z_m=-0.5,0.6"]), out,
                        ANALYSIS, batch=2, chunk_size=2, resume=True)
    assert "\n" not in str(e.value)


# `python -m hphjax.cli` with Python's KeyboardInterrupt handler installed: a shell's
# background job (`cmd &`, as CI may run us) starts with SIGINT ignored, and Python then
# installs none, so SIGINT would be lost
_CLI_WITH_SIGINT = ("import runpy, signal, sys; "
                    "signal.signal(signal.SIGINT, signal.default_int_handler); "
                    "sys.argv[0] = 'hphjax'; runpy.run_module('hphjax.cli', run_name='__main__')")


def test_kill_and_resume_identical(reference, tmp_path):
    """SIGINT, then SIGKILL, part-way through a CLI sweep; resume; compare with the
    uninterrupted run: identical arrays, every cell present once, no chunk recomputed."""
    res, _, _ = reference
    out = tmp_path / "killed"
    args = ["sweep", *CLI_ARGS, "--out", str(out), "--batch", "2", "--chunk", "2",
            "--host-devices", "1"]
    env = {**ENV, "HPHJAX_SWEEP_THROTTLE_S": "1.0"}
    mtimes = {}
    for sig, resume in ((signal.SIGINT, []), (signal.SIGKILL, ["--resume"])):
        p = subprocess.Popen([sys.executable, "-c", _CLI_WITH_SIGINT, *args, *resume],
                             env=env, cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        want = len(mtimes) + 1
        t0 = time.monotonic()
        while len(list((out / "chunks").glob("chunk_*.done"))) < want:
            assert p.poll() is None, p.communicate()
            assert time.monotonic() - t0 < 300
            time.sleep(0.05)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
        assert p.returncode == (130 if sig == signal.SIGINT else -signal.SIGKILL), err
        done = sorted((out / "chunks").glob("chunk_*.done"))
        assert want <= len(done) < 3, "the sweep finished before it was interrupted"
        for f in done:
            mtimes.setdefault(f.name, f.stat().st_mtime_ns)
    r = cli(*args, "--resume", env=ENV)
    assert r.returncode == 0, r.stderr
    for name, t in mtimes.items():  # finished chunks were kept, not recomputed
        assert (out / "chunks" / name).stat().st_mtime_ns == t
    assert "the rest already done" in r.stderr
    resumed = sweep.load(out)
    _assert_same(resumed.arrays, res.arrays)
    assert json.loads(r.stdout)["n_cells"] == 6
    assert resumed.meta["timing"]["resumed"] is True
    assert resumed.meta["timing"]["cells_computed"] == 6 - 2 * len(mtimes)


def test_sharded_equals_unsharded(reference, tmp_path):
    """4 forced host devices, 2 cells per device (one chunk of 6, padded to 8): the
    same numbers, bit for bit, as the 1-device run."""
    res, _, _ = reference
    out = tmp_path / "sharded"
    r = cli("sweep", *CLI_ARGS, "--out", str(out), "--batch", "2", "--host-devices", "4")
    assert r.returncode == 0, r.stderr
    assert "2 per device x 4 devices" in r.stderr
    sharded = sweep.load(out)
    assert sharded.meta["chunk_size"] == 6 and sharded.meta["timing"]["local_devices"] == 4
    _assert_same(sharded.arrays, res.arrays)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_jax_distributed(reference, tmp_path):
    """Two local processes joined by jax.distributed.initialize on 127.0.0.1 run one sweep
    together (each its own chunks); process 0 assembles the same numbers."""
    res, _, _ = reference
    out = tmp_path / "multi"
    port = _free_port()
    procs = [popen_cli("sweep", *CLI_ARGS, "--out", str(out), "--batch", "2",
                       "--host-devices", "1", "--coordinator", f"127.0.0.1:{port}",
                       "--num-processes", "2", "--process-id", str(i)) for i in (0, 1)]
    outs = [p.communicate(timeout=400) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err
    assert json.loads(outs[1][0]) == {"process": 1, "done": True}
    multi = sweep.load(out)
    assert multi.meta["timing"]["processes"] == 2
    assert multi.meta["chunk_size"] == 4  # 2 cells per device x 2 devices in all
    _assert_same(multi.arrays, res.arrays)


def test_the_experiment_starts_from_the_floquet_orbit_where_both_solve_the_same(sim):
    """Each cell's orbit is solved once where the Floquet stage (Newton from the hover trim)
    and the designed experiment (records started on the orbit) both need it; a settle start
    or records from the trim keep their own start."""
    grid = sweep.make_grid(["dihedral_deg=0"])

    def shared(**kw) -> bool:
        an = dataclasses.replace(ANALYSIS, **kw)
        return sweep.make_evaluator(sim, grid, an, batch=2).shared_orbit

    on_orbit = Excitation(start="orbit")
    assert shared(floquet=sweep.FloquetOptions(), excitation=on_orbit)
    assert not shared(floquet=sweep.FloquetOptions(settle=3.0), excitation=on_orbit)
    assert not shared(floquet=sweep.FloquetOptions(), excitation=Excitation())
    assert not shared(floquet=None, excitation=on_orbit)
    assert not shared(floquet=sweep.FloquetOptions(), excitation=None)
