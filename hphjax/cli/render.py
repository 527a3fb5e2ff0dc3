"""``hphjax render``: an offscreen picture of a vehicle and, with ``--results``, an animation.

MuJoCo's OpenGL renderer without a window: EGL (``MUJOCO_GL=egl``, GPU or Mesa's software
EGL) or OSMesa (``MUJOCO_GL=osmesa``). ``MUJOCO_GL`` picks the backend; unset, EGL is tried
first and then OSMesa. Debian packages: ``libegl1 libgl1-mesa-dri`` (EGL) or ``libosmesa6``
(OSMesa); PyOpenGL comes with the ``mujoco`` wheel's dependencies.

The picture uses a render-only copy of the vehicle's MJCF (`hphjax.model.model.build_spec`) with a
larger, checkered ground plane so that drift is visible; the generalized coordinates are the
simulator's (same nq), so ``trajectory.npz`` (``qpos`` (S, nq), ``time`` (S,)) from
``hphjax simulate`` replays directly. The camera looks at the vehicle's centre of mass from
an oblique angle at a distance that frames the whole vehicle (hubs + rotor radius).
Parser: `hphjax.cli.parsers.render`.
"""

from __future__ import annotations

import gc
import importlib
import math
import os
import sys
import warnings
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from PIL import Image

from hphjax.cli.options import load_vehicle, progress
from hphjax.io import results
from hphjax.model import model
from hphjax.vehicle import config
from hphjax.vehicle.checks import ensure
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse

    from hphjax.vehicle.schema import Vehicle

BACKENDS = ("egl", "osmesa")


class RenderUnavailable(RuntimeError):
    """No OpenGL backend could create an offscreen context."""


def gl_context(width: int, height: int) -> tuple[Any, str]:
    """An offscreen OpenGL context (made current) and the backend's name.

    Uses ``MUJOCO_GL`` first if set to egl/osmesa/glfw, then EGL and OSMesa. (PyOpenGL fixes
    its platform at first import: after a failed EGL start in the same process OSMesa may fail
    too; set ``MUJOCO_GL=osmesa`` where EGL is absent.) Raises `RenderUnavailable` naming
    each failure.
    """
    env = os.environ.get("MUJOCO_GL", "").lower().strip()
    order = ((env,) if env in (*BACKENDS, "glfw") else ()) + tuple(b for b in BACKENDS
                                                                   if b != env)
    errors = []
    prev_hook = sys.unraisablehook

    def quiet(u: sys.UnraisableHookArgs) -> None:
        # a half-built backend GLContext fails again in its __del__
        if "GLContext.__del__" not in repr(getattr(u, "object", "")):
            prev_hook(u)

    sys.unraisablehook = quiet
    try:
        for name in order:
            if name == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    mod = importlib.import_module(f"mujoco.{name}")
                    ctx = mod.GLContext(width, height)
                    ctx.make_current()
                # GLFW reports a missing display as warnings and returns a dead context
                bad = [str(w.message) for w in caught
                       if "GLFWError" in type(w.message).__name__]
                if bad:
                    ctx.free()
                    raise RuntimeError(bad[0])
                return ctx, name
            except Exception as err:  # noqa: BLE001 - report every backend's reason
                errors.append(f"{name}: {type(err).__name__}: {err}")
    finally:
        gc.collect()
        sys.unraisablehook = prev_hook
    raise RenderUnavailable("no offscreen OpenGL backend: " + "; ".join(errors)
                            + " (install libegl1 libgl1-mesa-dri, or libosmesa6 with "
                              "MUJOCO_GL=osmesa)")


def keep_caches_in(out: Path) -> None:
    """Mesa's shader cache under ``out/.cache`` (else it is written under the home folder,
    outside ``--out``); a cache folder the user set is kept."""
    cache = str(Path(out).absolute() / ".cache")
    for var in ("MESA_SHADER_CACHE_DIR", "MESA_GLSL_CACHE_DIR"):
        os.environ.setdefault(var, cache)


def render_model(v: Vehicle) -> mujoco.MjModel:
    """A render-only MjModel of vehicle ``v``: the simulator's MJCF + a large checkered floor."""
    spec, _ = model.build_spec(v)
    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                           rgb1=[0.62, 0.72, 0.60], rgb2=[0.50, 0.60, 0.48])
    # texuniform: texrepeat per metre; the checker texture holds 2 x 2 squares -> 2.5 m squares
    mat = spec.add_material(name="grid", texrepeat=[0.2, 0.2], texuniform=True,
                            reflectance=0.0)
    mat.textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = tex.name
    for g in spec.worldbody.geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_PLANE:
            g.size = [400.0, 400.0, 0.1]
            g.material = "grid"
            g.rgba = [1, 1, 1, 1]
    spec.worldbody.add_light(pos=[30, -30, 60], dir=[-0.4, 0.4, -1], diffuse=[0.5, 0.5, 0.5],
                             type=int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL))
    spec.visual.map.zfar = 500.0
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    return model.compile_spec(spec)


