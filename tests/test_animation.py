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


def _overlapping_log() -> LoadedLog:
    """Agents on the target's "+", on the axes' edge and under the legend, a polyline and a
    disc obstacle: every artist a blitted frame must redraw over the agents is overlapped."""
    steps, n = 3, 6
    base = np.array([[0.5, 0.5, -4.0, 4.0, 0.0, -2.0], [-0.5, -0.5, -4.0, 4.0, 2.0, 1.0],
                     np.zeros(n)])
    poses = np.stack([base + 0.05 * k for k in range(steps)])
    lg = _log(steps=steps, n=n)
    lg.arrays["poses"] = poses
    lg.meta["obstacles"] = [{"type": "polyline", "points": [[-3.0, 2.0], [3.0, 2.0]],
                             "closed": False},
                            {"type": "circle", "center": [-2.0, 1.0], "radius": 0.5}]
    return lg


@pytest.mark.parametrize("log", [_log, _overlapping_log])
def test_blitted_frames_are_pixel_equal_to_full_redraws(log):
    """Each frame restores the once-drawn background and draws the agents and what a full redraw
    draws after them (the "+", polyline obstacles, spines, title, legend): the same pixels as
    drawing the whole figure again, where agents sit on the "+", a spine and the legend."""
    from robotarium_agg.viz.animation import _figure, frame_indices

    lg = log()
    idx = frame_indices(len(lg["t"]), 300)
    fig, dynamic, draw = _figure(lg, idx, 60, 40.0)
    frames = list(render_frames(fig, dynamic, draw, len(idx)))
    assert len(frames) == len(idx) and frames[0].dtype == np.uint8 and frames[0].shape[2] == 4
    assert not np.array_equal(frames[0], frames[-1])  # the agents moved
    for a in dynamic:
        a.set_animated(False)
    for k in range(len(idx)):
        draw(k)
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


def test_a_failing_ffmpeg_is_a_typed_error_and_leaves_no_partial_file(tmp_path: Path,
                                                                      monkeypatch):
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\ncat > /dev/null\necho 'Unknown encoder h264' >&2\n"
                    "echo partial > \"$(eval echo \\${$#})\"\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "run.mp4"
    with pytest.raises(OptionError, match=r"ffmpeg could not write 'run\.mp4' \(exit 1\): "
                                          r"Unknown encoder h264"):
        animate_log(_log(steps=4), out)
    assert not out.exists()


def test_no_frames_is_refused_by_the_writers(tmp_path: Path):
    from robotarium_agg.core.errors import ValueRangeError
    from robotarium_agg.viz.animation import _write_gif

    with pytest.raises(ValueRangeError, match="frames: expected at least one frame"):
        _write_gif(iter([]), tmp_path / "a.gif", 10)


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
