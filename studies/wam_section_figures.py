"""Figures of a study B training section: hand path, speed, interaction force, b_e and k_e."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import FigureWriter


def write_figures(run: dict, cycles: list[dict], out_dir: Path, config) -> list[str]:
    writer = FigureWriter(out_dir)
    plt, save, names = writer.plt, writer.save, writer.names
    tr, setup = run["traces"], run["setup"]
    tag = f"{config.patient}_{config.gravity}"
    title = f"{config.patient}, {config.resistance:g} N resistance, {config.gravity} gravity compensation"

    # Hand path in the reach plane (y sideways, z up), one line per cycle.
    fig, ax = plt.subplots(figsize=(6, 4.5))
    colours = plt.cm.viridis(np.linspace(0, 1, len(cycles)))
    for c, colour in zip(cycles, colours):
        inside = (tr["time"] >= (c["cycle"] - 1) * run["cycle"]) & (tr["time"] < c["cycle"] * run["cycle"])
        ax.plot(tr["wam.p"][inside, 1], tr["wam.p"][inside, 2], color=colour, lw=0.8,
                label=f"cycle {c['cycle']}" + ("" if c["completed"] else " (incomplete)"))
    for label, x in (("A", setup.x_A), ("B", setup.x_B)):
        ax.plot(x[1], x[2], "ko")
        ax.annotate(label, (x[1], x[2]), textcoords="offset points", xytext=(6, 6))
    ax.set_xlabel("y (sideways) / m")
    ax.set_ylabel("z (up) / m")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=3)
    ax.set_title(f"Hand path: {title}", fontsize=9)
    save(fig, f"hand_path_{tag}.png")

    # Speed, force, and the estimated impedance over time.
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    t = tr["time"]
    axes[0].plot(t, 100 * np.linalg.norm(tr["wam.v"], axis=1), lw=0.8, label="hand")
    axes[0].plot(t, 100 * np.linalg.norm(np.gradient(tr["cue.x"], t, axis=0), axis=1), "k--", lw=0.8, label="cue")
    axes[0].set_ylabel("speed / (cm/s)")
    axes[1].plot(t, np.linalg.norm(tr["patient.F"], axis=1), lw=0.8, label="|interaction force|")
    axes[1].plot(t, np.linalg.norm(tr["resistance.F"], axis=1), lw=0.8, label="|resistance|")
    axes[1].set_ylabel("force / N")
    axes[2].plot(t, tr["rls.b_e"], lw=0.8)
    axes[2].set_ylabel("b_e / (N s/m)")
    axes[3].plot(t, tr["rls.k_e"], lw=0.8)
    axes[3].set_ylabel("k_e / (N/m)")
    axes[3].set_xlabel("time / s")
    for ax in axes:
        ax.grid(alpha=0.3)
    for ax in axes[:2]:
        ax.legend(fontsize=7, loc="upper right")
    for ax, key in ((axes[2], "rls.b_e"), (axes[3], "rls.k_e")):
        lo, hi = np.percentile(tr[key], [2, 98])
        ax.set_ylim(lo - 0.2 * (hi - lo + 1), hi + 0.2 * (hi - lo + 1))  # hide the start-up transient
    axes[0].set_title(title, fontsize=9)
    save(fig, f"section_{tag}.png")
    return names