def vehicle_extent(v: Vehicle) -> float:
    """Radius of the vehicle seen from its centre, m: max hub distance + rotor radius."""
    return max(math.hypot(r.position[0], r.position[1]) + r.radius for r in v.rotors)


class Camera:
    """An offscreen renderer of one MjModel: ``frame(qpos, time=None) -> (H, W, 3) uint8``."""

    def __init__(self, m: mujoco.MjModel, extent: float, width: int = 960, height: int = 720,
                 azimuth: float = 135.0, elevation: float = -30.0) -> None:
        self.mujoco = mujoco
        self.m = m
        self.d = mujoco.MjData(m)
        self.ctx, self.backend = gl_context(width, height)
        self.width, self.height = width, height
        self.scene = mujoco.MjvScene(m, maxgeom=10_000)
        try:
            self.con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        except mujoco.FatalError as err:  # e.g. MUJOCO_GL=glfw without a display
            self.ctx.free()
            raise RenderUnavailable(f"{self.backend}: the OpenGL context does not work "
                                    f"({err})") from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        w = min(width, self.con.offWidth)
        h = min(height, self.con.offHeight)
        if (w, h) != (width, height):
            raise ConfigError(f"--width/--height={width}x{height} is invalid: allowed up to the "
                              f"offscreen buffer {self.con.offWidth}x{self.con.offHeight}")
        self.viewport = mujoco.MjrRect(0, 0, width, height)
        self.opt = mujoco.MjvOption()
        self.opt.sitegroup[:] = 0  # element sites: small red dots, hidden
        self.pert = mujoco.MjvPerturb()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth, self.cam.elevation = azimuth, elevation
        fovy = math.radians(float(m.vis.global_.fovy))
        # the vehicle's extent circle, seen obliquely, fills about 80 % of the frame height
        self.cam.distance = 0.8 * extent / math.sin(0.5 * fovy)

    def frame(self, qpos: np.ndarray, label: str | None = None,
              lookat_z: float | None = None) -> np.ndarray:
        """Render generalized coordinates ``qpos`` (nq,) -> RGB (H, W, 3) uint8.

        The camera follows the vehicle's centre of mass; ``lookat_z`` (m) holds the height
        it looks at fixed, so that climbs and descents are seen.
        """
        mj = self.mujoco
        self.ctx.make_current()  # another Camera may have been used since
        self.d.qpos[:] = qpos
        mj.mj_kinematics(self.m, self.d)
        mj.mj_comPos(self.m, self.d)
        carrier = mj.mj_name2id(self.m, mj.mjtObj.mjOBJ_BODY, "carrier")
        self.cam.lookat[:] = self.d.subtree_com[carrier]
        if lookat_z is not None:
            self.cam.lookat[2] = lookat_z
        mj.mjv_updateScene(self.m, self.d, self.opt, self.pert, self.cam,
                           mj.mjtCatBit.mjCAT_ALL, self.scene)
        mj.mjr_render(self.viewport, self.scene, self.con)
        if label:
            mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, mj.mjtGridPos.mjGRID_TOPLEFT,
                           self.viewport, label, None, self.con)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mj.mjr_readPixels(rgb, None, self.viewport, self.con)
        return np.flipud(rgb).copy()

    def close(self) -> None:
        self.con.free()
        self.ctx.free()


def write_animation(frames: list[np.ndarray], path: Path, fps: float,
                    width: int | None = None) -> Path:
    """GIF (Pillow) or, for a ``.mp4`` path, MP4 (imageio-ffmpeg). Returns the path written.

    ``frames``: RGB (H, W, 3) uint8 each; ``width``: resize to this width (aspect kept).
    """
    path = Path(path)
    if width and frames and frames[0].shape[1] != width:
        h = max(2, int(round(frames[0].shape[0] * width / frames[0].shape[1])) // 2 * 2)
        frames = [np.asarray(Image.fromarray(f).resize((width, h), Image.Resampling.LANCZOS))
                  for f in frames]
    if path.suffix == ".mp4":
        import imageio.v2 as imageio  # noqa: PLC0415 - optional dependency, for .mp4 only

        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7) as w:
            for f in frames:
                w.append_data(f)
        return path
    imgs = [Image.fromarray(f).quantize(colors=64, method=Image.Quantize.MEDIANCUT,
                                        dither=Image.Dither.NONE) for f in frames]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], loop=0,
                 duration=max(20, int(round(1000.0 / fps))), optimize=False)
    return path


