"""The public API's stub (``hphjax/__init__.pyi``) names every lazily imported name, from
the module and attribute it resolves to; the API leaves JAX's precision to
`hphjax.configure`, and what needs float64 refuses float32."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import types
from pathlib import Path

import jax
import numpy as np
import pytest

import hphjax

STUB = Path(hphjax.__file__).with_suffix(".pyi")


def test_the_stub_lists_every_public_name_from_its_home():
    tree = ast.parse(STUB.read_text())
    stub = {a.asname: (node.module, a.name) for node in tree.body
            if isinstance(node, ast.ImportFrom) for a in node.names}
    assert stub == hphjax._API
    assert (STUB.parent / "py.typed").exists()
    for name in hphjax.__all__:
        assert getattr(hphjax, name) is not None


def test_using_the_api_leaves_jax_precision_alone():
    """``import hphjax`` and its names change no JAX setting (a fresh interpreter: this
    process's conftest turned float64 on); `hphjax.configure` turns float64 on."""
    code = ("import jax, hphjax\n"
            "before = jax.config.jax_enable_x64\n"
            "hphjax.floquet, hphjax.simulator, hphjax.run_sweep, hphjax.PARAMETERS\n"
            "after = jax.config.jax_enable_x64\n"
            "hphjax.configure()\n"
            "print(before, after, jax.config.jax_enable_x64)\n")
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    env["JAX_PLATFORMS"] = "cpu"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["False", "False", "True"]


_F32 = types.SimpleNamespace(height=np.zeros((), np.float32))  # a float32 design's leaf
FLOAT64_ONLY = {
    "floquet": lambda out: hphjax.floquet(None, _F32),
    "identify": lambda out: hphjax.identify(None, 0.05),
    "identify_excited": lambda out: hphjax.identify_excited(None, None, 0.1),
    "sensitivity": lambda out: hphjax.sensitivity(None, _F32, ()),
    "tune": lambda out: hphjax.tune(None, _F32, ()),
    "run_sweep": lambda out: hphjax.run_sweep(hphjax.load_vehicle("gamera"),
                                              hphjax.make_grid(["dihedral_deg=0,1"]), out),
}


@pytest.mark.parametrize("name", sorted(FLOAT64_ONLY))
def test_float64_results_refuse_float32_in_one_line(name, tmp_path):
    """In float32 each function whose result needs float64 raises one line naming it and
    what to call, before any compute (conftest turns float64 back on after the test)."""
    jax.config.update("jax_enable_x64", False)
    with pytest.raises(hphjax.ConfigError) as e:
        FLOAT64_ONLY[name](tmp_path / "s")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{name} needs float64 (")
    assert 'hphjax.configure() (or jax.config.update("jax_enable_x64", True))' in msg
    assert not (tmp_path / "s").exists()
