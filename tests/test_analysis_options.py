"""The sweep's nested analysis options: `hphjax.sweep.Analysis`, its sections
(`FloquetOptions`, `Excitation`, `IdentifyOptions`), the one ``path=value`` parser
(`Analysis.with_values`), the stored form (`to_dict` / `from_dict`, also the flat form of
older stores) and the range checks naming each option's path (no JAX compute)."""

import dataclasses
import json

import pytest

from hphjax import cli, sweep
from hphjax.analysis.excitation import Excitation
from hphjax.analysis.identification import IdentifyOptions
from hphjax.cli.sweep import analysis_from_args
from hphjax.sweep import run as run_lib
from hphjax.vehicle import config
from hphjax.vehicle.errors import ConfigError

# the flat options dict a store held before the options nested (every field at its default,
# Floquet and the excitation on, three fields changed)
FLAT = {"order": 3, "t_start": 5.0, "t_stop": None, "tail": 0.1, "box_half_width": 5.0,
        "runaway_speed": 50.0, "runaway_rate": 10.0, "thumb_samples": 100, "floquet": True,
        "floquet_settle": 0.0, "floquet_newton": 4, "floquet_start_height": 2.0,
        "floquet_steps": None, "floquet_residual_tol": 1e-6, "neutral_tol": 1e-6,
        "id_repeats": 0, "id_noise": 1e-12, "excite": True,
        "exc_channels": ["fz", "mx", "my", "mz"], "exc_signal": "prbs", "exc_amplitude": 1e-8,
        "exc_periods": 30, "exc_records": 8, "exc_samples_per_period": 1, "exc_hold": None,
        "exc_seed": 0, "exc_paired": True, "exc_start": "trim", "xid_max_order": 12,
        "xid_cv_tol": 0.05, "xid_noise": 0.0, "xid_phase": 0, "xid_stroboscopic": True,
        "xid_lifted": True}


def test_sections_default_off_and_equal_their_own_defaults():
    a = sweep.Analysis()
    assert a.floquet is None and a.excitation is None and a.identify == IdentifyOptions()
    on = a.with_values(["floquet=true", "excitation=true"])
    assert on.floquet == sweep.FloquetOptions() and on.excitation == Excitation()
    assert on.with_values({"floquet": False}).floquet is None


def test_with_values_reads_text_as_each_fields_type_and_takes_typed_values():
    a = sweep.Analysis().with_values(
        ["order=5", "t_stop=12.5", "floquet.newton=4", "floquet.start_height=none",
         "excitation.channels=mx, my", "excitation.paired=false", "identify.lifted=TRUE"])
    want = sweep.Analysis(order=5, t_stop=12.5,
                          floquet=sweep.FloquetOptions(newton=4, start_height=None),
                          excitation=Excitation(channels=("mx", "my"), paired=False),
                          identify=IdentifyOptions(lifted=True))
    assert a == want
    assert sweep.Analysis().with_values({"order": 5, "t_stop": 12.5, "floquet.newton": 4,
                                         "floquet.start_height": None,
                                         "excitation.channels": ("mx", "my"),
                                         "excitation.paired": False,
                                         "identify.lifted": True}) == want
    # a path into a section that is off turns it on, the other fields at their defaults
    assert sweep.Analysis().with_values(["excitation.records=8"]).excitation == \
        Excitation(records=8)
    # later values build on earlier ones and on the options already set
    b = want.with_values(["floquet.settle=2", "floquet.newton=6"])
    assert b.floquet == sweep.FloquetOptions(settle=2.0, newton=6, start_height=None)


