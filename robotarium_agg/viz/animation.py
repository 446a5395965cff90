"""Animations of run logs: agents coloured by mode, the target ring and any obstacles.

Reads a log directory (:func:`~robotarium_agg.io.runlog.load_log`), never a live simulator.  GIF is
written with Pillow (it comes with matplotlib); MP4 needs ``ffmpeg`` on the PATH and raises
:class:`~robotarium_agg.core.errors.OptionError` naming the alternative when it is missing.

The frames are blitted: the figure (axes, ticks, ring, obstacles) is laid out and drawn once, and
each frame restores that background and draws the agents and everything a full redraw draws
after them (the target's "+", line obstacles, the spines, the title, the legend) over it, in the
same order (:func:`render_frames`; the same pixels as a full redraw of the figure,
``tests/test_animation.py``).  A full redraw per frame re-ran the layout and every tick; blitted,
a 200-agent GIF is written about 5x faster (``bench/bench_animation.py``).  Command line::

    python -m robotarium_agg.viz.animation LOGDIR out.gif [--fps 15] [--max-frames 300]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import AggError, OptionError, ValueRangeError
from ..core.validate import positive_int
from ..io.runlog import LoadedLog, load_log
from .plots import MODE_COLORS, MODE_LABELS, _extent, _target, draw_obstacles, require_matplotlib

__all__ = ["animate_log", "frame_indices", "main", "render_frames"]


def frame_indices(n_steps: int, max_frames: int) -> np.ndarray:
    """Evenly spaced logged-step indices, at most ``max_frames``, always including the last."""
    n_steps = positive_int(n_steps, "n_steps")
    max_frames = positive_int(max_frames, "max_frames")
    if n_steps <= max_frames:
        return np.arange(n_steps)
    return np.unique(np.linspace(0, n_steps - 1, max_frames).round().astype(int))


def render_frames(fig: Any, dynamic: Sequence[Any], update: Callable[[int], object],
                  n_frames: int) -> Iterator[np.ndarray]:
    """RGBA frames (``(height, width, 4)`` uint8 arrays) of ``fig`` by blitting.

    The figure is drawn once without the ``dynamic`` artists (they are marked animated), its layout
    engine is then frozen, and for frame ``k``: the background is restored, ``update(k)`` moves
    the artists and they are drawn over it in the order given.  Give ``dynamic`` in the order a
    full redraw would draw them (ascending zorder) and each frame has the pixels of a full redraw.
    Each yielded array is a copy (safe to keep).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    for a in dynamic:
        a.set_animated(True)
    canvas.draw()
    fig.set_layout_engine("none")  # the layout of the first draw, for every frame
    background = canvas.copy_from_bbox(fig.bbox)
    for k in range(n_frames):
        canvas.restore_region(background)
        update(k)
        for a in dynamic:
            fig.draw_artist(a)
        yield np.array(canvas.buffer_rgba())


