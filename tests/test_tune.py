"""Design tuning: the optax loop with constraints through the CLI (tune, sensitivity), the
vehicle TOML it writes, and the grid helper, on the ``shapes.TINY`` Gamera (orbits from the
hover trim, parameters dihedral_deg and pitch_scale). ``hphjax sensitivity`` is checked in
test_gradients.py, beside the gradient program it shares.

The unstable start is TINY with every rotor at -2 deg dihedral (max |mu| 1.153), given to
``hphjax tune`` as one more ``--set``. One CLI run checks both the tuner (the radius falls,
every iterate converged and feasible) and what the CLI writes. A dihedral is a design value,
so the CLI's programs are those of TINY itself, compiled before on this file's worker (the
trim start and the gradient by test_gradients.py's ``fq`` fixture, the values by the grid
test here). The CLI runs in a process of its own, as a user runs it, and loads them from the
persistent compilation cache: a fresh process traces a program as the fixture did, while a
second trace of it in one process may lower to other text (JAX's function deduplication
depends on its trace caches), which is another cache key.

Constraints at TINY's own hover: TINY trims at 3.406 m (the thesis size at 3.686 m), so the
required hover height is 2.8 m, 18 % below the trim as the 3 m prize height is at the thesis
size: feasible at the start and along the first iterates while the collective falls (3 m
binds at TINY from the fourth iterate on). TINY's trim power is 480 W (the thesis size about
500 W): the 700 W budget keeps about the same 30 % margin and stays as it is.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from cli_run import run_cli
from shapes import TINY, cli_sets

from hphjax import cli
from hphjax.optimize import gradients as G
from hphjax.optimize import tuning as tune
from hphjax.vehicle import config

# runs after test_gradients.py on its worker, whose ``fq`` fixture compiled the programs the
# tuner runs (conftest.py)
XDIST_GROUP = "floquet_gradient"
ROOT = Path(__file__).resolve().parents[1]
UNSTABLE = [*TINY, "rotors.all.dihedral_deg=-2"]
VARY = "dihedral_deg,pitch_scale"
SETTLE = 0  # the orbit from the hover trim: no settle
MIN_HOVER_M = 2.8  # 18 % below TINY's 3.406 m trim (module docstring)
MAX_POWER_W = 700.0  # TINY trims at 480 W
AGREE_TOL = 1e-10  # the same orbit to Newton's tolerance (1e-12) through every path


def test_grid_floquet_with_continuation(tiny):
    """A two-cell grid on the TINY simulator: -2 deg dihedral diverges, 0 deg is stable,
    both orbits converged; the optimum is the stable cell."""
    params = G.parse_params(VARY, tiny.sim.vehicle)
    grid = np.array([[-2.0, 1.0], [0.0, 1.0]])
    out = tune.grid_floquet(tiny.sim, tiny.design, params, grid, settle_periods=SETTLE)
    assert out["radius"].shape == (2,) and np.all(out["residual"] < 1e-9)
    assert out["radius"][0] > 1.0 > out["radius"][1]
    cons = tune.Constraints()
    assert tune.grid_optimum(grid, out, "radius", cons) == 1


def test_cli_tune_reduces_the_spectral_radius_and_writes_a_loadable_design(tiny, tmp_path):
    """hphjax tune from the unstable start, 4 iterations: the spectral radius falls, the
    dihedral rises, every iterate's orbit converges and meets the constraints; the run's
    files, and a design TOML that loads with the start's --set lines and the tuned values.

    The tuner's orbits are the public API's: its first iterate (the gradient program from
    the trim) and its final values evaluation (gradients.floquet_fn at the best iterate)
    have the multipliers and hover height of ``hphjax.floquet`` (the session's TINY
    program) at the same design values, to Newton's tolerance."""
    out = tmp_path / "tune"
    iters = 4
    argv = ["tune", "--preset", "gamera", *cli_sets(UNSTABLE), "--vary", VARY,
            "--iters", str(iters), "--lr", "1.0", "--settle-periods", str(SETTLE),
            "--min-height", str(MIN_HOVER_M), "--power-budget", str(MAX_POWER_W),
            "--bounds", "dihedral_deg=-6:6", "--out", str(out), "--json"]
    r = run_cli(*argv, timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["gradient_evaluations"] == iters and res["start_radius"] > 1.1
    assert res["final_radius"] < res["start_radius"]
    assert res["constraints"] == {"min_hover_height_m": MIN_HOVER_M, "max_power_W": MAX_POWER_W}
    for f in ("path.json", "path.csv", "design.toml", "convergence.png"):
        assert (out / f).is_file(), f
    path = json.loads((out / "path.json").read_text())
    h = path["history"]
    assert len(h) == iters
    assert h[0]["radius"] > 1.1  # unstable start
    assert h[-1]["radius"] < h[0]["radius"] - 0.05
    assert h[-1]["theta"][0] > h[0]["theta"][0]  # dihedral goes up (towards stability)
    assert all(r["orbit_ok"] for r in h) and all(r["feasible"] for r in h)
    assert path["summary"]["gradient_evaluations"] == len(h) and h[0]["residual"] < 1e-9
    # the result is the best iterate (all feasible: the lowest loss)
    assert res["best_iter"] == int(np.argmin([r["loss"] for r in h]))
    # the TOML: base preset + the start's --set lines + the tuned values, for --config
    v = config.load_vehicle(path=out / "design.toml")
    assert v.name == "gamera_tuned" and v.ground.enabled is False and v.sim.dt == 0.02
    assert v.rotors[0].n_elements == 3
    np.testing.assert_allclose([r.dihedral_deg for r in v.rotors], res["final_theta"][0],
                               rtol=1e-8)
    np.testing.assert_allclose(v.rotors[0].pitch_scale, res["final_theta"][1], rtol=1e-8)
    # the same orbits as the public API's (TINY's design with the iterate's values)
    params = G.parse_params(VARY, tiny.sim.vehicle)
    start = tiny.floquet(G.set_values(tiny.design, params, np.asarray(h[0]["theta"])))
    np.testing.assert_allclose(h[0]["abs_z"], np.sort(np.abs(start.multipliers))[::-1][:6],
                               atol=AGREE_TOL)
    np.testing.assert_allclose(h[0]["hover_z_m"], float(start.hover_z), atol=1e-9)
    final = tiny.floquet(G.set_values(tiny.design, params, np.asarray(res["final_theta"])))
    np.testing.assert_allclose(res["final_radius"], float(final.radius), atol=AGREE_TOL)


def test_loss_penalty_and_margin():
    out = {"smooth_radius": 1.0, "hover_z": 2.9, "power": 600.0}
    jac = {"smooth_radius": np.array([0.1]), "hover_z": np.array([2.0]),
           "power": np.array([50.0])}
    cons = tune.Constraints(min_hover_height=3.0, max_power=700.0)
    loss, grad, g = tune._loss(out, jac, "smooth_radius", cons, penalty=10.0, margin=0.0)
    gh = (3.0 - 2.9) / 3.0
    assert abs(g["hover_height"] - gh) < 1e-12 and g["power"] < 0
    assert abs(loss - (1.0 + 10.0 * gh**2)) < 1e-12
    np.testing.assert_allclose(grad, [0.1 + 2 * 10.0 * gh * (-2.0 / 3.0)])
    # the margin makes a barely feasible point pay
    out["hover_z"] = 3.001
    loss2, _, _ = tune._loss(out, jac, "smooth_radius", cons, penalty=10.0, margin=2e-3)
    assert loss2 > 1.0


def test_bounds_resolution():
    ps = G.parse_params(VARY, 4)
    b = tune.resolve_bounds(ps, {"dihedral_deg": (-6.0, 6.0)})
    np.testing.assert_allclose(b, [[-6.0, 6.0], [0.1, 3.0]])
    with pytest.raises(ValueError, match="below"):
        tune.resolve_bounds(ps, {"pitch_scale": (2.0, 1.0)})


@pytest.mark.parametrize("args, field", [
    (["tune", "--vary", "rpm"], "fixed period"),
    (["tune", "--vary", "wingspan"], "unknown design parameter"),
    (["tune", "--vary", "dihedral_deg", "--bounds", "dihedral_deg=3"], "--bounds"),
    (["tune", "--vary", "dihedral_deg", "--bounds", "pitch_scale=0:1"], "not in --vary"),
])
def test_cli_bad_input_one_line(args, field, capsys):
    try:
        rc = cli.main(args)
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[hphjax]")]
    assert rc == 2 and len(lines) == 1 and field in lines[0], err
