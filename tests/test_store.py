"""The sweep store cannot be fooled: chunks bound to their manifest, broken
chunks recomputed, sizes refused before anything is written, temporary files never
through a planted link, one-line errors for bad flags and broken result folders, two
runs on one --out sharing the work, and kill -9 + corruption + resume = an uninterrupted
run.

The same cheap set-up as tests/test_sweep.py (the TINY Gamera, 6 cells, 2 per chunk), so
the compiled programs come from the same persistent compile cache.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from cli_run import popen_cli, run_cli
from shapes import cli_sets
from test_sweep import ANALYSIS, CLI_ARGS, ENV, GRID, SETS, _assert_same

from hphjax import cli as cli_mod
from hphjax import sweep
from hphjax.sweep import files, store
from hphjax.vehicle import config
from hphjax.vehicle.errors import ConfigError

GRID_B = ["dihedral_deg=-2:2:3", "carrier_z_m=-0.5,0.5"]  # same names, other values


def _run(v, out, grid=GRID, resume=False, on_event=None, **kw):
    """sweep.run_sweep with the reference layout; (result, progress events, its logged lines as
    the CLI writes them on stderr).
    ``on_event``: also called with every progress event, as it happens."""
    events: list[dict] = []
    err = io.StringIO()

    def progress(e):
        events.append(e)
        if on_event:
            on_event(e)
    with contextlib.redirect_stderr(err), cli_mod._stderr_logging():  # its logged lines
        res = sweep.run_sweep(v, sweep.make_grid(grid), out, ANALYSIS, batch=2, chunk_size=2,
                              resume=resume, progress=progress, **kw)
    return res, events, err.getvalue()


def _main(argv, capsys, monkeypatch):
    """The CLI in-process with the sweep itself forbidden: (exit code, stderr lines)."""
    def boom(*a, **k):
        raise AssertionError("the sweep started")

    monkeypatch.setattr(sweep, "run", boom)
    rc = cli_mod.main(argv)
    return rc, [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def vehicle():
    return config.load_vehicle(preset="gamera", overrides=SETS)


@pytest.fixture(scope="module")
def reference(vehicle, tmp_path_factory):
    """The uninterrupted run (as in tests/test_sweep.py): 3 chunks of 2 cells."""
    out = tmp_path_factory.mktemp("ref") / "ref"
    res, _, _ = _run(vehicle, out)
    return res, out


@pytest.fixture(scope="module")
def other(vehicle, reference, tmp_path_factory):
    """Grid B run over the chunks of the reference left without their manifest (the
    group's zarr.json)."""
    out = tmp_path_factory.mktemp("orphans") / "b"
    shutil.copytree(reference[1], out)
    (out / store.MANIFEST).unlink()
    res, events, err = _run(vehicle, out, grid=GRID_B)
    return res, out, events, err


def _copy(src: Path, dst: Path, drop=()) -> Path:
    shutil.copytree(src, dst)
    for name in drop:
        (dst / name).unlink()
    return dst


def _leftovers(out: Path) -> list[str]:
    """Temporary files (ours, zarr's) and claims left in a store."""
    return sorted(p.name for p in [*out.glob("*.tmp"), *(out / "chunks").glob("*.tmp"),
                                   *(out / "chunks").glob("*.claim"), *out.rglob("*.partial")])


def _files(out: Path, k: int) -> list[Path]:
    """The data files of sweep chunk ``k`` (every field's zarr chunks)."""
    return store.chunk_files(out, k, store.read_manifest(out / store.MANIFEST))


# --------------------------------------------------------------------------- no compute


@pytest.mark.parametrize("text, needle", [
    ("dihedral_deg=1,,2", "an empty value"),
    ("dihedral_deg=1,2,", "an empty value"),
    ("dihedral_deg=,", "an empty value"),
    ("dihedral_deg=-1:1:1000000000", "N=1000000000 points; allowed N in 1..10000000"),
])
def test_grid_typos_and_huge_axes_refused(text, needle):
    """'1,,2' is not [1, 2], and an axis of 1e9 points is refused before its 7.45 GiB are
    allocated."""
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=needle) as e:
        sweep.parse_axis(text)
    assert "\n" not in str(e.value) and time.perf_counter() - t0 < 1.0


