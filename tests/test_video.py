"""The WebM writer on its own: what goes in comes back out, and a size it cannot encode is refused."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from testbed.reporting.video import VideoError, WebmWriter, count_frames


def test_frames_come_back_with_their_colours(tmp_path):
    path = tmp_path / "colours.webm"
    writer = WebmWriter(path, 10.0, (320, 240))
    colours = [(40, 90, 230), (30, 170, 60), (250, 250, 245)]  # BGR: the trajectory blue, path green, ground
    for colour in colours:
        for _ in range(5):
            writer.write(np.full((240, 320, 3), colour, np.uint8))
    writer.release()
    assert count_frames(path) == 15
    capture = cv2.VideoCapture(str(path))
    for i in range(15):
        ok, frame = capture.read()
        assert ok
        assert np.abs(frame[120, 160].astype(int) - colours[i // 5]).max() <= 6
    capture.release()


def test_an_odd_size_is_refused_with_the_file_named(tmp_path):
    with pytest.raises(VideoError, match=r"odd\.webm.*even, got 321x240"):
        WebmWriter(tmp_path / "odd.webm", 10.0, (321, 240))
