"""Progress of a long run on stderr: `ProgressBar`, the sweep's progress callback (a bar on a
terminal, one line per event elsewhere)."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import TextIO


def _fmt_s(s: float) -> str:
    """Seconds as ``42s``, ``3m07s`` or ``2h05m``; ``?`` when not finite."""
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else \
        (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class ProgressBar:
    """Chunk progress on stderr: cells done, cells/s, ETA (a bar on a terminal); also the
    compile and each device step inside a chunk (``wants_detail``).

    The ``progress`` callback of `hphjax.sweep.run_sweep`: called with each event's dict. ``stream``
    (default: ``sys.stderr`` when made) receives the lines, ``width`` is the bar's length in
    characters, and ``check`` (optional) is called first at every event: the CLI passes its
    check for a Ctrl-C whose exception a callback swallowed, to stop between chunks.
    """

    wants_detail = True

    def __init__(self, stream: TextIO | None = None, width: int = 28,
                 check: Callable[[], None] | None = None) -> None:
        self.stream, self.width = sys.stderr if stream is None else stream, width
        stream = self.stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.check = check

    def __call__(self, info: dict) -> None:
        if self.check is not None:
            self.check()
        if info["event"] == "start":
            pre = f" (process {info['process']})" if info.get("process") else ""
            self._write(f"[hphjax] sweep{pre}: {info['cells_total']} cells in "
                        f"{info['chunks_total']} chunks of {info['chunk_size']} "
                        f"({info['batch']} per device x {info['devices']} devices); "
                        f"{info['chunks_todo']} chunks to compute"
                        + (", the rest already done" if info['chunks_todo'] <
                           info['chunks_total'] else ""), final=True)
            return
        if info["event"] == "compile":
            if info["stage"] == "start":
                self._write("[hphjax] compiling the cell evaluator (one program for the whole "
                            "grid) ...", final=True)
            else:
                self._write(f"[hphjax] compiled and ran the first device step in "
                            f"{info['seconds']:.1f} s", final=True)
            return
        if info["event"] == "waiting":  # the sweep logs its one-line note itself
            return
        if info["event"] == "step":
            self._write(f"[hphjax]   chunk {info['chunk']}: {info['cells']}/{info['of']} cells",
                        final=info["cells"] == info["of"] and not self.tty)
            return
        frac = info["cells_done"] / max(1, info["cells_total"])
        bar = "#" * int(frac * self.width)
        msg = (f"[hphjax] [{bar:<{self.width}}] {info['cells_done']}/{info['cells_total']} "
               f"cells, chunk {info['chunks_done']}/{info['chunks_todo']}, "
               f"{info['cells_per_s']:.2f} cells/s, ETA {_fmt_s(info['eta_s'])}")
        if info["chunks_done"] == 1 and info.get("first_chunk_s") is not None:
            msg += f" (first chunk incl. compile {info['first_chunk_s']:.0f} s)"
        self._write(msg, final=info["chunks_done"] == info["chunks_todo"])

    def _write(self, msg: str, final: bool) -> None:
        if self.tty:
            self.stream.write("\r" + msg + ("\n" if final else ""))
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()
