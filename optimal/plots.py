"""Figures of optimal solutions, mirroring the paper's (Lu & Pierson 1995, Figs. 2-8)."""

from __future__ import annotations

import os

__all__ = ["plot_solution", "paper_figures"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_solution(result, path) -> str:
    """Altitude over F and G, Mach and throttle, alpha and load factor of one solution."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    x = result.x_ft / 1000.0
    ax = axes[0]
    ax.plot(x, result.ground_ft, color="0.5", lw=1, label="ground G")
    ax.plot(x, result.reference_altitude_ft, "k--", lw=1, label="F = G + clearance")
    ax.plot(x, result.altitude_ft, "C0", lw=1.5, label="optimal y")
    ax.set_ylabel("altitude (ft)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{result.scenario} {result.objective} ({result.throttle_mode}): "
                 f"t_f = {result.time_of_flight_s:.2f} s, J = {result.cost:.4g} s")
    ax = axes[1]
    ax.plot(x, result.mach, "C0", label="Mach")
    ax.set_ylabel("Mach")
    twin = ax.twinx()
    twin.plot(x, result.throttle, "C1", label="throttle")
    twin.set_ylabel("throttle")
    twin.set_ylim(-0.05, 1.05)
    ax = axes[2]
    ax.plot(x, result.alpha_deg, "C0", label="alpha")
    ax.set_ylabel("alpha (deg)")
    twin = ax.twinx()
    twin.plot(x, result.load_factor_g, "C2", lw=0.8, label="load factor")
    twin.set_ylabel("n (g)")
    axes[-1].set_xlabel("downrange (1000 ft)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def paper_figures(results, directory) -> list[str]:
    """The paper's figures from ``{(case, objective): result}``; returns the paths written."""
    plt = _pyplot()
    os.makedirs(directory, exist_ok=True)
    written = []

    def save(fig, name):
        path = os.path.join(directory, name)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    for case in ("paper-1", "paper-2", "paper-3"):
        tf = results.get((case, "tf"))
        mt = results.get((case, "min-time"))
        if tf is None or mt is None:
            continue
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(tf.x_ft / 1e3, tf.ground_ft, color="0.6", lw=1, label="ground G")
        ax.plot(tf.x_ft / 1e3, tf.reference_altitude_ft, "k--", lw=1, label="F")
        ax.plot(tf.x_ft / 1e3, tf.altitude_ft, "C0", label=f"TF ({tf.time_of_flight_s:.1f} s)")
        ax.plot(mt.x_ft / 1e3, mt.altitude_ft, "C3",
                label=f"min-time ({mt.time_of_flight_s:.1f} s)")
        ax.set_xlabel("downrange (1000 ft)")
        ax.set_ylabel("altitude (ft)")
        ax.set_title(f"{case}: altitude of TF and min-time over F")
        ax.legend(fontsize=8)
        save(fig, f"{case}_altitude.png")

        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for r, color, label in ((tf, "C0", "TF"), (mt, "C3", "min-time")):
            axes[0].plot(r.x_ft / 1e3, r.mach, color, label=label)
            axes[1].plot(r.x_ft / 1e3, r.throttle, color, label=label)
        axes[0].set_ylabel("Mach")
        axes[1].set_ylabel("throttle")
        axes[1].set_xlabel("downrange (1000 ft)")
        axes[0].legend(fontsize=8)
        axes[0].set_title(f"{case}: Mach and throttle")
        save(fig, f"{case}_mach_throttle.png")

        fig, ax = plt.subplots(figsize=(8, 3))
        ax.plot(tf.x_ft / 1e3, tf.alpha_deg, "C0", label="TF")
        ax.plot(mt.x_ft / 1e3, mt.alpha_deg, "C3", label="min-time")
        ax.set_xlabel("downrange (1000 ft)")
        ax.set_ylabel("alpha (deg)")
        ax.set_title(f"{case}: angle of attack")
        ax.legend(fontsize=8)
        save(fig, f"{case}_alpha.png")

    ptf = results.get(("paper-2", "ptf")) or results.get(("paper-1", "ptf"))
    if ptf is not None:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(ptf.x_ft / 1e3, ptf.reference_altitude_ft, "k--", lw=1, label="F")
        ax.plot(ptf.x_ft / 1e3, ptf.altitude_ft, "C2", label="PTF altitude")
        ax.set_xlabel("downrange (1000 ft)")
        ax.set_ylabel("altitude (ft)")
        twin = ax.twinx()
        twin.plot(ptf.x_ft / 1e3, ptf.throttle, "C1", label="throttle")
        twin.set_ylabel("throttle")
        twin.set_ylim(-0.05, 1.05)
        ax.set_title(f"{ptf.scenario}: pure terrain following (phi = 0)")
        ax.legend(fontsize=8, loc="upper left")
        save(fig, "ptf_altitude_throttle.png")

    bb = results.get(("paper-3", "tf"))
    if bb is not None and bb.piecewise_linear is not None:
        pl = bb.piecewise_linear
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.plot(pl.x_ft / 1e3, pl.throttle, "C0",
                label=f"piecewise-linear ({pl.time_of_flight_s:.2f} s)")
        ax.plot(bb.x_ft / 1e3, bb.throttle, "C3", label=f"bang-bang ({bb.time_of_flight_s:.2f} s)")
        ax.set_xlabel("downrange (1000 ft)")
        ax.set_ylabel("throttle")
        ax.set_title("paper-3 TF: piecewise-linear vs bang-bang throttle")
        ax.legend(fontsize=8)
        save(fig, "paper-3_throttle.png")
    return written
