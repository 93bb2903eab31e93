"""``champion.gif``: an animated top view of a genome swimming to the held-out lights.

Every held-out light has its own fish, all starting from the same place; the movie overlays
them, each in its light's colour: the body outline (from the plate poses), the eye's trail so
far, the light (where it is at that instant, for a moving light), and a circle of one body
length around it. A light turns filled once its fish's eye has come within that circle. In a
scene with posts between the eye and the light, each trial's posts are discs in its colour.
Written with matplotlib's Pillow writer (GIF), or its ffmpeg writer (MP4) where ffmpeg exists.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from .analysis import outline_nodes
from .heldout import HeldOut
from .outputs import atomic_path

__all__ = ["MovieError", "write_movie", "write_school_movie"]


class MovieError(ValueError):
    """The movie cannot be written (an unknown format, no ffmpeg for MP4)."""


def write_movie(held: HeldOut, path: str | Path, n: int = 0, fps: float = 12.5, size: float = 4.5) -> Path:
    """Write the movie of genome ``n`` of a recorded :class:`HeldOut` to ``path`` (.gif or
    .mp4) at ``fps`` frames per second of simulated time (played in real time); ``size``
    inches square at 80 dpi. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = _movie_path(path)
    if held.poses is None:
        raise MovieError("the held-out evaluation was not recorded (record=True)")
    traj = held.trajectory(n)
    outline = outline_nodes(traj)[..., :2]  # [T + 1, H, K, 2]
    eye = held.paths[:, n, :, :2]  # [T + 1, H, 2]
    light = held.light_path()[..., :2]  # [T + 1, H, 2]
    first = held.reached_at()[n]  # [H]
    bl = held.body_length
    control_dt = float(held.time[1] - held.time[0])
    stride = max(1, int(round(1.0 / (fps * control_dt))))
    frames = np.arange(0, len(held.time), stride)
    if frames[-1] != len(held.time) - 1:
        frames = np.append(frames, len(held.time) - 1)

    pts = np.concatenate([outline.reshape(-1, 2), light.reshape(-1, 2)])
    lo, hi = pts.min(axis=0) - bl, pts.max(axis=0) + bl
    fig, ax = plt.subplots(figsize=(size, size), dpi=80)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.25)
    cmap = plt.get_cmap("tab20")
    H = eye.shape[1]
    colours = [cmap(h % 20) for h in range(H)]
    bodies = [ax.plot([], [], color=colours[h], lw=1.4)[0] for h in range(H)]
    trails = [ax.plot([], [], color=colours[h], lw=0.7, alpha=0.6)[0] for h in range(H)]
    lamps = [ax.plot([], [], "o", color=colours[h], ms=7, mfc="white")[0] for h in range(H)]
    rings = [plt.Circle(light[0, h], bl, color=colours[h], fill=False, lw=0.5, ls=":") for h in range(H)]
    for r in rings:
        ax.add_patch(r)
    if held.tanks is not None:  # each trial's posts, still, in its light's colour
        for h in range(H):
            for x, y, r in held.tanks.cylinders[h]:
                if r > 0:
                    ax.add_patch(plt.Circle((x, y), r, color=colours[h], alpha=0.2, lw=0))
    (start,) = ax.plot(*held.start[:2], "k^", ms=8)
    title = ax.set_title(f"t = 0.00 s: 0 of {H} lights reached", fontsize=10)
    fig.tight_layout()

    def draw(i: int) -> None:
        done = (first >= 0) & (first <= i)
        for h in range(H):
            bodies[h].set_data(outline[i, h, :, 0], outline[i, h, :, 1])
            trails[h].set_data(eye[: i + 1, h, 0], eye[: i + 1, h, 1])
            lamps[h].set_data([light[i, h, 0]], [light[i, h, 1]])
            lamps[h].set_markerfacecolor(colours[h] if done[h] else "white")
            rings[h].center = tuple(light[i, h])
        title.set_text(f"t = {held.time[i]:4.2f} s: {int(done.sum())} of {H} lights reached")

    _save_movie(fig, [*rings, *bodies, *trails, *lamps, start, title], draw, frames, fps, path)
    return path


