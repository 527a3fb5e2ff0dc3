"""The one range check (``hphjax.vehicle.checks.ensure``) and its message."""

from __future__ import annotations

import numpy as np
import pytest

from hphjax.vehicle.checks import ensure
from hphjax.vehicle.errors import ConfigError


def test_ensure_names_the_field_value_and_range():
    ensure(True, "x", 1, "never shown")
    with pytest.raises(ConfigError, match=r"^rotors\[0\]\.radius=-1\.5 is invalid: "
                                          r"allowed 0 < x <= 100 m$"):
        ensure(False, "rotors[0].radius", -1.5, "0 < x <= 100 m")
    with pytest.raises(ConfigError, match=r"^--exc-start='orbit ' is invalid: allowed trim, "
                                          r"orbit$"):
        ensure(False, "--exc-start", "orbit ", "trim, orbit")
    with pytest.raises(ConfigError, match=r"^excitation\.amplitude=0\.5 is invalid"):
        ensure(False, "excitation.amplitude", np.float64(0.5), "a fraction in (0, 0.1)")
    with pytest.raises(ConfigError, match=r"^n=3 is invalid"):  # numpy ints as Python's
        ensure(False, "n", np.int64(3), "1..2")
    with pytest.raises(ConfigError) as err:  # long values cut to one short line
        ensure(False, "v", list(range(100)), "short")
    assert str(err.value) == f"v={repr(list(range(100)))[:60]} ... is invalid: allowed short"
