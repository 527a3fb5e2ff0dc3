"""The public API's stub (``hphjax/__init__.pyi``) names every lazily imported name, from
the module and attribute it resolves to."""

from __future__ import annotations

import ast
from pathlib import Path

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
