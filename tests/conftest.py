"""Test configuration: float64, CPU, strict dtype promotion, persistent compile cache."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# multithreaded OpenBLAS thrashes on 2 busy cores (an 18.6 s batched N4SID ran in 0.8 s
# single-threaded); XLA's own CPU threads are unaffected
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# the CLI (hphjax.cli.setup_jax) reads the same variable, so in-process CLI tests share it
os.environ.setdefault("HPHJAX_JAX_CACHE",
                      os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", os.environ["HPHJAX_JAX_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


import pytest  # noqa: E402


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
