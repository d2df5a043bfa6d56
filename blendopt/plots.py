"""Figures (matplotlib, Agg backend, saved as PNG). Only plotting lives here."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from blendopt import braking  # noqa: E402
from blendopt.io import atomic_path  # noqa: E402
from blendopt.vehicle import VehicleModel  # noqa: E402

STATE_COLOURS = {"laden": "tab:red", "unladen": "tab:blue"}


def _colour(name: str, i: int) -> str:
    return STATE_COLOURS.get(name, f"C{i + 2}")


def save(fig, path: str | Path) -> Path:
    """Save a figure atomically as PNG and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, bbox_inches="tight", format="png")
    plt.close(fig)
    return path


def braking_figure(problem, path: str | Path) -> Path:
    """Fig. 1.3 (ideal curves, K_b line, ECE line, iso-deceleration lines) and
    Fig. 1.4 (braking efficiency against grip) side by side."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5.6))
    phi = problem.brakes.front_share
    z = np.linspace(0.0, 1.2, 601)
    states = list(problem.vehicle.load_states)
    laden = VehicleModel.from_problem(problem, states[0])
    fmax = 0.0
    rmax = 0.0
    for i, name in enumerate(states):
        model = VehicleModel.from_problem(problem, name)
        f1, f2 = braking.ideal_curve_n(model, z)
        c = _colour(name, i)
        ax.plot(f1, f2, color=c, lw=2, label=f"ideal, {name} ({model.mass_kg:.0f} kg)")
        e1, e2 = braking.ece_limit_line_n(model, problem.regulation, z)
        ax.plot(e1, e2, color=c, lw=1.4, ls="--", alpha=0.8, label=f"ECE R13H limit, {name}")
        zc = float(braking.ideal_crossing_decel_g(model, phi))
        if np.isfinite(zc):
            fc = model.brake_force_demand_n(zc)
            ax.plot(phi * fc, (1 - phi) * fc, "o", color=c, ms=7)
            ax.annotate(f"{'A' if i == 0 else 'B'}: {zc:.2f} g", (phi * fc, (1 - phi) * fc),
                        textcoords="offset points", xytext=(-70, 8), color=c)
        fmax = max(fmax, float(np.nanmax(f1)))
        rmax = max(rmax, float(np.nanmax(f2)))
    # K_b line
    fline = np.linspace(0, 1.15 * laden.weight_n, 10)
    ax.plot(phi * fline, (1 - phi) * fline, color="k", lw=2,
            label=f"brake line K_b = {phi * 100:.1f}/{(1 - phi) * 100:.1f}")
    # iso-deceleration lines for the first (laden) state
    for zz in np.arange(0.1, 1.21, 0.1):
        f = laden.weight_n * zz
        ax.plot([0, f], [f, 0], color="0.75", lw=0.7, zorder=0)
        if f < fmax:
            ax.text(f - 60, 60, f"{zz:.1f} g", fontsize=7, color="0.45", ha="right")
    ax.set_xlim(0, fmax * 1.02)
    ax.set_ylim(0, rmax * 1.3)
    ax.set_xlabel("front axle brake force F_x1 [N]")
    ax.set_ylabel("rear axle brake force F_x2 [N]")
    ax.set_title("Ideal, brake-system and ECE lines (thesis Fig. 1.3)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")

    mu = np.linspace(0.05, 1.2, 400)
    for i, name in enumerate(states):
        model = VehicleModel.from_problem(problem, name)
        eff = braking.braking_efficiency(model, phi, mu)
        _, front_first = braking.lock_limited_decel(model, phi, mu)
        c = _colour(name, i)
        ax2.plot(np.where(front_first, mu, np.nan), eff, color=c, lw=2, label=f"{name}: front locks first")
        ax2.plot(np.where(front_first, np.nan, mu), eff, color=c, lw=2, ls="--", label=f"{name}: rear locks first")
    ax2.axhline(0.9, color="0.5", ls=":", lw=1)
    ax2.text(0.06, 0.905, "0.9", color="0.4", fontsize=8)
    ax2.set_xlabel("road grip mu [-]")
    ax2.set_ylabel("braking efficiency z_max / mu [-]")
    ax2.set_ylim(0.5, 1.02)
    ax2.set_title("Braking efficiency of the fixed line (thesis Fig. 1.4)\nat each grip, the deceleration reached when the first axle locks")
    ax2.grid(alpha=0.3)
    ax2.legend()
    return save(fig, path)
