"""Where one rollout step's time goes, op by op (`step_profile`, suite ``profile``): the
compiled rollout under ``jax.profiler``, each XLA op's time with the functions its code
comes from, read from the optimized HLO module's text (`_hlo_sources`: its stack-frame
tables and op_name metadata)."""

from __future__ import annotations

import collections
import glob
import re
import tempfile
import time
from collections import Counter
from typing import TYPE_CHECKING

import jax
from jax.profiler import ProfileData

from hphjax_bench.timing import batch_designs, best_of, round_steps

if TYPE_CHECKING:
    from hphjax.model.rollout import Simulator


def _hlo_table(hlo_text: str, name: str) -> dict[int, str]:
    """Rows ``id -> text`` of the table ``name`` (e.g. FileNames) of an HLO module's text."""
    m = re.search(rf"^{name}\n(.*?)(?:\n\n|\Z)", hlo_text, re.S | re.M)
    return dict(re.findall(r"^(\d+) (.*)$", m.group(1), re.M)) if m else {}


def _hlo_tables(hlo_text: str) -> tuple[dict, dict, dict, dict]:
    """An HLO module's file names, function names, file locations (file id, function id)
    and stack frames (file location id, parent frame id), each by id."""
    files = {int(k): v.strip('"') for k, v in _hlo_table(hlo_text, "FileNames").items()}
    funcs = {int(k): v.strip('"') for k, v in _hlo_table(hlo_text, "FunctionNames").items()}
    locs = {int(k): (int(re.search(r"file_name_id=(\d+)", v).group(1)),
                     int(re.search(r"function_name_id=(\d+)", v).group(1)))
            for k, v in _hlo_table(hlo_text, "FileLocations").items()}
    frames = {int(k): (int(re.search(r"file_location_id=(\d+)", v).group(1)),
                       int(m.group(1)) if (m := re.search(r"parent_frame_id=(\d+)", v))
                       else 0)
              for k, v in _hlo_table(hlo_text, "StackFrames").items()}
    return files, funcs, locs, frames


def _frame_source(frame: int, files: dict, funcs: dict, locs: dict,
                  frames: dict) -> str | None:
    """``"file.py:function"`` of the innermost hphjax(_bench) or mujoco frame of a stack."""
    seen = 0
    while frame in frames and seen < 64:  # innermost frame in hphjax(_bench) or mujoco
        loc, frame = frames[frame][0], frames[frame][1]
        seen += 1
        f, fn = locs.get(loc, (0, 0))
        path = files.get(f, "")
        for pkg in ("hphjax_bench/", "hphjax/", "mujoco/"):  # the benchmarks' first
            if pkg in path:
                return f"{path[path.rindex(pkg):]}:{funcs.get(fn, '?')}"
    return None


def _hlo_sources(hlo_text: str) -> dict[str, dict]:
    """Instruction name -> {"sources": the functions its code comes from ("file.py:function",
    the innermost hphjax / hphjax_bench / mujoco frame of every instruction of its fused
    computation, or of itself, most frequent first; for an instruction without stack frames,
    its operands' sources; [] where there are none), "sources_from": "self" | "operands" |
    "none", "scope": its JAX op name inside the loop body (e.g.
    ``fwd_position/vmap(jit(cross))/mul``)}, for every instruction of an optimized HLO
    module's text (its FileNames / FunctionNames / FileLocations / StackFrames tables and
    op_name metadata)."""

    files, funcs, locs, frames = _hlo_tables(hlo_text)
    comps: dict[str, Counter] = {}
    cur = None
    calls: dict[str, str] = {}
    names: set[str] = set()
    scope: dict[str, str] = {}
    operands: dict[str, list[str]] = {}
    for line in hlo_text.splitlines():
        if m := re.match(r"^(?:ENTRY )?%(\S+) .*\{$", line):
            cur = m.group(1)
            comps[cur] = Counter()
            continue
        if m := re.match(r"^\s+(?:ROOT )?%(\S+) = (.*)", line):
            names.add(m.group(1))
            args = m.group(2).split("), ", 1)[0]  # the operand list (before the attributes)
            operands[m.group(1)] = re.findall(r"%([\w.\-]+)", args)
            if (o := re.search(r'op_name="([^"]*)"', line)):
                scope[m.group(1)] = o.group(1).split("while/body/")[-1]
            if (c := re.search(r"calls=%([\w.\-]+)", line)):
                calls[m.group(1)] = c.group(1)
            if cur is not None and (fr := re.search(r"stack_frame_id=(\d+)", line)):
                w = _frame_source(int(fr.group(1)), files, funcs, locs, frames)
                if w:
                    comps[cur][w] += 1
                    comps.setdefault("%" + m.group(1), Counter())[w] += 1

    def own(op: str) -> Counter:
        return comps.get(calls.get(op, ""), Counter()) or comps.get("%" + op, Counter())

    out = {}
    for op in names:
        c, via = own(op), "self"
        if not c:  # e.g. a dot that an XLA pass made without metadata: its operands' sources
            c, via = sum((own(a) for a in operands.get(op, ())), Counter()), "operands"
        out[op] = {"sources": [w for w, _ in c.most_common(4)], "scope": scope.get(op, ""),
                   "sources_from": via if c else "none"}
    return out


