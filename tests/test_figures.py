"""Figures show the numbers the summaries report: plotted extrema (read back from the drawn
artists, `PlotPath.plotted`, and from the PNG's text chunk) equal the summary's peak torque,
heights and spectral radii; round-off is never autoscaled into motion; z-plane floors and
zoom; colour bars labelled over their range. Synthetic numpy inputs, plus one
``shapes.TINY`` run through the CLI."""

import json
import logging
import math

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import pytest
from shapes import cli_sets

from hphjax import cli
from hphjax.analysis import performance, summary
from hphjax.cli import free_folder
from hphjax.io import plots, plots_sweep, report_text
from hphjax.sweep import labels
from hphjax.vehicle import config


def _trajectory(n=101, nr=4, roll_noise=1e-15):
    t = np.linspace(0.0, 5.0, n)
    torque = np.tile((60 + 900 * np.exp(-t / 0.1))[:, None], (1, nr))
    torque[0] = 0.0
    peak = np.abs(torque).copy()
    peak[1] = 1260.0  # the first step's torque, between samples: above every sample
    peak[1, 2] = 1259.5
    omega = np.tile((2.09 * (1 - np.exp(-t / 0.3)))[:, None], (1, nr))
    z = 0.65 - 0.25 * np.sin(np.pi * np.minimum(t, 1.0)) + 0.5 * t
    pos = np.stack([1e-14 * np.sin(t), 0 * t, z], 1)
    euler = np.stack([roll_noise * np.cos(t), 0.02 * np.sin(t), 0 * t], 1)
    return {"time": t, "pos": pos, "vel": np.gradient(pos, t, axis=0), "euler": euler,
            "rates": 1e-16 * np.ones((n, 3)), "omega": omega, "torque": torque,
            "thrust": 100 * omega, "power": torque * omega, "torque_peak": peak,
            "finite": np.ones(n, bool)}


def test_rotor_figure_peak_is_the_summary_peak(tmp_path):
    tr = _trajectory()
    s = summary.summarize(tr)
    p = plots.rotor_response(tr, tmp_path / "rotors.png")
    assert s["peak_torque_Nm"] == 1260.0 and np.max(tr["torque"]) < 1000
    assert p.plotted["peak_torque_Nm"] == pytest.approx(s["peak_torque_Nm"], rel=1e-12)
    assert p.plotted["peak_torque_time_s"] == pytest.approx(tr["time"][1])
    assert plots.read_plotted(p) == json.loads(json.dumps(p.plotted))


def test_time_response_extrema_and_round_off_floor(tmp_path):
    tr = _trajectory()
    s = summary.summarize(tr)
    p = plots.time_response(tr, tmp_path / "tr.png")
    for k in ("min_height_m", "max_height_m", "max_roll_deg", "max_pitch_deg",
              "max_rate_rad_s"):
        assert p.plotted[k] == pytest.approx(s[k], rel=1e-12, abs=1e-300), k