def _load(args: argparse.Namespace) -> tuple[Vehicle, dict[str, np.ndarray] | None]:
    """Vehicle and (optional) trajectory from the arguments."""
    tr = None
    if args.results:
        folder = Path(args.results)
        f = folder / "trajectory.npz" if folder.is_dir() else folder
        if not f.is_file():
            raise ConfigError(f"--results={args.results!r} is invalid: allowed a folder written "
                              "by `hphjax simulate` (with trajectory.npz)")
        try:
            arrays, meta = results.load(f)
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
            raise ConfigError(f"--results={args.results!r} is invalid: allowed a readable "
                              f"folder written by `hphjax simulate` ({type(err).__name__}: "
                              f"{' '.join(str(err).split())[:120]})") from None
        tr = arrays
        if not args.preset and not args.config and "vehicle" in meta:
            data = config.apply_overrides(meta["vehicle"], args.set)
            return config.vehicle_from_dict(data), tr
    return load_vehicle(args), tr


# fixed output names under --out (never derived from the vehicle's name or other user text)
PICTURE = "vehicle.png"
ANIMATION = "flight"  # + .gif / .mp4
MAX_WIDTH, MAX_HEIGHT = 1280, 960  # the offscreen buffer of `hphjax.model.model.build_spec`


def _check_args(args: argparse.Namespace) -> None:
    """Every numeric flag in its range (one-line `ConfigError`) before any work."""
    def need(flag: str, value: object, ok: bool, allowed: str) -> None:
        ensure(ok, flag, value, allowed)

    def fin(x: object) -> bool:
        return isinstance(x, int | float) and math.isfinite(x)

    need("--width", args.width, 16 <= args.width <= MAX_WIDTH,
         f"16..{MAX_WIDTH} pixels (the offscreen buffer)")
    need("--height", args.height, 16 <= args.height <= MAX_HEIGHT,
         f"16..{MAX_HEIGHT} pixels (the offscreen buffer)")
    need("--azimuth", args.azimuth, fin(args.azimuth) and abs(args.azimuth) <= 360,
         "-360..360 deg")
    need("--elevation", args.elevation, fin(args.elevation) and abs(args.elevation) <= 90,
         "-90..90 deg")
    need("--max-frames", args.max_frames, 1 <= args.max_frames <= 10_000, "1..10000")
    need("--anim-width", args.anim_width, 16 <= args.anim_width <= 4096, "16..4096 pixels")
    need("--speed", args.speed, fin(args.speed) and 0 < args.speed <= 1000,
         "0 < x <= 1000 (x real time)")
    if args.fps is not None:
        need("--fps", args.fps, fin(args.fps) and 0 < args.fps <= 120, "0 < fps <= 120")


def cmd_render(args: argparse.Namespace) -> dict:
    _check_args(args)
    v, tr = _load(args)
    out = results.check_out_dir(args.out)
    keep_caches_in(out)
    m = render_model(v)
    progress(f"{v.name}: rendering {args.width}x{args.height} ...")
    try:
        cam = Camera(m, vehicle_extent(v), args.width, args.height, args.azimuth,
                     args.elevation)
    except RenderUnavailable as err:
        gl = os.environ.get("MUJOCO_GL", "")
        msg = " ".join(str(err).split())  # one line
        raise ConfigError(f"MUJOCO_GL={gl!r}: no offscreen rendering ({msg}); allowed "
                          "MUJOCO_GL=egl (libegl1 libgl1-mesa-dri) or osmesa "
                          "(libosmesa6)") from None
    files = []
    try:
        if tr is not None:
            if "qpos" not in tr or tr["qpos"].shape[-1] != m.nq:
                raise ConfigError(f"--results={args.results!r} is invalid: qpos of "
                                  f"{m.nq} coordinates expected (the same vehicle)")
            qpos, time = tr["qpos"], tr.get("time", np.arange(len(tr["qpos"])))
            pic = cam.frame(qpos[-1], f"{v.name}  t = {float(time[-1]):.1f} s")
        else:
            pic = cam.frame(m.qpos0, v.name)
        png = out / PICTURE
        Image.fromarray(pic).save(png)
        files.append(str(png))
        n_frames = 0
        if tr is not None:
            stride = max(1, math.ceil(len(qpos) / args.max_frames))
            sel = range(0, len(qpos), stride)
            z0 = float(qpos[0, 2])
            frames = [cam.frame(qpos[i], f"{v.name}  t = {float(time[i]):5.1f} s  "
                                         f"z = {float(qpos[i, 2]):5.2f} m", lookat_z=z0)
                      for i in sel]
            n_frames = len(frames)
            dt = float(time[stride] - time[0]) if len(time) > stride else 0.05
            fps = args.fps if args.fps else max(1.0, args.speed / max(dt, 1e-6))
            anim = write_animation(frames, out / f"{ANIMATION}.{args.format}", fps,
                                   args.anim_width)
            files.append(str(anim))
    finally:
        cam.close()
    return {"files": files, "backend": cam.backend, "width": args.width,
            "height": args.height, "frames": n_frames, "mean_intensity": float(pic.mean())}
