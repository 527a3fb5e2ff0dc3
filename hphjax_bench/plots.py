"""The figures of a suite result (`plot_suite`): cost curves, the peers' rates, the step's
top ops and the map's time by stage, as PNG files (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from hphjax.io.plots import save


def plot_suite(res: dict, out_dir: str | Path, prefix: str = "bench") -> list[Path]:
    """PNG figures of a suite result: ``{prefix}_scaling.png`` (log-log cost curves),
    ``{prefix}_peers.png`` (vehicle-seconds per second), ``{prefix}_profile.png`` (the
    step's top ops), ``{prefix}_map_stages.png``."""
    matplotlib.use("Agg")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    dev = res.get("device", {}).get("device", "")
    sc = res.get("scaling") or {}
    curves = [c for c in (sc.get("batch_curve"), sc.get("elements_curve"),
                          sc.get("time_curve"), sc.get("devices_curve"))
              if c and len(c["rows"]) > 1]
    if not curves and res.get("rollout"):
        rows = res["rollout"]["table"]
        curves = [{"x": "batch", "rows": rows, "slope": None}]
    if curves:
        fig, axs = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.6),
                                squeeze=False)
        labels = {"batch": "batch (vehicles)", "n_elements": "elements per blade",
                  "steps": "steps (simulated time / dt)", "devices_used": "devices"}
        for ax, c in zip(axs[0], curves):
            x = np.array([r[c["x"]] for r in c["rows"]], float)
            y = np.array([r["run_s"] for r in c["rows"]], float)
            ax.loglog(x, y, "o-", label="run time (s)")
            if c["x"] in ("batch", "devices_used"):
                yv = np.array([r.get("s_per_vehicle_s", np.nan) for r in c["rows"]], float)
                ax.loglog(x, yv, "s--", label="s per vehicle-second")
            ax.set_xlabel(labels.get(c["x"], c["x"]))
            sl = c.get("slope")
            ax.set_title(f"slope {sl:.2f}" if sl is not None else "")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"hphjax rollout cost, {dev}")
        files.append(save(fig, out_dir / f"{prefix}_scaling.png"))
    pe = res.get("peers")
    if pe and pe.get("rows"):
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        names = [r["peer"] for r in pe["rows"]]
        ax.barh(names, [r["vehicle_s_per_s"] for r in pe["rows"]])
        ax.set_xscale("log")
        ax.set_xlabel("simulated vehicle-seconds per wall second")
        ax.set_title(f"batch {pe['batch']}, {pe['steps']} steps, {dev}")
        files.append(save(fig, out_dir / f"{prefix}_peers.png"))
    pr = res.get("profile")
    if pr and pr.get("ops"):
        ops = pr["ops"][::-1]

        def label(o: dict) -> str:
            # the hphjax functions, and MJX's stage (op scope) for the step's own
            fns = [x.split(":")[-1].split(".<locals>")[0] for x in o["sources"][:2]]
            stage = o.get("scope", "").removeprefix("closed_call/").split("/")[0]
            if stage.startswith(("fwd_", "euler", "rungekutta")):
                fns = [f"mjx.{stage}", *fns[:1]]
            return f"{o['name']}  ({', '.join(dict.fromkeys(fns))})"

        fig, ax = plt.subplots(figsize=(9.0, 0.32 * len(ops) + 1.6))
        ax.barh([label(o) for o in ops], [100 * o["share"] for o in ops])
        ax.set_xlabel("share of the step's op time (%)")
        ax.tick_params(axis="y", labelsize=7)
        ax.set_title(f"where a step's time goes, op by op (XLA fusions)\nbatch {pr['batch']}, "
                     f"{pr['us_per_vehicle_step']:.1f} us per vehicle-step, {dev}", fontsize=9)
        files.append(save(fig, out_dir / f"{prefix}_profile.png"))
    mp = res.get("map")
    if mp and mp.get("stages"):
        st = {k: v for k, v in mp["stages"].items() if "[" not in k}
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        ax.barh(list(st), [v["run_s"] for v in st.values()], label="run")
        ax.barh(list(st), [v["compile_s"] for v in st.values()],
                left=[v["run_s"] for v in st.values()], alpha=0.4, label="compile")
        ax.set_xlabel("s")
        ax.set_title(f"map {mp['cells']} cells: time by stage, {dev}")
        ax.legend(fontsize=7)
        files.append(save(fig, out_dir / f"{prefix}_map_stages.png"))
    return files