def test_figures_of_merit_by_hand_numpy_and_traced():
    """The figures of merit, one definition for the sweep's fields and the summary: the
    synthetic response's written out here sample by sample equal those of numpy (the
    summary) and of jax.numpy (the sweep's traced cell); each is a labelled sweep field and
    a summary key."""
    tr = _trajectory()
    S, nr = tr["omega"].shape
    n = max(1, int(S * 0.1))
    last = range(S - n, S)
    x0, y0 = tr["pos"][0][0], tr["pos"][0][1]
    drift = [math.hypot(p[0] - x0, p[1] - y0) for p in tr["pos"]]
    want = {
        "steady_thrust_N": sum(sum(tr["thrust"][i]) for i in last) / n,
        "steady_power_W": sum(sum(tr["power"][i]) for i in last) / n,
        "steady_height_m": sum(tr["pos"][i][2] for i in last) / n,
        "min_height_m": min(p[2] for p in tr["pos"]),
        "max_height_m": max(p[2] for p in tr["pos"]),
        "max_drift_m": max(drift), "final_drift_m": drift[-1],
        "final_speed_m_s": math.sqrt(sum(v * v for v in tr["vel"][-1])),
        "max_attitude_deg": max(max(abs(e[0]), abs(e[1])) for e in tr["euler"]) * 180 / math.pi,
        "max_rate_rad_s": max(abs(r) for row in tr["rates"] for r in row),
        "peak_torque_Nm": 1260.0,
        "steady_rpm": sum(sum(tr["omega"][i]) for i in last) / (n * nr) * 30 / math.pi,
    }
    s = summary.summarize(tr)
    for xp in (np, jnp):
        got = summary.figures_of_merit(tr, xp=xp)
        assert set(got) == set(want)
        for k, v in want.items():
            assert float(got[k]) == pytest.approx(v, rel=1e-12, abs=1e-15), (xp.__name__, k)
            assert s[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k
    assert set(want) <= set(labels.UNITS) and set(want) <= set(labels.DESCRIPTIONS)


def test_floor_span_keeps_round_off_flat():
    fig, ax = plt.subplots()
    ax.plot([0, 1, 2], [1e-13, -2e-13, 3e-13], label="roll")
    assert plots.floor_span(ax, "deg")
    lo, hi = ax.get_ylim()
    assert hi - lo >= plots.MIN_SPAN["deg"] * (1 - 1e-9)
    assert any("motion below 0.001 deg" in t.get_text() for t in ax.texts)
    assert "flat" in ax.get_lines()[0].get_label()
    fig2, ax2 = plt.subplots()
    ax2.plot([0, 1], [0.0, 2.0], label="z")
    assert not plots.floor_span(ax2, "m")
    plt.close("all")


def test_zplane_radius_floor_and_zoom(tmp_path):
    z_id = np.array([1.0008, 0.9135, 0.9641], complex)
    mu = np.array([0.9594 * np.exp(0.2j), 0.9594 * np.exp(-0.2j), 0.944, 0.48, 5.6e-5,
                   1.3e-17, 9.7e-18, -9.7e-18], complex)
    T, dt = 1.5, 0.05
    p = plots.zplane({"identified": z_id}, tmp_path / "z.png", floquet=(mu, T),
                     dt_sample=dt)
    rad = p.plotted["spectral_radius"]
    assert rad["identified"] == pytest.approx(np.max(np.abs(z_id)), rel=1e-12)
    assert rad["exact (Floquet)"] == pytest.approx(np.max(np.abs(mu)), rel=1e-9)
    assert p.plotted["dropped"] == {"identified": 0, "exact (Floquet)": 3}
    # tight enough to see 1.0008 against the circle: 8e-4 is >= 10 % of the half-width
    assert 8e-4 / p.plotted["zoom_half_width"] >= 0.1
    assert plots.read_plotted(p)["spectral_radius"] == pytest.approx(rad)


def test_zplane_requires_sample_time_for_floquet(tmp_path):
    with pytest.raises(ValueError, match="dt_sample"):
        plots.zplane({}, tmp_path / "z.png", floquet=(np.ones(2), 1.5))


def test_colorbar_ticks_cover_both_sides():
    ticks, fmt = plots_sweep.colorbar_ticks(0.9969, 1.02)
    labels = [fmt.format(x=t) for t in ticks]
    assert ticks[0] == 0.9969 and ticks[-1] == 1.02 and 1.0 in ticks
    assert sum(t < 1 for t in ticks) >= 3 and len(set(labels)) == len(labels)
    assert labels[0] == "0.9969"


def test_stability_map_plots_the_range_the_summary_gives(tmp_path):
    x, y = np.linspace(-5, 5, 6), np.linspace(-1, 1, 5)
    rho = 0.9969 + 0.005 * (x[:, None] + 5) / 10 + 0.01 * (y[None, :] + 1) / 2
    p = plots_sweep.stability_map(x, y, rho, tmp_path / "m.png")
    assert p.plotted["rho_range"] == pytest.approx([np.nanmin(rho), np.nanmax(rho)])
    ticks = p.plotted["colorbar_ticks"]
    assert min(ticks) == pytest.approx(np.nanmin(rho)) and max(ticks) == pytest.approx(
        np.nanmax(rho))


def test_eigen_curves_range_is_the_sweep_summary_range(tmp_path):
    x = np.linspace(-5, 5, 11)
    eig = (1 + 0.001 * x[:, None] * np.array([1, 0.5, -0.2])) * np.exp(1j * 0.1)
    mu = np.stack([0.95 + 0.01 * x, 0.8 + 0 * x, 1e-17 + 0 * x], axis=1).astype(complex)
    p = plots_sweep.eigen_curves(x, eig, tmp_path / "e.png", mu_fl=mu, dt_sample=0.05,
                                 period=1.5)
    assert p.plotted["mu_below_floor_per_cell"] == 1  # not drawn as a pole at 0.27
    rho_id = np.max(np.abs(eig), axis=1)  # what the sweep stores and summarises
    assert p.plotted["rho_id_range"][1] == pytest.approx(rho_id.max())
    assert p.plotted["rho_fl_range"] == pytest.approx([np.abs(mu).max(1).min(),
                                                       np.abs(mu).max()])


def test_thumbnails_time_label_note_and_floor(tmp_path):
    t = np.linspace(0, 50, 40)
    pos = np.zeros((3, 40, 3))
    pos[..., 2] = 1e-13 * np.sin(t)
    eul = 1e-15 * np.ones((3, 40, 3))
    calls = []
    orig = plt.Figure.savefig

    def spy(fig, *a, **k):
        calls.append(fig)
        return orig(fig, *a, **k)

    plt.Figure.savefig = spy
    try:
        p = plots_sweep.thumbnails(t, pos, eul, ["a", "b", "c"], tmp_path / "t.png",
                                   note="cells 0, 5, 10 of 0..10; the other 8 are left out")
    finally:
        plt.Figure.savefig = orig
    fig = calls[0]
    assert "left out" in fig._suptitle.get_text()
    assert any(a.get_xlabel() == "time (s)" for a in fig.axes)
    texts = [t.get_text() for a in fig.axes for t in a.texts]
    assert any("motion below 0.001 m" in s for s in texts)
    assert any("motion below 0.001 deg" in s for s in texts)
    assert len(p.plotted["cells"]) == 3


def test_tuning_plot_one_axis_per_parameter(tmp_path):
    hist = [{"iter": i, "radius": 0.97 - 0.001 * i, "objective": 0.97 - 0.001 * i,
             "constraints": {"power": -0.1}, "theta": [-5 + 0.1 * i, 1.0 + 0.01 * i]}
            for i in range(4)]
    p = plots.tuning_convergence(hist, ["dihedral_deg", "pitch_scale"], tmp_path / "c.png",
                                 units=["deg", ""])
    assert p.plotted["last_theta"] == pytest.approx([-4.7, 1.03])


def test_tornado_names_multipliers(tmp_path):
    p = plots.tornado(["a", "b"], ["|mu| roll per period T = 1.5 s = 0.959"],
                      [[0.1, -0.3]], tmp_path / "t.png")
    assert p.plotted["max_abs_elasticity"] == {"|mu| roll per period T = 1.5 s = 0.959": 0.3}


def test_simulate_figures_match_summary(tmp_path, capsys):
    """One TINY run through the CLI (its shared rollout): rotors.png's peak and
    time_response.png's heights are the JSON summary's numbers."""
    rc = cli.main(["simulate", "--preset", "gamera", *cli_sets(), "--out", str(tmp_path),
                   "--json"])
    assert rc == 0
    out = capsys.readouterr().out
    s = json.loads(out[out.index("{"):])  # (tolerates a stray line before the JSON)
    rot = plots.read_plotted(tmp_path / "rotors.png")
    assert rot["peak_torque_Nm"] == pytest.approx(s["peak_torque_Nm"], rel=1e-12)
    assert s["peak_torque_Nm"] > 1000
    trp = plots.read_plotted(tmp_path / "time_response.png")
    assert trp["min_height_m"] == pytest.approx(s["min_height_m"], rel=1e-12)
    assert trp["max_height_m"] == pytest.approx(s["max_height_m"], rel=1e-12)


# --------------------------------------------------------------------------- text output


def _stability_result():
    return {"vehicle": "gamera", "order": 2, "sample_dt_s": 0.05, "window_s": [5.0, 50.0],
            "identified": {"eigenvalues": [{"re": 1.0008, "im": 0.0}],
                           "spectral_radius": 1.0008, "verdict": "unstable",
                           "modes": [{"z": {"re": 1.0008, "im": 0.0}, "abs_z": 1.0008,
                                      "s": {"re": 0.016, "im": 0.0}, "f_n_hz": 0.0026,
                                      "damping_ratio": -1.0, "pair": False,
                                      "dominant_output": "z"}]},
            "floquet": {"available": True, "period_s": 1.5, "orbit_residual": 2e-12,
                        "verdict": "stable", "spectral_radius": 0.9594,
                        "neutral_directions_removed": ["x", "y"],
                        "multipliers": [{"z": {"re": 0.9594, "im": 0.0}, "abs_z": 0.9594,
                                         "s": {"re": -0.0276, "im": 0.0},
                                         "f_n_hz": 0.0044, "damping_ratio": 1.0,
                                         "pair": False},
                                        {"z": {"re": 1e-17, "im": 0.0}, "abs_z": 1e-17,
                                         "s": {"re": -26.0, "im": 0.0},
                                         "f_n_hz": 4.1, "damping_ratio": 1.0,
                                         "pair": False}],
                        "agreement": []},
            "summary": {"peak_torque_Nm": 1259.8, "min_height_m": 0.4}, "files": ["a.png"]}


def test_stability_text_is_a_table():
    txt = report_text.render("stability", _stability_result())
    assert "UNSTABLE, max |z| = 1.00080 per 0.05 s" in txt
    assert "STABLE, max |mu| = 0.95940 per period" in txt and "T = 1.5 s" in txt
    assert "doubles in 43.3 s" in txt and "halves in 25.1 s" in txt
    assert "1 multipliers with |mu| < 1e-08" in txt and "{'" not in txt
    assert "peak drive torque" in txt and "1259.8 N m" in txt


def test_text_of_every_command_renders():
    for cmd, res in [("simulate", {"peak_torque_Nm": 1260.0, "files": ["x"]}),
                     ("performance", {"thrust_N": 79.1, "CT": 0.0032}),
                     ("sweep", {"dims": ["a"], "shape": [3], "n_cells": 3,
                                "status": {"ok": 3}, "rho_id_range": [0.99, 1.01]}),
                     ("sensitivity", {"vehicle": "g", "spectral_radius": 0.95}),
                     ("presets", {"presets": ["g"], "descriptions": {"g": "a quad"}})]:
        txt = report_text.render(cmd, res)
        assert txt.strip() and "{'" not in txt, (cmd, txt)


def test_every_performance_key_has_a_label_and_unit():
    """`hphjax performance` text: each key of `hover_performance` is labelled (none printed as
    its raw key), the OGE/IGE quantities say which, and dimensional ones carry their unit."""
    res = performance.hover_performance(config.load_vehicle("gamera"), height_ratio=0.1)
    missing = [k for k in res if k not in report_text._LABELS]
    assert not missing, missing
    for k in res:
        label, unit = report_text._LABELS[k]
        if k.endswith(("_oge", "_oge_N", "_oge_Nm", "_oge_W")):
            assert "OGE" in label, (k, label)
        if k.endswith(("_N", "_Nm", "_W", "_m")):
            assert unit, k
    txt = report_text.render("performance", res)
    assert "ideal power IGE (kG x OGE ideal)" in txt and "figure of merit, OGE" in txt
    assert "hub height above the ground" in txt and "0.65 m" in txt


def test_presets_listed_with_descriptions(capsys):
    assert cli.main(["presets"]) == 0
    lines = {ln.split(None, 1)[0]: ln for ln in capsys.readouterr().out.splitlines() if ln}
    for name in config.presets():
        assert len(lines[name].split(None, 1)[1]) > 20, lines[name]


def test_base_with_fewer_rotors_warns(tmp_path, capsys, caplog, monkeypatch):
    """The library warns on its module's logger (nothing on stderr of its own); the CLI shows
    the warning on stderr, once, with its prefix."""
    f = tmp_path / "one.toml"
    f.write_text('base = "gamera"\nname = "one"\n[[rotors]]\nname = "solo"\n'
                 'position = [0.0, 0.0, 0.0]\n')
    assert config.load_vehicle(path=f).n_rotors == 1
    warned = [r for r in caplog.records if r.name == "hphjax.vehicle.config"]
    assert len(warned) == 1 and warned[0].levelno == logging.WARNING
    assert "1 [[rotors]]" in warned[0].getMessage()
    assert "all 4 rotors" in warned[0].getMessage()
    assert capsys.readouterr().err == ""
    caplog.clear()
    config.load_vehicle(preset="da_vinci_iii_reported")  # same count: no warning
    assert not caplog.records
    monkeypatch.chdir(tmp_path)
    assert cli.main(["export-mjcf", "--config", str(f)]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if "[[rotors]]" in x]
    assert len(err) == 1 and err[0].startswith("hphjax: warning: ")
    assert "its 1 [[rotors]] replace all 4 rotors" in err[0]


def test_export_mjcf_default_under_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["export-mjcf", "--preset", "gamera"]) == 0
    assert (tmp_path / "runs" / "mjcf" / "gamera.xml").stat().st_size > 1000
    assert list(tmp_path.glob("*.xml")) == []


