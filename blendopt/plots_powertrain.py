"""Motor and battery figures (thesis Figs. 2.1-2.2, 3.3, 3.5-3.6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from blendopt.plots import plt, save


def powertrain_figures(problem, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    paths = []
    pt = problem.powertrain
    if pt is not None:
        for unit in pt.units:
            m = unit.motor
            n = np.linspace(1.0, m.max_speed_rpm * 0.999, 400)
            t_tr = m.max_torque_nm(n)
            t_rg = -m.max_regen_torque_nm(n)
            tt = np.linspace(-m.regen_peak_torque_nm, m.peak_torque_nm, 241)
            nn, tq = np.meshgrid(n, tt)
            eta = m.efficiency(tq, nn)
            inside = (tq <= m.max_torque_nm(nn) + 1e-9) & (tq >= -np.maximum(m.max_regen_torque_nm(nn), 1e-9) - 1e-9)
            eta = np.where(inside, eta, np.nan)
            fig, ax = plt.subplots(figsize=(9, 6))
            cs = ax.contourf(nn, tq, eta, levels=np.arange(0.60, 0.981, 0.02), cmap="viridis", extend="both")
            ax.contour(nn, tq, eta, levels=[0.80, 0.85, 0.90, 0.94], colors="w", linewidths=0.6)
            fig.colorbar(cs, ax=ax, label="motor + inverter efficiency [-]")
            ax.plot(n, t_tr, color="k", lw=2, label=f"traction: {m.peak_torque_nm:g} N m / {m.peak_power_w / 1e3:g} kW")
            ax.plot(n, t_rg, color="tab:red", lw=2, label=f"regen, fading to zero at {m.regen_cutoff_rpm:g} rpm")
            ax.axhline(0, color="0.3", lw=0.6)
            ax.set_xlabel("motor speed [rpm]")
            ax.set_ylabel("motor torque [N m] (regen < 0)")
            ax.set_title(f"{m.name} on the {unit.axle} axle (x{unit.count}, ratio {unit.gear_ratio:g}): envelope and "
                         "efficiency map\n(thesis Figs. 2.1, 3.5, 3.6)", fontsize=10)
            fig.text(0.01, -0.02, f"map: {m.efficiency.note}", fontsize=7, color="0.3")
            ax.legend(loc="upper right", fontsize=8)
            paths.append(save(fig, out / f"motor_{m.name}_{unit.axle}.png"))
    b = problem.battery
    if b is not None:
        soc = np.linspace(0.0, 1.0, 501)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
        a1.plot(soc * 100, b.ocv(soc), color="tab:blue", lw=2)
        a1.set_xlabel("state of charge [%]")
        a1.set_ylabel("cell open-circuit voltage [V]")
        a1.set_title(f"Cell OCV ({b.ocv.note}) (thesis Fig. 2.2)")
        a1.grid(alpha=0.3)
        a2.plot(soc * 100, b.max_charge_power_w(soc) / 1e3, color="tab:green", lw=2, label="charge (regen) limit")
        a2.plot(soc * 100, b.max_discharge_power_w(soc) / 1e3, color="tab:red", lw=2, label="discharge limit")
        for x in (b.discharge_min_soc, b.regen_full_below_soc, b.regen_max_soc):
            a2.axvline(x * 100, color="0.5", ls=":", lw=1)
        a2.set_xlabel("state of charge [%]")
        a2.set_ylabel("pack terminal power [kW]")
        a2.set_title(f"{b.cells_series}s{b.cells_parallel}p, {b.nominal_energy_kwh:.1f} kWh, "
                     f"R = {b.resistance_ohm * 1e3:.1f} mOhm: power limits (thesis Fig. 3.3)")
        a2.grid(alpha=0.3)
        a2.legend(fontsize=8)
        paths.append(save(fig, out / "battery.png"))
    return paths
