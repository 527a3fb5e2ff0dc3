"""experiments/mutation_check.py's table still fits the source: every seeded bug's old text
occurs exactly once in its file (a refactor that moves the code must update the table, not
silently test nothing), differs from its replacement, and the mutated file compiles. No
test runs inside this one (the mutation runs themselves are the script's job)."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location(
        "mutation_check", ROOT / "experiments" / "mutation_check.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["mutation_check"] = mod  # its dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


MC = _script()


def test_the_table_covers_the_promised_places():
    names = [m.name for m in MC.MUTATIONS]
    assert len(names) >= 13 and len(set(names)) == len(names)
    files = {m.file for m in MC.MUTATIONS}
    for f in ("hphjax/model/aero/bemt.py", "hphjax/model/aero/ground.py",
              "hphjax/model/powerplant.py", "hphjax/analysis/orbit.py",
              "hphjax/analysis/sysid.py", "hphjax/analysis/excitation.py",
              "hphjax/sweep/store.py", "hphjax/vehicle/validation.py", "hphjax/sweep/grid.py"):
        assert f in files, f


@pytest.mark.parametrize("m", MC.MUTATIONS, ids=lambda m: m.name)
def test_each_old_text_occurs_once_and_differs_from_new(m):
    text = (ROOT / m.file).read_text()
    assert m.old != m.new
    assert text.count(m.old) == 1, (m.name, m.file, text.count(m.old))
    compile(text.replace(m.old, m.new), m.file, "exec")  # a bug, not a SyntaxError
    assert m.tests and all((ROOT / t).is_file() for t in m.tests), m.tests


def test_check_mode_agrees():
    assert MC.problems(ROOT, MC.MUTATIONS) == []


def test_tier_order_and_summary_parsing():
    order = MC.tier_files(ROOT, ("tests/test_sweep.py", "tests/test_mutation_check.py"))
    assert order[0] == "tests/test_sweep.py" and order.count("tests/test_sweep.py") == 1
    assert "tests/test_mutation_check.py" not in order  # fails on every mutated copy
    assert len(order) == len(list((ROOT / "tests").glob("test_*.py"))) - 1
    out = ("..F\nFAILED tests/test_store.py::test_grid_typos[dihedral_deg=1,,2-an empty value]"
           " - AssertionError: x\nFAILED tests/test_aero.py::test_b - y\n")
    assert MC.first_failure(out) == (
        "FAILED", "tests/test_store.py::test_grid_typos[dihedral_deg=1,,2-an empty value]")
    assert MC.first_failure("ERROR tests/test_x.py::test_y - boom") == (
        "ERROR", "tests/test_x.py::test_y")
    assert MC.classify(0, "3 passed")[:2] == (False, None)
    assert MC.classify(1, out)[0] is True
    assert MC.classify(None, out)[2] == "timeout"
    coll = "ERROR tests/test_x.py\n!!! Interrupted: 1 error during collection !!!"
    assert MC.classify(2, coll) == (False, "tests/test_x.py", "collection error")
    assert MC.module_name("hphjax/model/aero/bemt.py") == "hphjax.model.aero.bemt"
    assert MC.module_name("hphjax/sweep/__init__.py") == "hphjax.sweep"
