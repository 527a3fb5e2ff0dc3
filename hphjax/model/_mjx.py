"""Import MJX quietly: mujoco-mjx prints "Failed to import warp" on stdout when the optional
Warp backend is absent, which would corrupt ``--json`` output. We use impl="jax" only."""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
    from mujoco.mjx._src import smooth  # noqa: F401  (solve_m: not re-exported by mjx)

__all__ = ["mjx", "smooth"]
