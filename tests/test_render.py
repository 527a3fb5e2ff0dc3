"""``hphjax render``: offscreen picture and animation (MuJoCo renderer, EGL or OSMesa)."""

from __future__ import annotations

import numpy as np
import pytest

from hphjax import cli
from hphjax.cli import render as cli_render
from hphjax.io import results
from hphjax.vehicle import config

W, H = 160, 120


@pytest.fixture(scope="module")
def camera():
    v = config.load_vehicle("gamera")
    m = cli_render.render_model(v)
    try:
        cam = cli_render.Camera(m, cli_render.vehicle_extent(v), W, H)
    except cli_render.RenderUnavailable as err:
        pytest.skip(f"no offscreen OpenGL on this machine ({err}); apt-get install libegl1 "
                    "libgl1-mesa-dri (or libosmesa6 and MUJOCO_GL=osmesa)")
    yield v, m, cam
    cam.close()


def test_picture_is_not_blank_and_shows_the_vehicle(camera):
    v, m, cam = camera
    img = cam.frame(m.qpos0)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert img.std() > 10  # not a flat colour
    # the blades (light grey-blue, rgba 0.85 0.85 0.95) stand out from the green floor
    blade = (img[..., 2].astype(int) - img[..., 1].astype(int) > 5) & (img.mean(-1) > 120)
    assert blade.sum() > 30, blade.sum()
    # the vehicle is framed: blade pixels reach both halves of the picture
    cols = np.nonzero(blade.any(0))[0]
    assert cols.min() < W // 2 < cols.max()


def test_render_cli_writes_picture_and_gif(tmp_path, camera):
    """A fake 3-sample trajectory (the vehicle climbing 1 m) animates to a 3-frame GIF."""
    v, m, _ = camera
    qpos = np.tile(m.qpos0, (3, 1))
    qpos[:, 2] += np.array([0.0, 0.5, 1.0])
    res = tmp_path / "sim"
    results.save(res / "trajectory", {"qpos": qpos, "time": np.array([0.0, 0.05, 0.1])},
                 {"vehicle": config.to_dict(v)})
    out = tmp_path / "render"
    rc = cli.main(["render", "--results", str(res), "--out", str(out), "--width", str(W),
                   "--height", str(H), "--anim-width", "120", "--json"])
    assert rc == 0
    from PIL import Image

    png = Image.open(out / cli_render.PICTURE)  # a fixed name, never the vehicle name
    assert png.size == (W, H) and np.asarray(png).std() > 10
    gif = Image.open(out / "flight.gif")
    assert gif.n_frames == 3 and gif.size[0] == 120


def test_render_cli_rejects_a_mismatched_trajectory(tmp_path, capsys, camera):
    res = tmp_path / "sim"
    results.save(res / "trajectory", {"qpos": np.zeros((2, 5))}, {})
    rc = cli.main(["render", "--preset", "gamera", "--results", str(res), "--out",
                   str(tmp_path / "r"), "--width", str(W), "--height", str(H)])
    assert rc == 2
    assert "qpos" in capsys.readouterr().err


def test_render_is_registered():
    assert "hphjax.cli.parsers.render" in cli.PARSERS
    p = cli.build_parser()
    args = p.parse_args(["render", "--preset", "gamera", "--json"])
    assert cli.command(args) is cli_render.cmd_render and args.json


def test_render_file_names_never_come_from_the_vehicle_name(tmp_path, capsys, camera):
    """The picture was once named after the vehicle (``name="../../x"`` or an
    absolute name wrote outside --out). Names are fixed; path-like names are refused."""
    out = tmp_path / "deep" / "render"
    rc = cli.main(["render", "--set", 'name="Someone else (v2)"', "--out", str(out),
                   "--width", str(W), "--height", str(H)])
    first = capsys.readouterr()
    assert rc == 0, first.err
    assert sorted(p.name for p in out.iterdir()) == [cli_render.PICTURE]
    for name in ("../../x", str(tmp_path / "abs")):
        rc = cli.main(["render", "--set", f'name="{name}"', "--out", str(out), "--width",
                       str(W), "--height", str(H)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith("hphjax: error: name="), err
    assert sorted(p.name for p in out.iterdir()) == [cli_render.PICTURE]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep"]


def test_render_results_that_cannot_be_read_give_one_line(tmp_path, capsys):
    res = tmp_path / "sim"
    res.mkdir()
    (res / "trajectory.npz").write_bytes(b"PK\x03\x04 truncated")
    rc = cli.main(["render", "--results", str(res), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--results=" in err[0] and "readable" in err[0], err
