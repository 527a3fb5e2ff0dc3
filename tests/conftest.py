"""Test configuration: float64, CPU, short-compile XLA flags, persistent compile cache.

``HPHJAX_TEST_XLA_DEFAULTS=1 pytest ...`` compiles with XLA's default optimisation instead.

``HPHJAX_COMPILE_REPORT=DIR pytest ...`` writes, per worker, ``DIR/compile_<worker>.json``:
for every test the seconds JAX spent tracing, lowering and compiling (backend, which
includes loading from the persistent cache), the name and seconds of every program it
compiled, each program's persistent-cache key, hit or miss (``cache``), and the test's
start and end time (``wall``): the tests that pay for compiles, programs compiled twice
and each worker's timeline.
"""

import collections
import json
import logging
import os
import time
import types

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# multithreaded OpenBLAS thrashes on 2 busy cores (an 18.6 s batched N4SID ran in 0.8 s
# single-threaded); XLA's own CPU threads are unaffected
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
# The tests' programs are small and run briefly, so XLA's compile time is most of the
# suite's time: compile with LLVM's light optimisation level and XLA's classic loop
# emitters (a third fewer compile seconds, and code that still runs at speed; the same IEEE
# float64 arithmetic, no fast-math, and the same bits whatever the sweep's device count).
# The CLI subprocesses the tests start inherit the flags, so they share the compile cache.
_FAST_COMPILE = ("--xla_backend_optimization_level=1", "--xla_cpu_use_fusion_emitters=false")
if os.environ.get("HPHJAX_TEST_XLA_DEFAULTS") != "1":
    _flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = " ".join(
        [_flags, *(f for f in _FAST_COMPILE if f.split("=")[0] not in _flags)]).strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# the CLI (hphjax.cli.setup_jax) reads the same variable, so in-process CLI tests share it
os.environ.setdefault("HPHJAX_JAX_CACHE",
                      os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", os.environ["HPHJAX_JAX_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


import pytest  # noqa: E402
from jax import monitoring  # noqa: E402
from shapes import TINY  # noqa: E402

import hphjax  # noqa: E402

_COMPILE_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace_s",
                   "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
                   "/jax/core/compile/backend_compile_duration": "compile_s"}
_compile_log: dict = collections.defaultdict(lambda: collections.defaultdict(float))
_current = ["(collection)"]


def _on_compile_event(event: str, duration: float, **kw) -> None:
    key = _COMPILE_EVENTS.get(event)
    if key is None:
        return
    rec = _compile_log[_current[0]]
    rec[key] += duration
    if key == "compile_s":
        rec.setdefault("programs", [])
        rec["programs"].append([str(kw.get("fun_name", "?")), round(duration, 3)])


class _CacheLog(logging.Handler):
    """Records the persistent-cache key of every program JAX compiles or loads from the cache
    (its log line): the same key missed twice is a program compiled again that the cache
    should have held."""

    def emit(self, record: logging.LogRecord) -> None:
        msg = str(record.msg)
        hit = msg.startswith("Persistent compilation cache hit")
        if (hit or msg.startswith("PERSISTENT COMPILATION CACHE MISS")) and \
                len(record.args) == 2:
            name, key = record.args
            _compile_log[_current[0]].setdefault("cache", []).append(
                [str(name), "hit" if hit else "miss", str(key)])


if os.environ.get("HPHJAX_COMPILE_REPORT"):
    monitoring.register_event_duration_secs_listener(_on_compile_event)
    _jax_compiler_log = logging.getLogger("jax._src.compiler")
    _jax_compiler_log.setLevel(logging.DEBUG)
    _jax_compiler_log.propagate = False  # the debug lines go to the report only
    _jax_compiler_log.addHandler(_CacheLog())

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _current[0] = item.nodeid
        t0 = time.time()
        yield
        _compile_log[item.nodeid]["wall"] = [t0, time.time()]  # the worker's timeline

    def pytest_sessionfinish(session):
        out = os.environ["HPHJAX_COMPILE_REPORT"]
        os.makedirs(out, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(os.path.join(out, f"compile_{worker}.json"), "w") as f:
            json.dump(_compile_log, f, indent=1, sort_keys=True)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """One pytest-xdist work unit per test file (``--dist loadgroup``), or per group of
    files that share compiled programs: a module's ``XDIST_GROUP`` names its group. The
    files of a group run on one worker in collection order, so the later ones load the
    programs the earlier ones compiled from the persistent compilation cache."""
    for item in items:
        mod = getattr(item, "module", None)
        name = getattr(mod, "XDIST_GROUP", None) or getattr(mod, "__name__", item.nodeid)
        item.add_marker(pytest.mark.xdist_group(name))


@pytest.fixture(autouse=True)
def _float64_every_test():
    """Every test starts in float64: an in-process CLI call with --float32 switches JAX's
    global x64 flag off, which would otherwise leak into the tests after it."""
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", True)


@pytest.fixture(scope="session")
def random_pose():
    """``f(m, seed) -> mujoco.MjData``: model ``m`` at qpos0 + 0.3 N(0, 1) with the free and
    ball joints' quaternions normalised (tilted, rotors turned, hinges and chain joints
    deflected); velocities zero, no kinematics computed."""
    import mujoco
    import numpy as np

    def f(m, seed: int):
        d = mujoco.MjData(m)
        d.qpos[:] = m.qpos0 + 0.3 * np.random.default_rng(seed).normal(size=m.nq)
        for j in range(m.njnt):
            a = int(m.jnt_qposadr[j])
            q = {mujoco.mjtJoint.mjJNT_FREE: a + 3, mujoco.mjtJoint.mjJNT_BALL: a}.get(
                int(m.jnt_type[j]))
            if q is not None:
                d.qpos[q:q + 4] /= np.linalg.norm(d.qpos[q:q + 4])
        return d

    return f


@pytest.fixture(scope="session")
def tiny():
    """The ``shapes.TINY`` Gamera shared by every file on a worker: ``sim``, its default
    ``design`` and ``floquet``, the jit-compiled ``hphjax.floquet(sim, design)`` (one compile
    for the whole session; other jitted functions of ``sim`` are shared through ``jitted``)."""
    sim = hphjax.simulator("gamera", set=TINY)
    cache: dict = {}

    def jitted(key, make):
        """One jax.jit per ``key`` for the session: ``make()`` builds the function."""
        if key not in cache:
            cache[key] = jax.jit(make())
        return cache[key]

    return types.SimpleNamespace(sets=TINY, sim=sim, design=sim.default_design(),
                                 floquet=jax.jit(lambda d: hphjax.floquet(sim, d)),
                                 jitted=jitted)