def _movie_path(path: str | Path) -> Path:
    """``path`` as a movie's: .gif, or .mp4 where ffmpeg is on the PATH; else a :class:`MovieError`."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise MovieError(f"{path}: a movie is .gif or .mp4, got {path.suffix or 'no suffix'!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise MovieError(f"{path}: MP4 needs ffmpeg on the PATH; write a .gif instead")
    return path


def _save_movie(fig, moving: list, draw, frames: np.ndarray, fps: float, path: Path) -> None:
    """``fig`` at each of ``frames`` (``draw(i)`` sets the ``moving`` artists) written to
    ``path`` atomically: a GIF (:func:`_write_gif`) or an MP4 (matplotlib's ffmpeg writer); the
    figure is closed."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter

    try:
        with atomic_path(path) as tmp:
            if path.suffix.lower() == ".gif":
                _write_gif(fig, moving, draw, frames, fps, tmp)
            else:
                writer = FFMpegWriter(fps=fps)
                with writer.saving(fig, str(tmp), dpi=80):
                    for i in frames:
                        draw(i)
                        writer.grab_frame()
    finally:
        plt.close(fig)


def _write_gif(fig, moving: list, draw, frames: np.ndarray, fps: float, path: Path) -> None:
    """The GIF of ``fig`` at each of ``frames`` (``draw(i)`` sets the ``moving`` artists for
    frame ``i``; they are drawn in the order given, as matplotlib orders them by z-order: the
    rings' patches under the lines): the still parts (axes, grid, labels) are drawn once and
    each frame draws the artists over a copy of them (blitting), 2.6x faster than a whole
    figure a frame; the frames are saved as matplotlib's Pillow writer saves them (RGB,
    ``1000 / fps`` ms each, looping)."""
    from PIL import Image

    for artist in moving:
        artist.set_animated(True)  # left out of the still background
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for i in frames:
        draw(i)
        canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB"))
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def write_school_movie(result, path: str | Path, n: int = 0, tank: int = 0, fps: float = 10.0,
                       size: float = 5.0) -> Path:  # fmt: skip
    """Write the GIF (or MP4) of genome ``n``'s held-out tank ``tank`` of a recorded
    :class:`warpfish.school.SchoolResult` to ``path``: the fish's outlines and the predator from
    above, and in the title the time, the polarisation, the rotation order, the median
    nearest-neighbour distance and the state at that frame; ``fps`` frames per second of
    simulated time (or the recorded frames' rate where that is lower), played in real time.
    Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = _movie_path(path)
    if result.poses is None:
        raise MovieError("the school evaluation was not recorded (record=True)")
    per = result.fish
    outline = outline_nodes(result.trajectory(n))[:, tank * per : (tank + 1) * per, :, :2]
    pred = result.predators[:, n, tank, :2]
    states = result.states()[:, n, tank]
    step = float(result.time[1] - result.time[0])
    stride = max(1, int(round(1.0 / (fps * step))))
    frames = np.arange(0, len(result.time), stride)
    fps = 1.0 / (stride * step)  # played in real time, at most the recorded frames' rate
    layout = result.trials.tanks
    c, half = layout.centre, 0.5 * layout.size
    fig, ax = plt.subplots(figsize=(size, size), dpi=80)
    ax.set_xlim(c[0] - half[0], c[0] + half[0])
    ax.set_ylim(c[1] - half[1], c[1] + half[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.25)
    bodies = [ax.plot([], [], color="tab:blue", lw=1.3)[0] for _ in range(per)]
    (hunter,) = ax.plot([], [], "v", color="tab:red", ms=10)
    title = ax.set_title("", fontsize=9)
    fig.tight_layout()

    def draw(i: int) -> None:
        for f in range(per):
            bodies[f].set_data(outline[i, f, :, 0], outline[i, f, :, 1])
        hunter.set_data([pred[i, 0]], [pred[i, 1]])
        P, M, nnd = result.polarisation[i, n, tank], result.rotation[i, n, tank], result.nnd[i, n, tank]
        title.set_text(f"t = {result.time[i]:5.1f} s: P {P:.2f}, M {M:.2f}, NND {nnd:.2f} BL, {states[i]}")

    _save_movie(fig, [*bodies, hunter, title], draw, frames, fps, path)
    return path