@pytest.mark.parametrize("item, needle", [
    ("floquet.nope=1", "analysis option 'floquet.nope' is unknown: allowed order, "),
    ("identify=true", "analysis option 'identify' is unknown"),
    ("order=x", "order='x' is invalid: allowed an int"),
    ("floquet=maybe", "floquet='maybe' is invalid: allowed a bool"),
    ("excitation.paired=2", "excitation.paired='2' is invalid: allowed a bool"),
    ("order", "analysis option 'order' is invalid: allowed path=value"),
])
def test_with_values_one_line_errors_name_the_path(item, needle):
    with pytest.raises(ConfigError) as e:
        sweep.Analysis().with_values([item])
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_a_section_switched_by_a_typed_value_other_than_a_bool_is_refused():
    with pytest.raises(ConfigError, match=r"^floquet=3 is invalid: allowed true \| false$"):
        sweep.Analysis().with_values({"floquet": 3})


def test_a_section_given_a_bool_is_refused_with_the_form_to_use():
    with pytest.raises(ConfigError, match=r"^floquet=True is invalid: allowed a "
                                          r"FloquetOptions or None \(off\), e\.g\. "
                                          r"floquet=FloquetOptions\(\)$"):
        sweep.Analysis(floquet=True)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^identify=None is invalid: allowed an "
                                          r"IdentifyOptions, e\.g\."):
        sweep.Analysis(identify=None)  # type: ignore[arg-type]


def test_to_dict_is_json_and_from_dict_inverts_it():
    a = sweep.Analysis(t_stop=9.0, floquet=sweep.FloquetOptions(steps=75),
                       excitation=Excitation(channels=("fz", "omega"), hold=2),
                       identify=IdentifyOptions(max_order=6, hold=2))
    d = json.loads(json.dumps(a.to_dict()))
    assert d["floquet"]["steps"] == 75 and d["excitation"]["channels"] == ["fz", "omega"]
    assert sweep.Analysis.from_dict(d) == a
    assert sweep.Analysis.from_dict(sweep.Analysis().to_dict()) == sweep.Analysis()


def test_the_flat_form_of_older_stores_reads_as_the_same_options():
    want = sweep.Analysis(floquet=sweep.FloquetOptions(newton=4),
                          excitation=Excitation(records=8),
                          identify=IdentifyOptions(lifted=True))
    assert sweep.Analysis.from_dict(FLAT) == want
    off = {**FLAT, "floquet": False, "excite": False}
    assert sweep.Analysis.from_dict(off) == sweep.Analysis(identify=IdentifyOptions(lifted=True))


def test_a_store_with_flat_options_has_the_same_arguments_as_the_nested_run():
    """Resuming (`hphjax.sweep.run`): a manifest written with the flat options compares equal
    to today's manifest of the same options, and unequal once an option differs."""
    nested = sweep.Analysis.from_dict(FLAT).to_dict()
    base = {"format": 1, "grid": {"axes": []}, "vehicle": {"name": "v"}, "batch": 2,
            "chunk_size": 2, "n_cells": 2, "dtype": "float64"}
    old, new = {**base, "analysis": FLAT}, {**base, "analysis": nested}
    assert old["analysis"] != new["analysis"]
    assert run_lib._arguments(old) == run_lib._arguments(new)
    other = {**base, "analysis": {**nested, "order": 4}}
    assert run_lib._arguments(old) != run_lib._arguments(other)


def test_identify_takes_the_experiments_samples_per_period_and_hold():
    a = sweep.Analysis(excitation=Excitation(samples_per_period=4, hold=2))
    assert a.identify_options() == dataclasses.replace(IdentifyOptions(), samples_per_period=4,
                                                       hold=2)
    sweep.check_analysis(a)
    with pytest.raises(ConfigError, match=r"^identify\.samples_per_period=3 is invalid: "
                                          r"allowed the experiment's "
                                          r"excitation\.samples_per_period=4"):
        sweep.check_analysis(dataclasses.replace(
            a, identify=IdentifyOptions(samples_per_period=3)))
    with pytest.raises(ConfigError, match=r"^identify\.hold=1 is invalid"):
        sweep.check_analysis(dataclasses.replace(a, identify=IdentifyOptions(hold=1)))


