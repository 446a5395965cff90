"""Writing a run's GIF: the blitted frames of ``animate_log`` against a full redraw per frame.

    python bench/bench_animation.py [--n 200] [--frames 120] [--repeat 2]

A synthetic log of N agents spiralling in; both sides write ``animate_log``'s figure (6 in at
80 dpi, the ring, the legend, a title per frame) to a GIF with Pillow:

* ``full``: matplotlib's ``FuncAnimation`` saved with ``PillowWriter``, which lays the figure
  out and redraws all of it for every frame (the method before blitting);
* ``blit``: :func:`robotarium_agg.viz.animation.animate_log` (the background drawn once, the
  agents, title and legend drawn over it per frame).

Alternating, ``--repeat`` times each, in this process; prints the medians, the ratio, and
how many of the two files' frames differ (the full redraw re-runs the layout per frame, around
a title of another width than the one the blitted layout was made with: compared, not
asserted).  Measured numbers are
printed, never asserted.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from robotarium_agg.io.runlog import LoadedLog
from robotarium_agg.viz.animation import _figure, animate_log, frame_indices


def synthetic_log(n: int, steps: int) -> LoadedLog:
    rng = np.random.default_rng(0)
    r0 = rng.uniform(5.0, 25.0, n)
    a0 = rng.uniform(-np.pi, np.pi, n)
    t = np.arange(steps) * 0.5
    s = np.exp(-t / t[-1] * 2.0)[:, None]
    poses = np.stack([r0 * s * np.cos(a0 + 0.02 * t[:, None]),
                      r0 * s * np.sin(a0 + 0.02 * t[:, None]),
                      np.broadcast_to(a0, (steps, n))], axis=1)
    mode = rng.integers(0, 3, (steps, n)).astype(np.int8)
    meta = {"experiment": "bench", "target": [0.0, 0.0], "gains": {"R_th": 5.0}, "obstacles": []}
    return LoadedLog(meta=meta, arrays={"t": t, "poses": poses, "mode": mode})


def full_redraw(lg: LoadedLog, out: Path, fps: int = 15, dpi: int = 80) -> None:
    """``animate_log``'s own figure written the way a FuncAnimation + PillowWriter save does it:
    the layout and every artist redrawn for each frame."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    idx = frame_indices(len(lg["t"]), 10**9)
    fig, _, draw = _figure(lg, idx, dpi, 6.0)
    FuncAnimation(fig, draw, frames=len(idx), blit=False).save(
        str(out), writer=PillowWriter(fps=fps), dpi=dpi)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    lg = synthetic_log(a.n, a.frames)
    print(f"N = {a.n}, {a.frames} frames, load {os.getloadavg()[0]:.2f}")
    times: dict[str, list[float]] = {"full": [], "blit": []}
    with tempfile.TemporaryDirectory() as d:
        for _ in range(a.repeat):
            for name in ("full", "blit"):
                out = Path(d) / f"{name}.gif"
                t0 = time.perf_counter()
                if name == "full":
                    full_redraw(lg, out)
                else:
                    animate_log(lg, out, max_frames=a.frames)
                times[name].append(time.perf_counter() - t0)
        from PIL import Image, ImageChops
        differ = 0
        with Image.open(Path(d) / "full.gif") as f, Image.open(Path(d) / "blit.gif") as b:
            for k in range(a.frames):
                f.seek(k)
                b.seek(k)
                differ += ImageChops.difference(f.convert("RGB"), b.convert("RGB")).getbbox() \
                    is not None
    mf, mb = statistics.median(times["full"]), statistics.median(times["blit"])
    print(f"full redraw: {mf:.2f} s ({1e3 * mf / a.frames:.0f} ms/frame)")
    print(f"blitted:     {mb:.2f} s ({1e3 * mb / a.frames:.0f} ms/frame)")
    print(f"ratio full / blit: {mf / mb:.1f}x; frames that differ: {differ} of {a.frames}; "
          f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
