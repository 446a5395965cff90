"""Animations of run logs (robotarium_agg.viz.animation): blitted frames are full redraws."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from robotarium_agg.core.errors import OptionError
from robotarium_agg.io.runlog import LoadedLog
from robotarium_agg.viz.animation import animate_log, render_frames


def _log(steps: int = 8, n: int = 12) -> LoadedLog:
    rng = np.random.default_rng(3)
    t = np.arange(steps) * 0.5
    start = rng.uniform(-6.0, 6.0, (3, n))
    poses = np.stack([start * (1.0 - 0.08 * k) for k in range(steps)])  # (steps, 3, n)
    mode = rng.integers(0, 3, (steps, n)).astype(np.int8)
    meta = {"experiment": "unit", "target": [0.5, -0.5], "gains": {"R_th": 2.0},
            "obstacles": []}
    return LoadedLog(meta=meta, arrays={"t": t, "poses": poses, "mode": mode})


def _figure():
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    fig = Figure(figsize=(3.0, 3.0), dpi=60, layout="constrained")
    ax = fig.add_subplot()
    ax.set_xlim(-5, 5)
    ax.set_ylim(-5, 5)
    ax.add_patch(Circle((0.0, 0.0), 2.0, fill=False, ls="--"))
    scat = ax.scatter([0.0, 1.0, 3.9], [0.0, 1.0, 3.9], s=40, lw=0)
    title = ax.set_title("t = 000.0 s")
    legend = ax.legend(handles=[Line2D([], [], marker="o", ls="", label="agents")],
                       loc="upper right")
    return fig, scat, title, legend


def test_blitted_frames_are_pixel_equal_to_full_redraws():
    """Each frame restores the once-drawn background and draws the agents, the title and the
    legend over it: the same pixels as drawing the whole figure again (agents under the legend
    included: one of them sits at the legend's corner)."""
    fig, scat, title, legend = _figure()
    pts = [np.array([[0.0, 0.0], [1.0, 1.0], [3.9, 3.9]]) + 0.3 * k for k in range(3)]

    def update(k: int) -> None:
        scat.set_offsets(pts[k])
        title.set_text(f"t = {k:5.1f} s")

    frames = list(render_frames(fig, [scat, title, legend], update, 3))
    assert len(frames) == 3 and frames[0].dtype == np.uint8 and frames[0].shape[2] == 4
    assert not np.array_equal(frames[0], frames[1])  # the agents moved
    for a in (scat, title, legend):
        a.set_animated(False)
    for k in range(3):
        update(k)
        fig.canvas.draw()
        np.testing.assert_array_equal(frames[k], np.asarray(fig.canvas.buffer_rgba()))


def test_gif_has_one_frame_per_logged_step_and_moves(tmp_path: Path):
    from PIL import Image

    out = animate_log(_log(steps=8), tmp_path / "sub" / "run.gif", fps=10)
    assert out == tmp_path / "sub" / "run.gif"
    with Image.open(out) as im:
        assert im.n_frames == 8
        im.seek(0)
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(7)
        last = np.asarray(im.convert("RGB"))
        assert im.info["duration"] == 100  # ms per frame at 10 fps
    assert not np.array_equal(first, last)


def test_max_frames_subsamples(tmp_path: Path):
    from PIL import Image

    out = animate_log(_log(steps=20), tmp_path / "a.gif", max_frames=5)
    with Image.open(out) as im:
        assert im.n_frames == 5


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="no ffmpeg on the PATH")
def test_mp4_is_written_by_ffmpeg(tmp_path: Path):
    out = animate_log(_log(steps=6), tmp_path / "run.mp4", dpi=61)  # odd pixel size: padded
    assert out.stat().st_size > 1000
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container


def test_mp4_without_ffmpeg_names_the_alternative(tmp_path: Path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # nothing on it
    assert shutil.which("ffmpeg", path=os.environ["PATH"]) is None
    with pytest.raises(OptionError, match="gif"):
        animate_log(_log(), tmp_path / "run.mp4")


def test_bad_arguments_are_refused_by_name(tmp_path: Path):
    with pytest.raises(OptionError, match=r"out: .*\.gif or \.mp4.*'run\.avi'"):
        animate_log(_log(), tmp_path / "run.avi")
    with pytest.raises(OptionError, match="field 'mode'"):
        lg = _log()
        del lg.arrays["mode"]
        animate_log(lg, tmp_path / "run.gif")
    with pytest.raises(Exception, match="fps"):
        animate_log(_log(), tmp_path / "run.gif", fps=0)
