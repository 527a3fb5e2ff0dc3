"""The sweep's progress lines (``hphjax.io.progress.ProgressBar``) against hand-written text."""

from __future__ import annotations

import io
import math

import pytest

import hphjax
from hphjax.io.progress import ProgressBar, _fmt_s


def test_eta_text_by_hand():
    assert [_fmt_s(x) for x in (0.4, 42.0, 187.0, 7500.0, math.inf, math.nan)] == \
        ["0s", "42s", "3m07s", "2h05m", "?", "?"]


def test_lines_of_each_event_by_hand():
    out, calls = io.StringIO(), []
    bar = ProgressBar(out, width=10, check=lambda: calls.append(1))
    assert hphjax.ProgressBar is ProgressBar and bar.wants_detail and not bar.tty
    bar({"event": "start", "cells_total": 8, "chunks_total": 4, "chunk_size": 2, "batch": 1,
         "devices": 2, "chunks_todo": 3})
    bar({"event": "compile", "stage": "start"})
    bar({"event": "compile", "stage": "end", "seconds": 12.34})
    bar({"event": "waiting"})
    bar({"event": "step", "chunk": 1, "cells": 2, "of": 2})
    bar({"event": "chunk", "cells_done": 4, "cells_total": 8, "chunks_done": 1,
         "chunks_todo": 3, "cells_per_s": 0.5, "eta_s": 8.0, "first_chunk_s": 20.4})
    assert out.getvalue().splitlines() == [
        "[hphjax] sweep: 8 cells in 4 chunks of 2 (1 per device x 2 devices); 3 chunks to "
        "compute, the rest already done",
        "[hphjax] compiling the cell evaluator (one program for the whole grid) ...",
        "[hphjax] compiled and ran the first device step in 12.3 s",
        "[hphjax]   chunk 1: 2/2 cells",
        "[hphjax] [#####     ] 4/8 cells, chunk 1/3, 0.50 cells/s, ETA 8s (first chunk incl. "
        "compile 20 s)"]
    assert len(calls) == 6  # the check runs first at every event


def test_a_check_that_raises_stops_before_writing():
    def interrupted():
        raise KeyboardInterrupt

    out = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        ProgressBar(out, check=interrupted)({"event": "compile", "stage": "start"})
    assert out.getvalue() == ""
