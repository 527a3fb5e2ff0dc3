"""Parser of ``hphjax render`` (run by `hphjax.cli.render`)."""

from __future__ import annotations

import argparse

from hphjax.cli.options import add_vehicle_args

IMPL = "hphjax.cli.render"  # the module that runs the commands (`hphjax.cli.main`)


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("render", help="offscreen picture (and animation) of a vehicle")
    add_vehicle_args(s)
    s.add_argument("--results", default=None,
                   help="folder written by hphjax simulate (trajectory.npz): animate it")
    s.add_argument("--out", default="runs/render", help="output folder")
    s.add_argument("--width", type=int, default=960)
    s.add_argument("--height", type=int, default=720)
    s.add_argument("--azimuth", type=float, default=135.0, help="camera azimuth, deg")
    s.add_argument("--elevation", type=float, default=-30.0, help="camera elevation, deg")
    s.add_argument("--max-frames", type=int, default=150, help="animation frames at most")
    s.add_argument("--anim-width", type=int, default=480, help="animation width, pixels")
    s.add_argument("--speed", type=float, default=4.0, help="playback speed x real time")
    s.add_argument("--fps", type=float, default=None, help="frames per second (overrides "
                   "--speed)")
    s.add_argument("--format", choices=["gif", "mp4"], default="gif",
                   help="animation format (mp4 needs imageio-ffmpeg)")
    s.set_defaults(run=f"{IMPL}:cmd_render", flag_check=f"{IMPL}:_check_args",
                   flag_rules=(
        (("float32",), lambda a: False, "for commands that compute (rendering replays "
                                        "positions)"),
        (("max_frames", "anim_width", "speed", "fps", "format"), lambda a: a.results,
         "with --results (the animation)"),
    ))
