"""Figures of study A, like the paper's Figs. 2-4, plus error against iteration."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import FigureWriter

JOINTS = ["shoulder abd.", "shoulder flex.", "elbow flex.", "forearm sup.", "wrist flex."]
LABEL = {"nilc": "NILC", "ilc": "PID-type ILC", "norm-optimal": "norm-optimal ILC"}
STYLE = {"nilc": "-", "ilc": "--", "norm-optimal": ":"}


def write_figures(runs: dict, out_dir: Path, config) -> list[str]:
    writer = FigureWriter(out_dir, rect=(0, 0, 1, 0.96))
    plt, save, names = writer.plt, writer.save, writer.names

    done = {k: r for k, r in runs.items() if r["rms_error"]}
    if not done:
        return names
    tag = f"{config.start}"

    # Fig. 2: tracking after the last iteration.
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    for j, ax in enumerate(axes):
        any_run = next(iter(done.values()))
        ax.plot(any_run["time"], any_run["q_d"][:, j], "k--", lw=1.2, label="desired")
        for kind, run in done.items():
            last = max(run["traces"])
            ax.plot(run["time"], run["traces"][last]["q"][:, j], lw=1, label=f"{LABEL[kind]} (it. {last})")
        ax.set_ylabel(f"q{j + 1} / rad\n{JOINTS[j]}", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("time / s")
    fig.suptitle(f"Tracking after the last iteration ({tag} start, spasm {config.spasm})")
    save(fig, f"fig2_tracking_{tag}.png")

    # Figs. 3-4: error over time for selected iterations.
    for number, kind in ((3, "ilc"), (4, "nilc")):
        if kind not in done:
            continue
        run = done[kind]
        fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
        for j, ax in enumerate(axes):
            for iteration, trace in sorted(run["traces"].items()):
                ax.plot(run["time"], trace["error"][:, j], lw=0.9, label=f"iteration {iteration}")
            ax.set_ylabel(f"e{j + 1} / rad", fontsize=8)
            ax.axvline(config.T0, color="grey", lw=0.6, ls=":")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7, ncol=3)
        axes[-1].set_xlabel("time / s  (dotted: spasm onset)")
        fig.suptitle(f"{LABEL[kind]}: tracking error over the trial ({tag} start)")
        save(fig, f"fig{number}_error_{kind}_{tag}.png")

    # Error norms against iteration.
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for kind, run in done.items():
        it = np.arange(1, len(run["rms_error"]) + 1)
        for j in range(5):
            style = STYLE[kind]
            axes[0].semilogy(it, np.array(run["rms_error"])[:, j], style, color=f"C{j}",
                             label=f"{LABEL[kind]} q{j + 1}")
            axes[1].semilogy(it, np.array(run["max_error"])[:, j], style, color=f"C{j}")
    axes[0].set_ylabel("RMS error / rad")
    axes[1].set_ylabel("max |error| / rad")
    axes[1].set_xlabel("iteration")
    axes[0].legend(fontsize=6, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"Error against iteration (solid NILC, dashed PID-type ILC, dotted "
                 f"norm-optimal; {tag} start)")
    save(fig, f"error_vs_iteration_{tag}.png")
    return names