def test_simulate_default_folder_is_never_overwritten(tmp_path):
    base = tmp_path / "runs" / "simulate"
    assert free_folder(base) == base
    base.mkdir(parents=True)
    assert free_folder(base) == base  # empty: reused
    (base / "trajectory.npz").write_text("x")
    assert free_folder(base) == tmp_path / "runs" / "simulate_2"
    (tmp_path / "runs" / "simulate_2").mkdir()
    assert free_folder(base) == tmp_path / "runs" / "simulate_3"


def test_performance_writes_json_and_figure(tmp_path, capsys):
    assert cli.main(["performance", "--preset", "gamera", "--rpm", "18", "--out",
                     str(tmp_path), "--json"]) == 0
    out = capsys.readouterr().out
    out = json.loads(out[out.index("{"):])
    saved = json.loads((tmp_path / "performance.json").read_text())
    assert saved["result"]["thrust_N"] == pytest.approx(out["thrust_N"])
    assert plots.read_plotted(tmp_path / "performance.png")["thrust_N"] == pytest.approx(
        out["thrust_N"])


def test_help_has_no_rst_backticks(capsys):
    p = cli.build_parser()
    texts = [p.format_help()]
    for action in p._subparsers._group_actions:
        texts += [sp.format_help() for sp in action.choices.values()]
    assert not [t for t in texts if "`" in t]