@pytest.mark.parametrize("values, needle", [
    ({"floquet.newton": 200}, "floquet.newton=200 is invalid: allowed an integer 0..100"),
    ({"floquet.residual_tol": 0.0}, "floquet.residual_tol=0.0 is invalid"),
    ({"floquet.neutral_tol": 1.0}, "floquet.neutral_tol=1.0 is invalid: allowed [0, 1)"),
    ({"excitation.periods": 1}, "excitation.periods=1 is invalid: allowed an integer 2..100000"),
    ({"excitation.records": 1}, "excitation.records=1 is invalid"),
    ({"identify.max_order": 0, "excitation": True}, "identify.max_order=0 is invalid"),
    ({"identify.phase": 1, "excitation": True},
     "identify.phase=1 is invalid: allowed an integer 0..excitation.samples_per_period-1"),
    ({"identify.cv_floor": -1.0, "excitation": True}, "identify.cv_floor=-1.0 is invalid"),
])
def test_check_analysis_names_the_option_path(values, needle):
    with pytest.raises(ConfigError) as e:
        sweep.check_analysis(sweep.Analysis().with_values(values))
    assert str(e.value).startswith(needle), str(e.value)


def test_options_of_a_section_that_is_off_are_not_checked():
    sweep.check_analysis(sweep.Analysis())  # the defaults pass
    a = sweep.Analysis(identify=IdentifyOptions(max_order=0))  # no excitation: not used
    sweep.check_analysis(a)


def test_the_sweep_commands_flags_and_analysis_paths_build_the_same_options():
    """``hphjax sweep``: the named flags and ``--analysis PATH=VALUE`` (applied after them)
    give the `Analysis` that the Python API builds (nothing computed)."""
    argv = ["sweep", "--grid", "dihedral_deg=0,1", "--out", "x", "--order", "4", "--floquet",
            "--floquet-newton", "5", "--excite", "--exc-records", "6",
            "--analysis", "excitation.channels=mx,my", "--analysis", "identify.cv_tol=0.01",
            "--analysis", "floquet.residual_tol=1e-8"]
    got = analysis_from_args(cli.build_parser().parse_args(argv))
    want = sweep.Analysis(order=4,
                          floquet=sweep.FloquetOptions(newton=5, residual_tol=1e-8),
                          excitation=Excitation(records=6, channels=("mx", "my")),
                          identify=IdentifyOptions(cv_tol=0.01))
    assert got == want
    plain = analysis_from_args(cli.build_parser().parse_args(argv[:5]))
    assert plain == sweep.Analysis()


def test_rotor_speed_outputs_count_one_per_rotor_of_the_vehicle():
    """``excitation.outputs`` with ``omega`` (one output per rotor): the record-length check
    counts the vehicle's rotors (4 on the Gamera); without the vehicle that check waits for
    it (the sweep checks again with its vehicle). The bound is N4SID's with one record held
    out: ``(records - 1) x (periods - 2 i + 1) >= (m + l) 2 i`` Hankel columns with
    i = max(3, ceil(max_order / l) + 1) block rows, written out here for m = 4 channels and
    max_order = 12."""
    gamera = config.load_vehicle(preset="gamera")
    a = sweep.Analysis().with_values(["excitation.outputs=omega", "excitation.periods=20"])
    sweep.check_analysis(a)  # no vehicle: the speeds' count is unknown, the check waits
    l, m, r = 4, 4, 4  # 4 rotor speeds; 4 channels; 4 records
    i = max(3, -(-12 // l) + 1)
    s_min = min(s for s in range(2 * i, 10_000) if (r - 1) * (s - 2 * i + 1) >= (m + l) * 2 * i)
    with pytest.raises(ConfigError, match=rf"^excitation\.periods=20 is invalid: allowed "
                                          rf">= {s_min} "):
        sweep.check_analysis(a, gamera)
    sweep.check_analysis(a.with_values([f"excitation.periods={s_min}"]), gamera)