def test_n_cells_is_exact():
    g = sweep.make_grid([f"{n}=0.5:1.5:10000" for n in ("pitch_scale", "mass_scale",
                                                         "inertia_scale", "stiffness_scale",
                                                         "carrier_z_m")])
    assert g.n_cells == 10**20  # past int64, where np.prod wraps around


@pytest.mark.parametrize("flags, needle", [
    (["--chunk", "0"], "--chunk=0 is invalid: allowed >= 1"),
    (["--batch", "2", "--chunk", "3"], "--chunk=3 is invalid: allowed a multiple of --batch=2"),
    (["--batch", "1"], "--batch=1 is invalid: allowed >= 2"),
    (["--order", "0"], "--order: order=0 is invalid: allowed an integer 1..20"),
    (["--t-start", "nan"], "--t-start: t_start=nan is invalid: allowed a finite time"),
    (["--t-start", "100"], "--t-start: t_start=100.0 is invalid: allowed < sim.duration=8 s"),
    (["--thumbs", "-1"], "--thumbs: thumb_samples=-1 is invalid: allowed an integer 0..10000"),
    (["--host-devices", "0"], "--host-devices=0 is invalid: allowed 1..1024"),
    (["--floquet", "--floquet-newton", "-1"], "--floquet-newton: floquet.newton=-1 is invalid"),
    (["--analysis", "floquet.nope=1"], "--analysis: analysis option 'floquet.nope' is unknown"),
    (["--analysis", "floquet.newton=x"], "--analysis: floquet.newton='x' is invalid"),
    (["--floquet", "--analysis", "floquet.newton=-1"],
     "--analysis: floquet.newton=-1 is invalid"),
    (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "2"],
     "--process-id=2 is invalid: allowed 0..1"),
    (["--grid", "carrier_z_m=1,,2"], "grid 'carrier_z_m=1,,2' is invalid: an empty value"),
])
def test_cli_flags_one_line_before_compute(flags, needle, tmp_path, capsys, monkeypatch):
    """One line, exit 2, nothing written, the sweep never started."""
    out = tmp_path / "s"
    argv = ["sweep", "--preset", "gamera", *cli_sets(SETS),
            "--grid", "dihedral_deg=0,1", *flags, "--out", str(out)]
    rc, lines = _main(argv, capsys, monkeypatch)
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("hphjax: error: "), lines
    assert needle in lines[0], lines
    assert not out.exists()


def test_bench_host_devices_zero(capsys, monkeypatch):
    rc, lines = _main(["bench", "--preset", "gamera", "--host-devices", "0"], capsys,
                      monkeypatch)
    assert rc == 2 and lines == ["hphjax: error: --host-devices=0 is invalid: allowed "
                                 "1..1024"], lines


def test_analysis_options_checked_in_the_api(vehicle, tmp_path):
    for kw in (dict(order=0), dict(t_start=float("nan")), dict(tail=0.0),
               dict(box_half_width=float("nan")), dict(runaway_speed=float("inf")),
               dict(t_start=2.0, t_stop=1.0)):
        with pytest.raises(ConfigError, match="is invalid: allowed") as e:
            sweep.run_sweep(vehicle, sweep.make_grid(GRID), tmp_path / "x", sweep.Analysis(**kw))
        assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match=r"chunk_size=0 is invalid: allowed an integer >= 1"):
        sweep.run_sweep(vehicle, sweep.make_grid(GRID), tmp_path / "x", ANALYSIS, chunk_size=0)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("where", ["file", "below_a_file"])
