"""Figures: ``midline.png``, the body seen from above over one or two beats (paper Fig. 4);
``envelope.png``, ``fitness.png``, ``champion.png``; ``group.png``, a tank's group metrics over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from .analysis import outline_nodes
from .kinematics import SwimKinematics
from .outputs import atomic_write
from .trajectory import Trajectory

matplotlib.use("Agg")  # files only, no display

__all__ = ["plot_champion", "plot_envelope", "plot_fitness", "plot_group", "plot_midline"]


def _pyplot():
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> None:
    """Write the figure atomically (a hidden temporary file beside ``path``, then a rename)."""
    fig.tight_layout()
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110))
    finally:
        _pyplot().close(fig)


def plot_midline(
    traj: Trajectory,
    summary: SwimKinematics,
    path: str | Path,
    frequency: float,
    fish: int = 0,
    beats: float = 1.0,
    snapshots: int = 8,
) -> None:
    """Top views of fish ``fish`` at ``snapshots`` instants over the last ``beats`` beats.

    Left: a film strip (snapshot k drawn k rows down, at its true x, numbered in time order as
    in the paper's Fig. 4). Right: the same outlines overlaid about the outline's centroid, the
    envelope of the tail's sweep. The nose and tail-tip lateral excursions of ``summary``
    (:func:`warpfish.kinematics.analyze`: peak-to-peak about the swimming line) are printed on
    the figure.
    """
    plt = _pyplot()
    nodes = outline_nodes(traj)[:, fish]  # [F, K, 3]
    t = traj.time
    t_end = t[-1]
    t0 = max(0.0, t_end - beats / max(frequency, 1e-9))
    idx = np.unique(np.searchsorted(t, np.linspace(t0, t_end, snapshots)).clip(0, len(t) - 1))
    n = traj.fish.side_count  # outline node n: the tail tip
    bl = traj.body_length or 1.0
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 6.5))
    cmap = plt.get_cmap("viridis")
    row = 0.22 * bl
    for k, i in enumerate(idx):
        c = cmap(k / max(1, len(idx) - 1))
        xy = nodes[i, :, :2]
        ax0.plot(xy[:, 0], xy[:, 1] - k * row, color=c, lw=1.5)
        ax0.plot(xy[0, 0], xy[0, 1] - k * row, "o", color=c, ms=3)
        ax0.text(xy[n, 0] - 0.06 * bl, xy[n, 1] - k * row, f"{k + 1}", fontsize=8, va="center", ha="right")
        com = xy.mean(axis=0)
        ax1.plot(xy[:, 0] - com[0], xy[:, 1] - com[1], color=c, lw=1.2, label=f"{k + 1}: t={t[i]:.3f} s")
        ax1.plot(xy[0, 0] - com[0], xy[0, 1] - com[1], "o", color=c, ms=3)
        ax1.plot(xy[n, 0] - com[0], xy[n, 1] - com[1], "s", color=c, ms=3)
    ax0.set_title("top view, snapshots in time order (1 = earliest)")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m), rows offset")
    ax0.set_aspect("equal")
    ax1.set_title("overlaid about the outline's centroid (o nose, s tail tip)")
    ax1.set_xlabel("x - x_c (m)")
    ax1.set_ylabel("y - y_c (m), scale exaggerated")
    ax1.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=4)
    head, tail = summary.head_amplitude[fish], summary.tail_amplitude[fish]
    fig.suptitle(
        f"head excursion {head * 1000:.1f} mm, tail-tip excursion {tail * 1000:.1f} mm "
        f"(peak-to-peak, about the swimming line; tail/head = {summary.amplitude_ratio[fish]:.2f}); "
        f"speed {summary.speed_bl[fish]:.3f} BL/s",
        fontsize=10,
    )
    _save(fig, path)


FITNESS_LABELS = {
    "final": "fitness: mean progress to the light, (d0 - dT) / d0",
    "closest": "fitness: mean closest approach, (d0 - min d) / d0",
    "mean": "fitness: mean of (d0 - mean_t d) / d0",
    "survival": "fitness: survival, 1 - catches per fish",
}


def plot_fitness(rows: list[dict], path: str | Path, kind: str = "final") -> None:
    """``fitness.png``: best and median fitness per generation (on that generation's lights),
    and the generation's best genome on the fixed validation lights (a steady yardstick);
    ``kind`` the scene's ``[evolution] fitness``."""
    plt = _pyplot()
    g = [r["generation"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4.8))
    labels = {
        "best": "best (this generation's lights)",
        "median": "median (this generation's lights)",
        "validation": f"best genome on the fixed validation {'tanks' if kind == 'survival' else 'lights'}",
    }
    for key, style, lw in (("best", "-", 1.0), ("median", "--", 1.0), ("validation", "-", 2.5)):
        ax.plot(g, [r[key] for r in rows], style, lw=lw, label=labels[key])
    ax.set_xlabel("generation")
    ax.set_ylabel(FITNESS_LABELS[kind])
    ax.grid(alpha=0.3)
    # below the axes, where no curve can be: inside them it covered the late generations' data
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, fontsize=8, frameon=False)
    unstable = sum(int(r["unstable"]) for r in rows)
    ax.set_title(f"{len(rows)} generations; {unstable} unstable genome evaluations")
    _save(fig, path)


def plot_champion(
    paths: np.ndarray,
    lights: np.ndarray,
    start: np.ndarray,
    reached: np.ndarray,
    scene,
    path,
    light_paths: np.ndarray | None = None,
    posts: np.ndarray | None = None,
) -> None:
    """``champion.png``: the champion's eye paths [T, H, 3] to the held-out lights [H, 3] (at
    time 0), seen from above; reached lights are filled, circles of one body length around
    each; moving lights' paths [T, H, 3] (``light_paths``) drawn dashed to where they end;
    each trial's posts [H, C, 3] (``posts``: x, y, radius, m; radius 0 none) as discs in its
    light's colour."""
    plt = _pyplot()
    from .layout import scene_outline

    bl = scene_outline(scene).body_length
    fig, ax = plt.subplots(figsize=(7, 7))
    cmap = plt.get_cmap("tab20")
    for h in range(len(lights)):
        c = cmap(h % 20)
        ax.plot(paths[:, h, 0], paths[:, h, 1], color=c, lw=1.2)
        if light_paths is not None:
            ax.plot(light_paths[:, h, 0], light_paths[:, h, 1], "--", color=c, lw=0.8)
            ax.plot(*light_paths[-1, h, :2], "x", color=c, ms=6)
        ax.plot(*lights[h, :2], "o", color=c, ms=7, mfc=c if reached[h] else "white")
        ax.add_patch(plt.Circle(lights[h, :2], bl, color=c, fill=False, lw=0.5, ls=":"))
        for x, y, r in [] if posts is None else posts[h]:
            if r > 0:
                ax.add_patch(plt.Circle((x, y), r, color=c, alpha=0.25, lw=0))
    ax.plot(*start[:2], "k^", ms=9, label="start (eye)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left")
    ax.set_title(f"champion, {len(lights)} held-out lights: {int(reached.sum())} reached within one body length")
    _save(fig, path)


def plot_envelope(traj: Trajectory, kin, path: str | Path, fish: int = 0, snapshots: int = 12) -> None:
    """``envelope.png``: fish ``fish``'s midlines over its last tail beat in the swimming frame
    (x along the mean heading from the fitted centre-of-mass path, y across it), and the
    envelope of the lateral excursion along the body (max and min over the whole window)."""
    from .analysis import midline
    from .kinematics import swimming_frame

    plt = _pyplot()
    t = traj.time
    lo, hi = kin.window
    sel = (t >= lo - 1e-12) & (t <= hi + 1e-12)
    path_c, _, head, lateral = swimming_frame(traj, sel)
    mid = midline(traj)[sel][:, fish] - path_c[:, fish][:, None]  # [T, K, 3]
    xs = mid @ head[fish]
    ys = mid @ lateral[fish]
    bl = traj.body_length or 1.0
    f = kin.frequency[fish]
    beat = (t[sel] >= hi - 1.0 / f) if f > 0 else np.ones(sel.sum(), bool)
    idx = np.flatnonzero(beat)[:: max(1, int(beat.sum()) // snapshots)]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    cmap = plt.get_cmap("viridis")
    for k, i in enumerate(idx):
        ax.plot(xs[i] / bl, ys[i] / bl, color=cmap(k / max(1, len(idx) - 1)), lw=1.0)
    s = xs.mean(0) / bl
    ax.plot(s, ys.max(0) / bl, "k-", lw=2.0, label="envelope (max / min over the window)")
    ax.plot(s, ys.min(0) / bl, "k-", lw=2.0)
    ax.set_xlabel("along the mean heading (body lengths, the swimming line at 0; nose on the right)")
    ax.set_ylabel("lateral (body lengths)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(
        f"f {f:.2f} Hz, tail amplitude {kin.amplitude_bl[fish]:.3f} BL (p-p), U {kin.speed_bl[fish]:.3f} BL/s, "
        f"St {kin.strouhal[fish]:.2f}, stride {kin.stride_bl[fish]:.3f} BL",
        fontsize=9,
    )
    _save(fig, path)


GROUP_LINES = 8
"""Tanks up to which :func:`plot_group` draws one line per tank (more: the median and the
10-90 % band over the tanks)."""


def plot_group(g, path: str | Path) -> None:
    """``group.png``: the group metrics ``g`` (:class:`warpfish.group.GroupMetrics`) against
    time, three panels: polarisation P, rotation order M (both with the state thresholds of
    :mod:`warpfish.group` dashed) and the median nearest-neighbour distance (body lengths);
    one line per tank up to :data:`GROUP_LINES` tanks, else the median over the tanks and the
    band between their 10th and 90th percentiles."""
    from .group import HIGH, LOW

    plt = _pyplot()
    t = g.time
    panels = (
        (g.polarisation, "polarisation P", True),
        (g.rotation, "rotation order M", True),
        (g.nnd_median, "NND, median over the fish (BL)", False),
    )
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for ax, (y, label, order) in zip(axes, panels, strict=True):
        if g.tanks <= GROUP_LINES:
            for k in range(g.tanks):
                ax.plot(t, y[:, k], lw=1.2, label=f"tank {k}")
        else:
            with np.errstate(all="ignore"):
                lo, mid, hi = np.nanpercentile(y, [10, 50, 90], axis=1)
            ax.fill_between(t, lo, hi, alpha=0.3, lw=0, label="10-90 % of the tanks")
            ax.plot(t, mid, "k-", lw=1.5, label="median over the tanks")
        if order:
            for level in (LOW, HIGH):
                ax.axhline(level, color="grey", ls="--", lw=0.8)
            ax.set_ylim(-0.02, 1.02)
        else:
            finite = y[np.isfinite(y)]
            ax.set_ylim(0.0, 1.15 * finite.max() if finite.size and finite.max() > 0 else 1.0)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="upper center", bbox_to_anchor=(0.5, 1.32), ncol=min(4, max(1, g.tanks)), fontsize=8,
                   frameon=False)  # fmt: skip
    fig.suptitle(f"{g.tanks} tank{'s' if g.tanks != 1 else ''} x {g.fish} fish; dashed: the state thresholds "
                 f"{LOW:g} and {HIGH:g} (Tunstrom et al. 2013)", fontsize=9)  # fmt: skip
    _save(fig, path)


def plot_school(result, path: str | Path, n: int = 0, tank: int = 0) -> None:
    """``school.png``: genome ``n`` of a recorded :class:`warpfish.school.SchoolResult`: held-out
    tank ``tank`` from above at the end (the fish's outlines, their centres' tracks over the last
    quarter, the predator's path), and the polarisation, rotation order and median
    nearest-neighbour distance of every held-out tank against time (that tank bold)."""
    from .analysis import outline_nodes
    from .group import HIGH, LOW
    from .school import NND_RANGE, schooled

    plt = _pyplot()
    traj = result.trajectory(n)
    per = result.fish
    fish = slice(tank * per, (tank + 1) * per)
    outline = outline_nodes(traj)[:, fish, :, :2]  # [frames, fish, K, 2]
    centres = traj.plate_pos[:, fish, :, :2].mean(axis=2)
    fig = plt.figure(figsize=(12, 6.5))
    ax = fig.add_subplot(1, 2, 1)
    layout = result.trials.tanks
    c, half = layout.centre, 0.5 * layout.size
    ax.add_patch(plt.Rectangle((c[0] - half[0], c[1] - half[1]), 2 * half[0], 2 * half[1], fill=False, color="k"))
    k = max(1, len(result.time) // 4)
    for f in range(per):
        ax.plot(centres[-k:, f, 0], centres[-k:, f, 1], color="tab:blue", lw=0.6, alpha=0.5)
        ax.plot(outline[-1, f, :, 0], outline[-1, f, :, 1], color="tab:blue", lw=1.4)
    pred = result.predators[:, n, tank, :2]
    ax.plot(pred[:, 0], pred[:, 1], color="tab:red", lw=0.8, alpha=0.6, label="predator's path")
    ax.plot(*pred[-1], "v", color="tab:red", ms=9, label="predator at the end")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="lower left", fontsize=8)
    state = result.end_state()[n, tank]
    P, M, nnd = (a[n, tank] for a in result.end())
    ax.set_title(f"held-out tank {tank} at t = {result.time[-1]:.0f} s: {state} (P {P:.2f}, M {M:.2f}, NND "
                 f"{nnd:.2f} BL)\n{int(result.catches[n, tank])} of {int(result.attacks[n, tank])} attacks caught a "
                 f"fish", fontsize=9)  # fmt: skip
    panels = ((result.polarisation, "polarisation P", True), (result.rotation, "rotation order M", True),
              (result.nnd, "NND, median over the fish (BL)", False))  # fmt: skip
    for i, (y, label, order) in enumerate(panels):
        a = fig.add_subplot(3, 2, 2 * i + 2)
        for h in range(y.shape[2]):
            a.plot(result.time, y[:, n, h], color="grey", lw=0.6, alpha=0.5)
        a.plot(result.time, y[:, n, tank], color="tab:blue", lw=1.6)
        if order:
            for level in (LOW, HIGH):
                a.axhline(level, color="k", ls="--", lw=0.7)
            a.set_ylim(-0.02, 1.02)
        else:
            for level in NND_RANGE:
                a.axhline(level, color="k", ls="--", lw=0.7)
        a.set_ylabel(label, fontsize=8)
        a.grid(alpha=0.3)
    a.set_xlabel("time (s)")
    ok = schooled(result)[n]
    fig.suptitle(f"champion in {y.shape[2]} held-out tanks of {per} fish: survival {result.survival[n].mean():.2f}; "
                 f"{int(ok.sum())} end milling or polarised with NND {NND_RANGE[0]:g}-{NND_RANGE[1]:g} BL "
                 f"(grey: every tank; blue: tank {tank})", fontsize=10)  # fmt: skip
    _save(fig, path)