def test_plot_sweep_thumbnails_name_the_cells_left_out(tmp_path):
    n, T = 5, 20
    rng = np.random.default_rng(1)
    eig = 0.99 + 0.01 * rng.random((n, 3)) + 0j
    arrays = {"coord:dihedral_deg": np.linspace(-2, 2, n), "eig_id": eig,
              "rho_id": np.abs(eig).max(1), "status": np.zeros(n, int),
              "coord:thumb_time": np.linspace(0, 10, T),
              "thumb_pos": rng.normal(size=(n, T, 3)), "thumb_euler": 1e-16 * np.ones((n, T, 3))}
    meta = {"dims": ["dihedral_deg"], "shape": [n], "vehicle": {"name": "v"},
            "grid": {"axes": [{"name": "dihedral_deg", "unit": "deg"}]},
            "status_codes": {"0": "ok"}, "dt_sample": 0.05}
    files = plots_sweep.plot_sweep(tmp_path, arrays, meta, cells=[0, 3])
    thumbs = plots.read_plotted([f for f in files if f.name == "thumbnails.png"][0])
    assert "left out: 1, 2, 4" in thumbs["note"] and len(thumbs["cells"]) == 2
    eigp = plots.read_plotted([f for f in files if f.name == "eigenvalues.png"][0])
    assert eigp["rho_id_range"][1] == pytest.approx(arrays["rho_id"].max())