def _write_gif(frames: Iterator[np.ndarray], out: Path, fps: int) -> None:
    """The frames as a looping GIF, as matplotlib's PillowWriter writes them."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    if not images:
        raise ValueRangeError("frames: expected at least one frame, got none")
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def _write_mp4(frames: Iterator[np.ndarray], out: Path, fps: int) -> None:
    """The frames piped to ``ffmpeg`` as raw RGBA, encoded H.264 (yuv420p, even size).

    ffmpeg's messages go to a temporary file (a full pipe could block it); if a frame or
    ffmpeg fails, ffmpeg is stopped and the partial ``out`` removed."""
    first = next(frames, None)
    if first is None:
        raise ValueRangeError("frames: expected at least one frame, got none")
    h, w = first.shape[:2]
    cmd = [str(shutil.which("ffmpeg")), "-loglevel", "error", "-y", "-f", "rawvideo",
           "-pix_fmt", "rgba", "-s", f"{w}x{h}", "-framerate", str(fps), "-i", "pipe:",
           "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-vcodec", "h264", "-pix_fmt", "yuv420p",
           str(out)]
    with tempfile.TemporaryFile() as err, \
            subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=err) as proc:
        assert proc.stdin is not None
        try:
            try:
                proc.stdin.write(first.tobytes())
                for f in frames:
                    proc.stdin.write(f.tobytes())
            except BrokenPipeError:
                pass  # ffmpeg stopped; its exit status and messages say why
            finally:
                with contextlib.suppress(BrokenPipeError):
                    proc.stdin.close()
            rc = proc.wait()
        except BaseException:
            proc.kill()
            proc.wait()
            out.unlink(missing_ok=True)
            raise
        if rc != 0:
            err.seek(0)
            msg = " ".join(err.read().decode(errors="replace").split())
            out.unlink(missing_ok=True)
            raise OptionError(f"out: ffmpeg could not write {out.name!r} (exit {rc}): {msg}")


def _figure(lg: LoadedLog, idx: np.ndarray, dpi: int, marker_size: float
            ) -> tuple[Any, list[Any], Callable[[int], None]]:
    """The animation's figure, its per-frame artists in full-redraw order, and the update of
    frame ``k`` (logged step ``idx[k]``)."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    poses, mode, t = lg["poses"], lg["mode"], lg["t"]
    ox, oy = _target(lg)
    r_th = float(lg.meta.get("gains", {}).get("R_th", 0.0))
    fig = Figure(figsize=(6.0, 6.0), dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    ext = _extent(poses[idx], (ox, oy))
    cx, cy = (ext[0] + ext[1]) / 2, (ext[2] + ext[3]) / 2
    half = max(ext[1] - ext[0], ext[3] - ext[2]) / 2
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal")
    draw_obstacles(ax, lg.meta.get("obstacles", []))
    if r_th > 0:
        ax.add_patch(Circle((ox, oy), r_th, fill=False, ec="k", lw=1.0, ls="--"))
    ax.plot([ox], [oy], "k+", ms=8)
    palette = np.array([MODE_COLORS[m] for m in sorted(MODE_COLORS)])
    scat = ax.scatter(poses[idx[0], 0], poses[idx[0], 1], s=marker_size, lw=0,
                      c=list(palette[np.clip(mode[idx[0]], 0, 2)]))
    n = poses.shape[2]
    name = lg.meta.get("experiment", "run")
    # the longest title the run will show, so the first (layout) draw leaves room for it
    title = ax.set_title(f"{name}: N = {n}, t = {float(np.max(np.abs(t[idx]))):6.1f} s")
    ax.legend(handles=[Line2D([], [], color=MODE_COLORS[m], marker="o", ls="",
                                       label=MODE_LABELS[m]) for m in sorted(MODE_COLORS)],
                       loc="upper right", fontsize=8)

    def draw(k: int) -> None:
        i = idx[k]
        scat.set_offsets(np.column_stack([poses[i, 0], poses[i, 1]]))
        scat.set_color(list(palette[np.clip(mode[i], 0, 2)]))
        title.set_text(f"{name}: N = {n}, t = {float(t[i]):6.1f} s")

    return fig, [scat, *_drawn_after(ax, scat)], draw


def _drawn_after(ax: Any, artist: Any) -> list[Any]:
    """The axes' children a full redraw draws after ``artist``, in that order (ascending zorder,
    ties in child order: the target's "+", polyline obstacles, the spines, the title, the
    legend).  The x and y axes are left out: their ticks and labels lie outside the axes, where
    ``artist`` (clipped to the axes) never draws."""
    from matplotlib.axis import Axis

    kids = ax.get_children()
    at = next(i for i, a in enumerate(kids) if a is artist)
    z = artist.get_zorder()
    later = [a for i, a in enumerate(kids)
             if a is not artist and a is not ax.patch and not isinstance(a, Axis)
             and (a.get_zorder() > z or (a.get_zorder() == z and i > at))]
    return sorted(later, key=lambda a: a.get_zorder())


def animate_log(log: LoadedLog | str | os.PathLike[str], out: str | os.PathLike[str], *,
                fps: int = 15, max_frames: int = 300, dpi: int = 80,
                marker_size: float = 6.0) -> Path:
    """Write an animation of a run log to ``out`` (``.gif`` or ``.mp4``) and return its path.

    Parameters
    ----------
    log : LoadedLog or path
        A run log (its ``t``, ``poses`` and ``mode`` fields; ``meta`` for the ring and obstacles).
    out : path
        ``*.gif`` (Pillow) or ``*.mp4`` (ffmpeg).
    fps : int
        Frames per second of the file.
    max_frames : int
        Logged steps are subsampled evenly to at most this many frames.
    dpi : int
        Resolution of the frames.
    marker_size : float
        Scatter marker area [points^2].
    """
    require_matplotlib()
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise OptionError(f"out: expected a .gif or .mp4 file name, got {out.name!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise OptionError("out: .mp4 needs ffmpeg on the PATH, which was not found; "
                          "write a .gif instead")
    lg = log if isinstance(log, LoadedLog) else load_log(log)
    for f in ("t", "poses", "mode"):
        if f not in lg:
            raise OptionError(f"log: expected a run log with field {f!r}")
    fps = positive_int(fps, "fps")
    idx = frame_indices(len(lg["t"]), max_frames)
    fig, dynamic, draw = _figure(lg, idx, dpi, marker_size)
    frames = render_frames(fig, dynamic, draw, len(idx))
    out.parent.mkdir(parents=True, exist_ok=True)
    (_write_gif if suffix == ".gif" else _write_mp4)(frames, out, fps)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m robotarium_agg.viz.animation LOGDIR out.gif``."""
    ap = argparse.ArgumentParser(prog="python -m robotarium_agg.viz.animation",
                                 description="Animate a robotarium-agg run log (GIF or MP4).")
    ap.add_argument("logdir", type=Path, help="run log directory (with meta.json)")
    ap.add_argument("out", type=Path, help="output file, .gif (Pillow) or .mp4 (ffmpeg)")
    ap.add_argument("--fps", type=int, default=15)
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--dpi", type=int, default=80)
    args = ap.parse_args(argv)
    try:
        path = animate_log(args.logdir, args.out, fps=args.fps, max_frames=args.max_frames,
                           dpi=args.dpi)
    except AggError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
