"""The small static shapes the default test tier checks physics and path agreement on.

``TINY``: the Gamera (four rotors, 20 rpm) with 3 blade elements per blade instead of 10
(the same 3.312 kg blade mass: 3 x 1.104 kg), dt = 20 ms (75 steps per half revolution, the
Floquet period), samples every 40 ms, no ground, 6 s records. It trims at 3.406 m and its
largest Floquet multiplier is 0.9505 (stable, as the full-size 0.9594); at -2 deg dihedral it
diverges (1.153), at +2 deg it is more stable (0.934): the same qualitative design behaviour
on programs that run in a fraction of the time. Every test that uses it computes its
references at this shape. The thesis-size numbers are pinned by the ``regression`` tier.

Use the same list (and the session fixtures of conftest.py built on it) everywhere, so that
one compiled program serves every test: a different override list is a different program.
"""

TINY = ["ground.enabled=false", "rotors.all.n_elements=3", "rotors.all.element_mass=1.104",
        "sim.dt=0.02", "sim.sample_dt=0.04", "sim.duration=6"]


def cli_sets(sets: list[str] = TINY) -> list[str]:
    """``["--set", s, ...]`` for a CLI argv."""
    return [a for s in sets for a in ("--set", s)]