def _norm(name: str) -> str:
    return name.replace(".", "_").replace("-", "_")


def step_profile(sim: Simulator, batch: int = 32, steps: int = 200, top: int | None = 15) -> dict:
    """Where the rollout step's time goes, op by op (suite ``profile``), on one device.

    Runs ``vmap(sim.rollout)`` of ``batch`` designs for ``steps`` steps once under
    ``jax.profiler.trace`` and sums each XLA op's event time (on CPU the thunks of the
    compiled program, on GPU its kernels). Returns ``run_s`` and ``us_per_vehicle_step``
    (best untraced call), ``traced_run_s``, ``op_us_per_vehicle_step`` (the ops' summed
    time under the profiler, which slows them: their shares are what it measures),
    ``ops``: the ``top`` ops by time (every op when ``top`` is None), each with
    ``us_per_vehicle_step`` (traced),
    ``share`` (of the ops' sum), ``calls``, ``sources`` and ``scope`` (`_hlo_sources`),
    and ``by_file``: the shares summed by the first source's file (``other``: none)."""
    steps = round_steps(sim, steps)
    designs = jax.device_put(batch_designs(sim, batch), jax.local_devices()[0])
    f = jax.jit(lambda d: jax.vmap(lambda x: sim.rollout(x, n_steps=steps))(d).pos[:, -1])
    c = f.lower(designs).compile()
    jax.block_until_ready(c(designs))
    run_s, _ = best_of(c, designs, repeat=2)  # untraced (the profiler slows the ops down)
    sources = _hlo_sources(c.as_text())
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with jax.profiler.trace(tmp):
            jax.block_until_ready(c(designs))
        wall = time.perf_counter() - t0
        paths = glob.glob(f"{tmp}/**/*.xplane.pb", recursive=True)
        pdata = ProfileData.from_file(paths[0])
        dur: collections.Counter = collections.Counter()
        n: collections.Counter = collections.Counter()
        # the program's own ops only (not the executor's, Python's or the host's events);
        # GPU kernels are named like their instructions with "." and "-" as "_"
        # (control flow, whose events hold the ops of its body, left out)
        known = {_norm(k): k for k in sources
                 if not k.startswith(("while", "conditional", "call"))}
        for plane in pdata.planes:
            for line in plane.lines:
                for ev in line.events:
                    name = known.get(_norm(ev.name))
                    if name is not None:
                        dur[name] += ev.duration_ns
                        n[name] += 1
    vs = batch * steps
    total = sum(dur.values())
    ops = [{"name": k, "us_per_vehicle_step": v / 1e3 / vs, "share": v / total,
            "calls": n[k], **sources[k]} for k, v in dur.most_common(top)]
    by_file: collections.Counter = collections.Counter()
    for k, v in dur.items():
        src = sources[k]["sources"]
        by_file[src[0].split(":")[0] if src else "other"] += v / total
    return {"batch": batch, "steps": steps, "device": str(jax.local_devices()[0]),
            "run_s": run_s, "us_per_vehicle_step": run_s * 1e6 / vs,
            "traced_run_s": wall, "op_us_per_vehicle_step": total / 1e3 / vs,
            "ops": ops, "by_file": dict(by_file.most_common())}
