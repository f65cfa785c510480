"""Video file, image folder and MCAP log sources; the daemon on recorded frames with the real detector."""

import cv2
import numpy as np
import pytest

from rpfd.sources import make_source
from rpfd.sources.base import SourceError
from rpfd.sources.files import ImageFolderSource, VideoSource
from rpfd.sources.mcap_source import McapSource


def _video(path, n=12, fps=10.0, size=(160, 120)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert w.isOpened()
    for k in range(n):
        img = np.full((size[1], size[0], 3), 20 * k % 255, np.uint8)
        w.write(img)
    w.release()


def test_video_source_frames_and_timestamps(tmp_path):
    p = tmp_path / "v.avi"
    _video(p)
    src = VideoSource(p, realtime=False)
    src.open()
    frames = []
    while (f := src.read()) is not None:
        frames.append(f)
    src.close()
    assert len(frames) == 12 and frames[0].image.shape == (120, 160, 3)
    assert [f.index for f in frames] == list(range(12))
    assert frames[5].media_t == pytest.approx(0.5, abs=0.02)
    assert src.fps == pytest.approx(10.0)


def test_video_source_loops(tmp_path):
    p = tmp_path / "v.avi"
    _video(p, n=4)
    src = VideoSource(p, loop=True)
    src.open()
    ts = [src.read().media_t for _ in range(10)]
    src.close()
    assert all(b > a for a, b in zip(ts, ts[1:]))  # time keeps increasing across the loop


def test_missing_or_bad_files(tmp_path):
    with pytest.raises(SourceError, match="not found"):
        VideoSource(tmp_path / "none.avi").open()
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"nope")
    with pytest.raises(SourceError, match="bad.avi"):
        VideoSource(bad).open()
    with pytest.raises(SourceError, match="no images"):
        (tmp_path / "empty").mkdir()
        ImageFolderSource(tmp_path / "empty").open()


def test_image_folder_sorted_by_name(tmp_path):
    for name, v in (("b.png", 2), ("a.png", 1), ("c.jpg", 3)):
        cv2.imwrite(str(tmp_path / name), np.full((20, 30, 3), 50 * v, np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    src = ImageFolderSource(tmp_path, fps=5.0)
    src.open()
    vals = []
    while (f := src.read()) is not None:
        vals.append((int(f.image[0, 0, 0]) // 50, round(f.media_t, 3)))
    assert vals == [(1, 0.0), (2, 0.2), (3, 0.4)]


def test_make_source_by_kind(tmp_path):
    from rpfd.sources.config import SourceConfig

    assert isinstance(make_source(SourceConfig(kind="video", path="x.avi")), VideoSource)
    assert isinstance(make_source(SourceConfig(kind="images", path=str(tmp_path))), ImageFolderSource)
    with pytest.raises(SourceError, match="log file not found"):
        make_source(SourceConfig(kind="mcap", path=str(tmp_path / "x.mcap")))
    with pytest.raises(SourceError, match="not a frame source"):
        make_source(SourceConfig(kind="sim"))


def test_mcap_source_both_modes(tmp_path):
    from daemon_helpers import run_sim, sim_profile

    res, _ = run_sim(sim_profile(tmp_path, duration=2.0))
    log = res.log_files[0]
    src = McapSource(log, mode="detections")
    src.open()
    n = 0
    while (f := src.read()) is not None:
        assert f.observations is not None and f.image is None and f.odom is not None
        n += 1
    assert n >= 55
    assert src.intrinsics["fx"] == pytest.approx(380.0)
    assert not src.provides_depth and not McapSource(log, mode="frames").provides_depth  # the log's depth is not played
    with pytest.raises(SourceError, match="mode"):
        McapSource(log, mode="pixels")
