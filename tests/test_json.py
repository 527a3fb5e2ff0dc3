"""JSON writing (``hphjax.io.results``): `to_jsonable`, `dumps` and `write_json` against
hand-written expected values."""

from __future__ import annotations

import dataclasses
import json
import math

import jax.numpy as jnp
import numpy as np

from hphjax.io import results


@dataclasses.dataclass
class _Point:
    x: float
    tags: tuple


def test_to_jsonable_by_hand():
    obj = {"a": np.float32(1.5), "b": np.int64(3), "c": np.bool_(True), "d": (1, [2.0]),
           "e": 1 - 2j, "f": np.array([[1, 2], [3, 4]]), "g": jnp.asarray([0.25, 0.5]),
           "h": _Point(2.0, ("u",)), 7: "int key", (1, 2): "tuple key", "i": None,
           "j": object}
    want = {"a": 1.5, "b": 3, "c": True, "d": [1, [2.0]], "e": {"re": 1.0, "im": -2.0},
            "f": [[1, 2], [3, 4]], "g": [0.25, 0.5], "h": {"x": 2.0, "tags": ["u"]},
            7: "int key", "(1, 2)": "tuple key", "i": None, "j": "<class 'object'>"}
    got = results.to_jsonable(obj)
    assert got == want
    assert type(got["a"]) is float and type(got["b"]) is int and type(got["c"]) is bool


def test_non_finite_numbers_null_or_kept():
    obj = {"n": math.nan, "v": np.array([1.0, np.inf]), "z": complex(-np.inf, 0.5)}
    assert results.to_jsonable(obj) == {"n": None, "v": [1.0, None],
                                        "z": {"re": None, "im": 0.5}}
    kept = results.to_jsonable(obj, allow_nan=True)
    assert math.isnan(kept["n"]) and kept["v"] == [1.0, math.inf]
    assert kept["z"] == {"re": -math.inf, "im": 0.5}
    assert results.dumps(obj) == '{"n": null, "v": [1.0, null], "z": {"re": null, "im": 0.5}}'


def test_write_json_creates_folders_and_ends_with_a_newline(tmp_path):
    p = results.write_json(tmp_path / "a" / "b.json", {"x": np.float64(0.1), "y": math.nan})
    assert p == tmp_path / "a" / "b.json"
    assert p.read_text() == '{\n "x": 0.1,\n "y": null\n}\n'
    results.write_json(p, [1, 2], indent=None)
    assert json.loads(p.read_text()) == [1, 2] and p.read_text() == "[1, 2]\n"
