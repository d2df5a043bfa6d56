"""Simulation figures (thesis Figs. 2.28-2.29, 4.2-4.3, 4.6-4.8, 4.11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from blendopt.plots import plt, save
from blendopt.units import J_PER_KWH

COLOURS = {
    "friction": "0.5",
    "parallel": "tab:red",
    "parallel_basic": "tab:orange",
    "series_ideal": "tab:cyan",
    "series_fwd": "tab:blue",
    "series_max_regen": "tab:green",
}


def _c(name):
    return COLOURS.get(name, "tab:purple")


def _pairs(results):
    cycles = list(dict.fromkeys(c for c, _ in results))
    strategies = list(dict.fromkeys(s for _, s in results))
    return cycles, strategies


def stop_efficiencies(trace):
    """(decel_g, eta_b) of each braking event: regen at the battery over braking energy."""
    braking = trace.wheel_force_n < 0
    edges = np.diff(np.concatenate([[0], braking.astype(int), [0]]))
    out = []
    for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
        sl = slice(a, b)
        e_b = np.sum(-trace.wheel_force_n[sl] * trace.v_mid_mps[sl] * trace.dt_s[sl])
        e_r = np.sum(np.maximum(-trace.battery_power_w[sl], 0) * trace.dt_s[sl])
        if e_b > 1e3:
            out.append((float(np.median(trace.decel_demand_g[sl])), 100 * e_r / e_b))
    return out


def simulation_figures(problem, results: dict, outdir: str | Path) -> list[Path]:
    """All figures for a set of runs keyed by (cycle, strategy)."""
    out = Path(outdir)
    cycles, strategies = _pairs(results)
    paths = []
    for cyc in cycles:
        runs = {s: results[(cyc, s)] for s in strategies if (cyc, s) in results}
        fig, ax = plt.subplots(figsize=(9, 4.5))
        for s, r in runs.items():
            ax.plot(r.trace.time_s, r.trace.soc * 100, color=_c(s), lw=1.4, label=f"{s}: {r.kpis['soc_end'] * 100:.2f} %")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("state of charge [%]")
        ax.set_title(f"{cyc}: SoC per strategy (thesis Figs. 4.6, 4.10)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(save(fig, out / f"{cyc}_soc.png"))

        fig, ax = plt.subplots(figsize=(9, 4.5))
        any_run = next(iter(runs.values())).trace
        tm = any_run.time_s[1:]
        brk = np.cumsum(np.maximum(-any_run.wheel_force_n, 0) * any_run.v_mid_mps * any_run.dt_s) / J_PER_KWH
        ax.plot(tm, brk, color="k", lw=2, label=f"braking energy at the wheels ({brk[-1]:.3f} kWh)")
        for s, r in runs.items():
            if s == "friction":
                continue
            tr = r.trace
            reg = np.cumsum(np.maximum(-tr.battery_power_w, 0) * tr.dt_s) / J_PER_KWH
            ax.plot(tr.time_s[1:], reg, color=_c(s), lw=1.4,
                    label=f"{s}: regenerated {reg[-1]:.3f} kWh, eta_b {r.kpis['braking_efficiency_pct']:.1f} %")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("cumulative energy [kWh]")
        ax.set_title(f"{cyc}: braking and regenerated energy (thesis Fig. 4.7)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(save(fig, out / f"{cyc}_energy.png"))

        pair = [s for s in ("series_max_regen", "series_fwd", "parallel") if s in runs][:2]
        if len(pair) == 2 or (pair and "parallel" in runs):
            if "parallel" not in pair and "parallel" in runs:
                pair = [pair[0], "parallel"]
            paths += _split_and_pedal(problem, cyc, {s: runs[s] for s in pair}, out)
        if cyc == "decel_test":
            paths += _decel_test(problem, runs, out)

    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(cycles) * max(len(strategies) - 1, 1) / 2), 4.5))
    shown = [s for s in strategies if s != "friction"]
    width = 0.8 / max(len(shown), 1)
    for i, s in enumerate(shown):
        vals = [results[(c, s)].kpis["braking_efficiency_pct"] if (c, s) in results else np.nan for c in cycles]
        x = np.arange(len(cycles)) + (i - (len(shown) - 1) / 2) * width
        bars = ax.bar(x, vals, width=width, color=_c(s), label=s)
        ax.bar_label(bars, fmt="%.1f", fontsize=7)
    ax.set_xticks(np.arange(len(cycles)), cycles)
    ax.set_ylabel("braking efficiency eta_b [%]")
    ax.set_title("Braking efficiency per strategy and cycle (thesis Figs. 4.8, 4.11)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    paths.append(save(fig, out / "braking_efficiency.png"))
    return paths


def _split_and_pedal(problem, cyc, runs, out):
    paths = []
    first = next(iter(runs.values())).trace
    braking = first.wheel_force_n < 0
    edges = np.diff(np.concatenate([[0], braking.astype(int), [0]]))
    events = list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True))
    if not events:
        return paths
    energy = [np.sum(-first.wheel_force_n[a:b] * first.v_mid_mps[a:b] * first.dt_s[a:b]) for a, b in events]
    a, b = events[int(np.argmax(energy))]
    a, b = max(a - 3, 0), min(b + 3, first.dt_s.size)
    fig, axes = plt.subplots(1, len(runs), figsize=(6 * len(runs), 4.2), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, (s, r) in zip(axes, runs.items(), strict=True):
        tr = r.trace
        t = tr.time_s[a:b]
        ax.stackplot(t, tr.regen_front_n[a:b], tr.friction_front_n[a:b], tr.friction_rear_n[a:b],
                     labels=["regen front", "friction front", "friction rear"],
                     colors=["tab:green", "tab:red", "tab:blue"], alpha=0.8, step="post")
        ax.set_title(f"{s}")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("brake force at the tyres [N]")
    axes[0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"{cyc}: friction/regen split in the most energetic stop (thesis Fig. 2.28)")
    paths.append(save(fig, out / f"{cyc}_force_split.png"))

    fig, ax = plt.subplots(figsize=(9, 4))
    for s, r in runs.items():
        tr = r.trace
        pedal = tr.decel_demand_g + tr.pedal_compensation_g
        ax.step(tr.time_s[a:b], pedal[a:b], where="post", color=_c(s), lw=1.6,
                label=f"{s}: max extra pedal {r.kpis['pedal_compensation_max_g']:.3f} g over the cycle")
    ax.step(first.time_s[a:b], first.decel_demand_g[a:b], where="post", color="k", ls=":", lw=1, label="demanded deceleration")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("brake pedal (as deceleration) [g]")
    ax.set_title(f"{cyc}: brake pedal input, series vs parallel (thesis Fig. 2.29)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(save(fig, out / f"{cyc}_pedal.png"))
    return paths


def _decel_test(problem, runs, out):
    paths = []
    pt = problem.powertrain
    fig, ax = plt.subplots(figsize=(10, 4.2))
    for s, r in runs.items():
        if s == "friction" or pt is None:
            continue
        unit = pt.axle_units("front")[0] if pt.axle_units("front") else pt.units[0]
        tr = r.trace
        torque = -(tr.regen_front_n + tr.regen_rear_n) * pt.wheel_radius_m * unit.transmission_efficiency / unit.gear_ratio
        ax.plot(tr.time_s[1:], torque, color=_c(s), lw=1.3, label=s)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("motor torque [N m] (regen < 0)")
    ax.set_title("Constant-deceleration stops from 60 km/h: motor torque (thesis Fig. 4.2)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(save(fig, out / "decel_test_motor_torque.png"))

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for s, r in runs.items():
        if s == "friction":
            continue
        eff = stop_efficiencies(r.trace)
        if eff:
            z, e = zip(*sorted(eff), strict=True)
            ax.plot(z, e, "o-", color=_c(s), label=s)
    ax.set_xlabel("deceleration of the stop [g]")
    ax.set_ylabel("braking efficiency of the stop [%]")
    ax.set_title("Braking efficiency per stop (thesis Fig. 4.3)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(save(fig, out / "decel_test_braking_efficiency.png"))
    return paths