def test_out_is_a_file(where, tmp_path, capsys, monkeypatch):
    """`sweep --out FILE` (or a folder below a file) is one line, exit 2."""
    f = tmp_path / "f"
    f.write_text("keep")
    out = f if where == "file" else f / "sub"
    rc, lines = _main(["sweep", "--preset", "gamera", "--grid", "dihedral_deg=0,1",
                       "--out", str(out)], capsys, monkeypatch)
    assert rc == 2 and len(lines) == 1 and f"--out {out}" in lines[0], lines
    assert ("is not a folder" if where == "file" else "is a file, not a folder") in lines[0]
    assert f.read_text() == "keep"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_read_only(tmp_path, capsys, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        rc, lines = _main(["sweep", "--preset", "gamera", "--grid", "dihedral_deg=0,1",
                           "--out", str(ro / "s")], capsys, monkeypatch)
    finally:
        ro.chmod(0o755)
    assert rc == 2 and len(lines) == 1 and "not writable" in lines[0], lines


# --------------------------------------------------------------------------- sizes


def test_grid_too_large_for_the_disk_refused_before_writing(tmp_path, capsys):
    """A 1000^3 grid (1e9 cells, about 1.2 kB per cell twice = 2.4 TB) is refused with the
    numbers, before the manifest or any folder is written and before the cell values are
    allocated."""
    out = tmp_path / "big"
    t0 = time.perf_counter()
    rc = cli_mod.main(["sweep", "--preset", "gamera", *cli_sets(SETS),
                       "--grid", "dihedral_deg=-1:1:1000", "--grid", "carrier_z_m=-1:1:1000",
                       "--grid", "pitch_scale=0.5:1.5:1000", "--t-start", "1",
                       "--host-devices", "1", "--out", str(out)])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("hphjax: err")]
    assert rc == 2 and len(lines) == 1, lines
    msg = lines[0]
    assert "grid of 1,000,000,000 cells is too large" in msg and "GiB" in msg, msg
    assert "allowed at most" in msg
    assert not out.exists()
    print(f"refused in {time.perf_counter() - t0:.1f} s: {msg}")


def test_step_too_large_for_memory_refused(vehicle, tmp_path):
    """A device step of 1e8 cells (batch=1e8: the 6 cells padded to it) cannot fit
    the memory: refused with the numbers, nothing written."""
    with pytest.raises(ConfigError) as e:
        sweep.run_sweep(vehicle, sweep.make_grid(GRID), tmp_path / "m", ANALYSIS, batch=10**8,
                        chunk_size=10**8)
    msg = str(e.value)
    assert msg.startswith("batch is too large: a device step of 100,000,000 cells") and \
        "GiB of working memory" in msg and "available: allowed at most" in msg, msg
    assert "\n" not in msg and not (tmp_path / "m").exists()


