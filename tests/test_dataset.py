"""A sweep's store as an `xarray.Dataset`: ``xr.open_zarr`` without hphjax gives what
`hphjax.load_sweep` gives, labels and units included; ``.sel`` agrees with the CLI's cell
table; xarray's own ``.plot`` draws it; the netCDF export round-trips; an unfinished store
is masked. Synthetic cell values written through the store's own chunk writer (no JAX)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import xarray as xr

import hphjax
from hphjax import cli as cli_mod
from hphjax import sweep
from hphjax.analysis.verdicts import FLOQUET_VERDICT, STATUS
from hphjax.io.results import dumps
from hphjax.sweep import store
from hphjax.vehicle import config
from hphjax.vehicle.errors import ConfigError

FIELDS = {"status": ([], "int8"), "stable_id": ([], "bool"), "identified": ([], "bool"),
          "rho_id": ([], "float64"), "sigma_id": ([], "float64"),
          "eig_id": ([3], "complex128"), "steady_height_m": ([], "float64"),
          "max_drift_m": ([], "float64"), "order_xid": ([], "int64"),
          "thumb_pos": ([4, 3], "float64"), "thumb_euler": ([4, 3], "float64")}


def synthetic_store(out, grid_specs, chunk_size=2, sampling="factorial", n_samples=None,
                    chunks=None, seed=0):
    """A store of ``grid_specs`` with random cell values, chunk by chunk as a sweep writes
    it (``chunks``: only those chunks, the others left unfinished)."""
    grid = sweep.make_grid(grid_specs, sampling=sampling, n_samples=n_samples)
    n = grid.n_cells
    m = {"format": store.FORMAT, "grid": grid.to_dict(), "vehicle": {"name": "synthetic",
                                                                     "sim": {"dt": 0.02}},
         "analysis": {"order": 3}, "batch": 2, "chunk_size": chunk_size, "n_cells": n,
         "n_chunks": -(-n // chunk_size), "dtype": "float64",
         "fields": {k: {"shape": s, "dtype": t} for k, (s, t) in FIELDS.items()},
         "status_codes": {str(k): s for k, s in STATUS.items()},
         "floquet_verdict_codes": {str(k): s for k, s in FLOQUET_VERDICT.items()},
         "floquet_steps": None, "dt_sample": 0.04, "thumb_time": [0.0, 1.0, 2.0, 3.0],
         "identification": {"inputs": []}, "versions": {"numpy": np.__version__},
         "git_revision": None, "run": {}}
    out.mkdir(parents=True)
    (out / "chunks").mkdir()
    assert store.create_exclusive(out / store.MANIFEST, dumps(
        {"zarr_format": 3, "node_type": "group",
         "attributes": store.group_attrs(m)}).encode())
    arrays = store.ensure_arrays(out, m)
    rng = np.random.default_rng(seed)
    digest = store.store_hash(m)
    for k in range(m["n_chunks"]) if chunks is None else chunks:
        c = min(chunk_size, n - k * chunk_size)
        res = {}
        for name, (shape, dtype) in FIELDS.items():
            x = rng.normal(size=(c, *shape))
            if dtype == "complex128":
                x = x + 1j * rng.normal(size=(c, *shape))
            elif dtype == "bool":
                x = x > 0
            elif dtype.startswith("int"):
                x = rng.integers(0, 3, size=(c, *shape))
            res[name] = x.astype(dtype)
        res["rho_id"] = np.abs(res["rho_id"])
        store.write_chunk(out, k, m, arrays, res, digest)
    if chunks is None:
        sweep.finish(out, {"device": "cpu", "wall_s": 0.0})
    return m


@pytest.fixture(scope="module")
def map2d(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "map"
    synthetic_store(out, ["dihedral_deg=-4:4:3", "carrier_z_m=-0.5,0.5"])
    return out


def test_open_zarr_equals_load_sweep(map2d):
    """Plain xarray (no hphjax) reads the same Dataset, attributes included, without a
    warning (consolidated metadata)."""
    ds = hphjax.load_sweep(map2d)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        raw = xr.open_zarr(map2d).load()
    xr.testing.assert_identical(raw.drop_attrs(), ds.drop_attrs())
    assert {k: v for k, v in ds.attrs.items() if k != "cells_done"} == raw.attrs
    assert dict(ds.sizes) == {"dihedral_deg": 3, "carrier_z_m": 2, "mode": 3,
                              "thumb_time": 4, "xyz": 3, "rpy": 3}
    np.testing.assert_array_equal(ds["dihedral_deg"], [-4, 0, 4])
    assert ds["dihedral_deg"].attrs["units"] == "deg"
    assert ds["thumb_time"].attrs["units"] == "s"
    assert ds["eig_id"].dims == ("dihedral_deg", "carrier_z_m", "mode")
    for name, v in ds.data_vars.items():
        assert v.attrs["units"] and v.attrs["description"], name
    assert ds["status"].dtype == np.int8 and ds["stable_id"].dtype == bool
    assert ds.attrs["cells_done"] == 6 and ds.attrs["device"] == "cpu"
    assert 'name = "synthetic"' in ds.attrs["vehicle_toml"]
    assert json.loads(ds.attrs["grid"])["dims"] == ["dihedral_deg", "carrier_z_m"]
    res = sweep.load(map2d)
    for name in FIELDS:
        np.testing.assert_array_equal(ds[name].values, res.arrays[name], err_msg=name)


def test_sel_nearest_equals_the_cli_cell_table(map2d, capsys):
    """``ds.sel(dihedral_deg=..., carrier_z_m=..., method="nearest")`` is the cell the
    CLI's --json cell table lists at those coordinates."""
    assert cli_mod.main(["plot", str(map2d), "--out", str(map2d / "fig"), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["cells"]
    assert len(rows) == 6
    ds = hphjax.load_sweep(map2d)
    for row in rows:
        cell = ds.sel(dihedral_deg=row["dihedral_deg"] + 0.3,
                      carrier_z_m=row["carrier_z_m"] - 0.1, method="nearest")
        assert float(cell["rho_id"]) == row["rho_id"]
        assert float(cell["steady_height_m"]) == row["steady_height_m"]
        assert STATUS[int(cell["status"])] == row["status"]


def test_xarray_plot_writes_a_file(map2d, tmp_path):
    ds = hphjax.load_sweep(map2d)
    artist = ds["rho_id"].plot()
    f = tmp_path / "rho_id.png"
    artist.figure.savefig(f)
    assert f.stat().st_size > 1000


def test_netcdf_export_round_trips(map2d, tmp_path, capsys):
    f = tmp_path / "map.nc"
    assert cli_mod.main(["export", str(map2d), "--netcdf", str(f), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["netcdf"] == str(f)
    ds = hphjax.load_sweep(map2d)
    back = sweep.dataset.from_netcdf(f)
    xr.testing.assert_equal(back, ds)
    assert back["eig_id"].dtype == np.complex128
    assert back["stable_id"].dtype == bool
    assert back.attrs["vehicle_toml"] == ds.attrs["vehicle_toml"]
    assert back["rho_id"].attrs["units"] == ds["rho_id"].attrs["units"]


def test_export_errors_are_one_line(map2d, tmp_path, capsys, monkeypatch):
    rc = cli_mod.main(["export", str(tmp_path / "none"), "--netcdf", str(tmp_path / "x.nc")])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "is invalid" in lines[0], lines
    real = sweep.dataset.importlib.util.find_spec
    monkeypatch.setattr(sweep.dataset.importlib.util, "find_spec",
                        lambda name, *a: None if name == "scipy" else real(name, *a))
    rc = cli_mod.main(["export", str(map2d), "--netcdf", str(tmp_path / "x.nc")])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "scipy" in lines[0], lines
    assert not (tmp_path / "x.nc").exists()


def test_sampled_grid_has_a_cell_dim(tmp_path):
    out = tmp_path / "lhs"
    synthetic_store(out, ["dihedral_deg=-4:4:3", "carrier_z_m=-0.5,0.5"], chunk_size=2,
                    sampling="lhs", n_samples=5)
    ds = hphjax.load_sweep(out)
    assert ds["rho_id"].dims == ("cell",) and ds.sizes["cell"] == 5
    assert set(ds.coords) >= {"dihedral_deg", "carrier_z_m", "thumb_time"}
    assert ds["dihedral_deg"].dims == ("cell",)
    xr.testing.assert_identical(xr.open_zarr(out).load().drop_attrs(), ds.drop_attrs())


def test_unfinished_chunks_are_masked(tmp_path):
    """Chunks without their done marker read as missing (their data may be partly
    written): NaN, False, -1; sweep.load refuses the unfinished store in one line."""
    out = tmp_path / "part"
    synthetic_store(out, ["dihedral_deg=-4:4:3", "carrier_z_m=-0.5,0.5"], chunks=[0, 2])
    ds = hphjax.load_sweep(out)
    assert ds.attrs["cells_done"] == 4
    assert np.isnan(ds["rho_id"].values[1]).all() and np.isfinite(ds["rho_id"].values[0]).all()
    assert (ds["status"].values[1] == -1).all() and not ds["stable_id"].values[1].any()
    assert np.isnan(ds["eig_id"].values[1]).all()
    with pytest.raises(ConfigError, match="the sweep is not finished"):
        sweep.load(out)


def test_a_store_of_the_earlier_npz_format_is_named(tmp_path, capsys):
    """A folder written by the .npz store: one line naming the format, exit 2."""
    d = tmp_path / "old"
    d.mkdir()
    np.savez(d / "results.npz", status=np.zeros(2, np.int8))
    (d / "results.json").write_text("{}")
    rc = cli_mod.main(["plot", str(d), "--out", str(tmp_path / "fig")])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "earlier .npz format" in lines[0], lines


def test_a_sweep_into_a_store_of_the_earlier_npz_format_is_refused(tmp_path):
    d = tmp_path / "old"
    (d / "chunks").mkdir(parents=True)
    (d / "manifest.json").write_text("{}")
    v = config.load_vehicle(preset="gamera")
    with pytest.raises(ConfigError, match=r"earlier \.npz format") as e:
        sweep.run_sweep(v, sweep.make_grid(["dihedral_deg=0,1"]), d, resume=True)
    assert "\n" not in str(e.value) and sorted(p.name for p in d.iterdir()) == [
        "chunks", "manifest.json"]
