"""Cycle-analysis figures (thesis Figs. 2.5-2.13, 5.9, 5.11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from blendopt.plots import plt, save
from blendopt.units import KMH_PER_MPS


def _twin_power_time(ax, cycle, power_w, colour, label):
    t = cycle.time_s[:-1] + np.diff(cycle.time_s) / 2
    ax.plot(t, power_w / 1e3, color=colour, lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{label} power at the wheels [kW]")
    ax.grid(alpha=0.3)


def cycle_figures(cycle, analysis: dict, outdir: str | Path) -> list[Path]:
    """Write every cycle-analysis figure into ``outdir``; returns the paths."""
    out = Path(outdir)
    name = cycle.name
    st = analysis["stats"]
    wp = analysis["wheel_power"]
    paths = []

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    a1.plot(cycle.time_s, cycle.speed_mps * KMH_PER_MPS, color="tab:blue", lw=1)
    a1.set_ylabel("speed [km/h]")
    a1.set_title(f"{name}: speed and acceleration (thesis Figs. 2.5-2.6) - {st['distance_km']:.2f} km, "
                 f"v_max {st['max_speed_kmh']:.1f} km/h")
    t = cycle.time_s[:-1] + np.diff(cycle.time_s) / 2
    a2.plot(t, wp.accel_mps2 / 9.81, color="tab:red", lw=0.8)
    a2.axhline(0, color="0.5", lw=0.6)
    a2.set_ylabel("acceleration [g]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    paths.append(save(fig, out / f"{name}_speed_profile.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    vk = analysis["speeds_mps"] * KMH_PER_MPS
    ax.plot(vk, analysis["braking_below_speed_pct"], color="tab:red", lw=2)
    for v_mark in (15.0,):
        pct = float(np.interp(v_mark, vk, analysis["braking_below_speed_pct"]))
        ax.plot([v_mark, v_mark, 0], [0, pct, pct], color="0.4", ls=":", lw=1)
        ax.annotate(f"{pct:.1f} % below {v_mark:g} km/h", (v_mark, pct), xytext=(8, -14), textcoords="offset points")
    ax.set_xlabel("vehicle speed [km/h]")
    ax.set_ylabel("braking energy below this speed [%]")
    ax.set_title(f"{name}: braking energy below a given speed (Figs. 2.7, 2.12)")
    ax.grid(alpha=0.3)
    ax.set_xlim(0, vk.max())
    ax.set_ylim(0, 100)
    paths.append(save(fig, out / f"{name}_braking_energy_below_speed.png"))

    for kind, colour, fig_ref in (("braking", "tab:red", "Figs. 2.8, 2.11"), ("traction", "tab:green", "Fig. 2.13")):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
        pw = analysis[f"powers_{kind}_w"] / 1e3
        a1.plot(pw, analysis[f"{kind}_not_covered_pct"], color=colour, lw=2)
        for p_mark in (15.0, 30.0):
            pct = float(np.interp(p_mark, pw, analysis[f"{kind}_not_covered_pct"]))
            a1.plot([p_mark, p_mark], [0, pct], color="0.4", ls=":", lw=1)
            right = p_mark > 0.6 * pw.max()
            a1.annotate(f"{p_mark:g} kW: {pct:.1f} % not covered", (p_mark, pct), xytext=(-6 if right else 6, 6),
                        textcoords="offset points", ha="right" if right else "left")
        a1.set_xlabel(f"{kind} power limit [kW]")
        a1.set_ylabel(f"{kind} energy above the limit [%]")
        a1.set_ylim(0, 100)
        a1.grid(alpha=0.3)
        a1.set_title(f"{name}: {kind} energy not covered under a power ({fig_ref})")
        power = wp.braking_power_w if kind == "braking" else wp.traction_power_w
        _twin_power_time(a2, cycle, power, colour, kind)
        a2.set_title(f"{kind} power over the cycle")
        paths.append(save(fig, out / f"{name}_{kind}_power_coverage.png"))

    fig, ax = plt.subplots(figsize=(8, 4.8))
    edges = analysis["speed_bin_edges_kmh"]
    ax.bar(edges[:-1], analysis["max_braking_power_per_bin_w"] / 1e3, width=np.diff(edges), align="edge",
           color="tab:orange", alpha=0.7, edgecolor="k", label="max braking power in the speed bin")
    if "cover_100_w" in analysis:
        vb = analysis["base_speed_mps"]
        shape = np.minimum(analysis["speeds_mps"] / vb, 1.0)
        ax.plot(vk, analysis["cover_100_w"] * shape / 1e3, color="k", lw=2,
                label=f"motor profile covering 100 % ({analysis['cover_100_w'] / 1e3:.1f} kW)")
        ax.plot(vk, analysis["cover_90_w"] * shape / 1e3, color="tab:red", lw=2,
                label=f"motor profile covering 90 % ({analysis['cover_90_w'] / 1e3:.1f} kW)")
    if "regen_envelope_w" in analysis:
        ax.plot(vk, analysis["regen_envelope_w"] / 1e3, color="tab:blue", lw=1.5, ls="--",
                label="this car's regen envelope at the wheels")
    ax.set_xlabel("vehicle speed [km/h]")
    ax.set_ylabel("braking power at the wheels [kW]")
    ax.set_title(f"{name}: braking power against speed (Figs. 2.9, 2.10)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(save(fig, out / f"{name}_braking_power_vs_speed.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    e = analysis["decel_edges_g"]
    ax.bar(e[:-1], analysis["braking_energy_by_decel_kwh"] * 1e3, width=np.diff(e), align="edge",
           color="tab:purple", alpha=0.75, edgecolor="k")
    ax.set_xlabel("deceleration [g]")
    ax.set_ylabel("braking energy at the wheels [Wh]")
    ax.set_title(f"{name}: braking energy by deceleration (Fig. 5.11)")
    ax.grid(alpha=0.3)
    paths.append(save(fig, out / f"{name}_braking_energy_by_decel.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    speeds = analysis["start_speeds_kmh"]
    if speeds.size:
        ax.hist(speeds, bins=np.arange(0, speeds.max() + 10, 10).tolist(), color="tab:cyan", edgecolor="k")
    ax.set_xlabel("speed at the start of braking [km/h]")
    ax.set_ylabel("number of braking events")
    ax.set_title(f"{name}: speed at braking start, {speeds.size} events (Fig. 5.9)")
    ax.grid(alpha=0.3)
    paths.append(save(fig, out / f"{name}_braking_start_speed.png"))
    return paths