def test_capacity_numbers():
    """The arithmetic of the three limits, on made-up sizes."""
    fields = {"a": {"shape": [], "dtype": "float64"}, "b": {"shape": [20, 3], "dtype": "float64"}}
    assert store.cell_store_bytes(fields) == 8 + 8 + 480
    store.check_capacity(Path("/tmp"), 10, 2, 2, fields, 2, 1000)  # fits
    mem = store.available_memory()
    n = int(mem // (2 * 496)) + 1000  # one chunk of n cells: its results twice > memory
    with pytest.raises(ConfigError, match=rf"chunk_size={n} is invalid: a chunk of {n:,} "
                                          r"cells needs .* GiB of memory \("):
        store.check_capacity(Path("/tmp"), n, 2, n, fields, 2, 1000)
    with pytest.raises(ConfigError, match="grid of 10,000,000,000,000 cells is too large"):
        store.check_capacity(Path("/tmp"), 10**13, 2, 2, fields, 2, 1000)


# --------------------------------------------------------------------------- results folder


@pytest.mark.parametrize("damage, needle", [
    ("no_json", "zarr.json is missing"),
    ("bad_json", "zarr.json is unreadable (JSONDecodeError"),
    ("json_list", "is not a sweep's zarr.json"),
    ("truncated_chunk", "rho_id is unreadable"),
    ("empty_chunk", "rho_id is unreadable"),
])
def test_plot_broken_results_one_line(damage, needle, reference, tmp_path, capsys):
    """`hphjax plot DIR` with a broken store: one line, exit 2."""
    src = reference[1]
    d = shutil.copytree(src, tmp_path / "r")
    js = d / store.MANIFEST
    data = d / "rho_id" / "c" / "1" / "0"
    assert data.is_file()
    if damage == "no_json":
        js.unlink()
    elif damage == "bad_json":
        js.write_text(js.read_text()[:200])
    elif damage == "json_list":
        js.write_text("[1, 2]")
    elif damage == "truncated_chunk":
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    else:
        data.write_bytes(b"")
    rc = cli_mod.main(["plot", str(d), "--out", str(tmp_path / "fig")])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and needle in lines[0], lines
    assert "--resume" in lines[0]


# --------------------------------------------------------------------------- chunks


def test_reference_chunks_carry_the_store_hash(reference):
    res, out = reference
    m = store.read_manifest(out / store.MANIFEST)
    assert m["store_hash"] == store.store_hash(m) and len(m["store_hash"]) == 64
    for k in range(3):
        assert sweep.chunk_path(out, k).read_text() == m["store_hash"]
        assert store.check_chunk(out, k, m) is None
    assert _leftovers(out) == []  # no temporary or claim file left
    for name in (store.MANIFEST, "rho_id/zarr.json"):  # strict JSON: no bare NaN / Infinity
        json.loads((out / name).read_text(),
                   parse_constant=lambda c, name=name: pytest.fail(f"{name}: bare {c}"))


def test_orphan_chunks_are_not_reused(other, reference):
    """Chunks left without their manifest, under another grid with the same names and
    cell count: every chunk recomputed, a line says so. The middle
    row (dihedral 0 in both grids) is bit for bit the reference's; the others are not."""
    res, out, events, err = other
    ref = reference[0].arrays
    assert "3 chunk file(s)" in err and "have no manifest: not reused" in err, err
    assert events[0]["chunks_todo"] == 3 and res.meta["timing"]["cells_computed"] == 6
    np.testing.assert_array_equal(res.arrays["coord:dihedral_deg"], [-2, 0, 2])
    for k, a in res.arrays.items():
        if not k.startswith("coord:"):
            np.testing.assert_array_equal(a[1], ref[k][1], err_msg=k)
    assert not np.array_equal(res.arrays["thumb_euler"][0], ref["thumb_euler"][0])
    assert not np.array_equal(res.arrays["thumb_euler"][2], ref["thumb_euler"][2])


def _flip_byte(p: Path, rng=None) -> None:
    """Flip one byte of a zarr chunk file (its crc32c no longer matches)."""
    b = bytearray(p.read_bytes())
    at = len(b) // 2 if rng is None else rng.integers(len(b))
    b[at] ^= 0xFF
    p.write_bytes(bytes(b))


def test_foreign_and_broken_chunks_recomputed(vehicle, reference, other, tmp_path):
    """A chunk of another sweep (same cells, same arrays, other store hash), a truncated
    one, an empty one; then a bad CRC and a missing array. Each is recomputed with a line
    naming it (never a traceback, never '0 chunks to compute'), and the resumed arrays
    equal the reference."""
    ref, src = reference
    out = _copy(src, tmp_path / "a")
    for f, g in zip([sweep.chunk_path(other[1], 0), *_files(other[1], 0)],
                    [sweep.chunk_path(out, 0), *_files(out, 0)]):
        shutil.copy(f, g)  # chunk 0 of another sweep: its data and its marker
    c1, c2 = _files(out, 1)[0], _files(out, 2)[-1]
    c1.write_bytes(c1.read_bytes()[: c1.stat().st_size // 2])
    c2.write_bytes(b"")
    res, events, err = _run(vehicle, out, resume=True)
    assert "chunk_00000 belongs to another sweep (its store hash differs" in err, err
    assert "chunk_00001 is unreadable (" in err and "chunk_00002 is unreadable (" in err
    assert err.count("recomputing it") == 3
    assert events[0]["chunks_todo"] == 3 and res.meta["timing"]["cells_computed"] == 6
    _assert_same(res.arrays, ref.arrays)

    _flip_byte(c1)
    for f in _files(out, 2):
        if f.parts[len(out.parts)] == "rho_id":
            f.unlink()  # an array's data of chunk 2 gone
    res, events, err = _run(vehicle, out, resume=True)
    assert "chunk_00001 is unreadable (" in err and "checksum do not match" in err, err
    assert "chunk_00002 is missing arrays (rho_id)" in err, err
    assert events[0]["chunks_todo"] == 2 and res.meta["timing"]["cells_computed"] == 4
    _assert_same(res.arrays, ref.arrays)
    _assert_same(sweep.load(out).arrays, ref.arrays)
    assert _leftovers(out) == []


def test_no_write_through_planted_links(vehicle, reference, tmp_path):
    """Links planted at predictable temporary names (``NAME.tmp<pid>``), at a claim, at
    the done marker's and at the chunk data files' own names: their targets outside --out
    are untouched, the written files are regular files, nothing temporary is left."""
    ref, src = reference
    out = _copy(src, tmp_path / "l", drop=["chunks/chunk_00001.done"])
    data = _files(out, 1)
    for f in data:
        f.unlink()
    victims = []
    names = [*(str(f.relative_to(out)) for f in data[:3]), "chunks/chunk_00001.done",
             f"chunks/chunk_00001.done.tmp{os.getpid()}", f"zarr.json.tmp{os.getpid()}",
             "chunks/chunk_00001.claim"]
    for i, name in enumerate(names):
        v = tmp_path / f"victim{i}"
        v.write_text(f"precious {i}")
        (out / name).symlink_to(v)
        victims.append(v)
    res, _, err = _run(vehicle, out, resume=True)
    for i, v in enumerate(victims):
        assert v.read_text() == f"precious {i}"
    for f in [*data, sweep.chunk_path(out, 1), out / store.MANIFEST]:
        assert f.is_file() and not f.is_symlink(), f
    assert not sweep.claim_path(out, 1).is_symlink()  # the planted claim was removed
    assert res.meta["timing"]["cells_computed"] == 2
    _assert_same(res.arrays, ref.arrays)
    assert [p.name for p in out.glob("*.tmp")] == []


def test_write_tmp_is_exclusive(tmp_path, monkeypatch):
    """The temporary names are fresh (O_EXCL): two writes never share one, a planted
    file at any name is never opened, the final file has the usual permissions."""
    p = tmp_path / "x.npz"
    names = {files._write_tmp(p, data=b"a").name for _ in range(20)}
    assert len(names) == 20 and all(n.startswith("x.npz.") and n.endswith(".tmp")
                                    for n in names)
    files.atomic_write_npz(p, {"a": np.arange(3)})
    umask = os.umask(0o022)
    os.umask(umask)
    assert (p.stat().st_mode & 0o777) == (0o666 & ~umask)
    assert store.create_exclusive(tmp_path / "m.json", b"{}")
    assert not store.create_exclusive(tmp_path / "m.json", b"[]")
    assert (tmp_path / "m.json").read_bytes() == b"{}"


# --------------------------------------------------------------------------- sharing


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _claim(out: Path, k: int, pid: int) -> None:
    sweep.claim_path(out, k).write_text(json.dumps(
        {"pid": pid, "host": socket.gethostname(), "token": "t", "start": None}))


def test_claims_live_waited_for_dead_taken_over(vehicle, reference, tmp_path):
    """A chunk claimed by a live process is waited for (and a timeout is one
    line); once that process is gone its claim is taken over and the chunk computed."""
    ref, src = reference
    out = _copy(src, tmp_path / "c", drop=["chunks/chunk_00001.done"])
    sleeper = subprocess.Popen(["sleep", "120"])
    try:
        _claim(out, 1, sleeper.pid)
        with pytest.raises(ConfigError, match=rf"timed out after 1 s waiting for 1 chunk\(s\) "
                                              rf"claimed by other runs \(chunk 1: process "
                                              rf"{sleeper.pid}\)") as e:
            _run(vehicle, out, resume=True, wait_timeout=1.0)
        assert "\n" not in str(e.value)
        assert not sweep.chunk_path(out, 1).exists()

        def gone():
            sleeper.kill()
            sleeper.wait()

        # the claim holder goes 4 s after the run starts waiting for it (not after the call:
        # the run traces its programs first, seconds on a busy machine)
        t = threading.Timer(4.0, gone)

        def on_event(e):
            if e["event"] == "waiting":
                t.start()
        t0 = time.monotonic()
        res, events, err = _run(vehicle, out, resume=True, on_event=on_event)
        t.join()
        assert time.monotonic() - t0 >= 4.0
        assert [e["chunks"] for e in events if e["event"] == "waiting"] == [[1]]
    finally:
        sleeper.kill()
        sleeper.wait()
    assert f"waiting for 1 chunk(s) claimed by other runs on {out} (chunk 1: process " \
           f"{sleeper.pid})" in err, err
    assert f"chunk 1: the claim of process {sleeper.pid} (no longer running) is taken over" \
        in err, err
    assert res.meta["timing"]["cells_computed"] == 2
    _assert_same(res.arrays, ref.arrays)
    # a dead process's claim: taken over at once
    out2 = _copy(src, tmp_path / "d", drop=["chunks/chunk_00002.done"])
    dead = _dead_pid()
    _claim(out2, 2, dead)
    res, _, err = _run(vehicle, out2, resume=True)
    assert "waiting" not in err and res.meta["timing"]["cells_computed"] == 2
    _assert_same(res.arrays, ref.arrays)
    assert _leftovers(out) == [] and _leftovers(out2) == []


def _popen(args, env):
    return popen_cli(*args, env=env)


def test_two_identical_sweeps_share_the_work(reference, tmp_path):
    """Two identical CLI sweeps started together on one --out: every chunk is
    computed once in all (the claims), both finish with the reference's arrays."""
    out = tmp_path / "shared"
    args = ["sweep", *CLI_ARGS, "--out", str(out), "--batch", "2", "--chunk", "2",
            "--host-devices", "1", "--resume"]
    env = {**ENV, "HPHJAX_SWEEP_THROTTLE_S": "1.0"}
    procs = [_popen(args, env) for _ in range(2)]
    outs = [p.communicate(timeout=400) for p in procs]
    for p, (_, e) in zip(procs, outs):
        assert p.returncode == 0, e
    # (from the JSON document on: an import may print a line on stdout before it)
    computed = [json.loads(o[o.index("\n{") + 1 if not o.startswith("{") else 0:])
                ["timing"]["cells_computed"] for o, _ in outs]
    assert sum(computed) == 6, (computed, [e for _, e in outs])
    _assert_same(sweep.load(out).arrays, reference[0].arrays)
    assert _leftovers(out) == []
    print(f"cells computed by each run: {computed}")


# --------------------------------------------------------------------------- faults


def test_kill9_at_random_points_corrupt_resume(reference, tmp_path):
    """The fault test: SIGKILL a CLI sweep at random points (during start-up and compile,
    after the manifest, between and during chunk writes), corrupt a random chunk in a
    random way, resume: every array equals the uninterrupted run's, the corruption is
    reported, nothing temporary is left."""
    rng = np.random.default_rng(int(os.environ.get("HPHJAX_FAULT_SEED", "12")))
    out = tmp_path / "fault"
    args = ["sweep", *CLI_ARGS, "--out", str(out), "--batch", "2", "--chunk", "2",
            "--host-devices", "1", "--resume"]
    env = {**ENV, "HPHJAX_SWEEP_THROTTLE_S": "0.5"}
    chunks = lambda: sorted((out / "chunks").glob("chunk_*.done"))  # noqa: E731
    log = []
    for rnd, (wait_for, delay) in enumerate([("start", (1.0, 12.0)), ("manifest", (0.0, 2.0)),
                                             ("chunk", (0.0, 1.0))]):
        p = _popen(args, env)
        t0 = time.monotonic()
        while True:
            ready = {"start": True, "manifest": (out / store.MANIFEST).exists(),
                     "chunk": len(chunks()) > 0}[wait_for]
            if ready or p.poll() is not None:
                break
            assert time.monotonic() - t0 < 300
            time.sleep(0.02)
        time.sleep(rng.uniform(*delay))
        finished = p.poll() is not None
        p.send_signal(signal.SIGKILL)
        _, err = p.communicate(timeout=60)
        assert finished or p.returncode == -signal.SIGKILL, err
        assert "Traceback" not in err, err
        log.append((rnd, round(time.monotonic() - t0, 2), len(chunks()), finished))
    assert chunks(), log
    k = int(chunks()[rng.integers(len(chunks()))].stem.split("_")[1])
    files = _files(out, k)
    victim = files[rng.integers(len(files))]  # one data file of done chunk k
    how = ["truncate", "flip", "empty"][rng.integers(3)]
    if how == "truncate":
        victim.write_bytes(victim.read_bytes()[: rng.integers(1, victim.stat().st_size)])
    elif how == "flip":
        _flip_byte(victim, rng)
    else:
        victim.write_bytes(b"")
    r = run_cli(*args, timeout=400)
    assert r.returncode == 0, r.stderr
    assert f"chunk_{k:05d} is unreadable (" in r.stderr and "recomputing it" in r.stderr, \
        (how, r.stderr)
    resumed = sweep.load(out)
    _assert_same(resumed.arrays, reference[0].arrays)
    assert resumed.meta["n_cells"] == 6 and len(chunks()) == 3
    assert _leftovers(out) == [], _leftovers(out)
    print(f"kill rounds (round, s after start, chunks on disk, finished): {log}; "
          f"corrupted {victim.relative_to(out)} ({how})")
