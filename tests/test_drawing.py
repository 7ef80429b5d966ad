"""The pygame world picture shared by the renderers: world-to-pixel transform, frames, trails (rgb_array only)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from envs.core.drawing import PygameWorldRenderer, StepTrails

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def test_world_corners_and_centre_map_to_picture_corners_and_centre() -> None:
    picture = PygameWorldRenderer(half=2.0, render_mode="rgb_array", size=400, caption="test")
    assert picture.scale == 100.0
    assert picture.to_pixels(np.array([0.0, 0.0])) == (200, 200)
    assert picture.to_pixels(np.array([-2.0, 2.0])) == (0, 0)  # top left: y points up
    assert picture.to_pixels(np.array([2.0, -2.0])) == (400, 400)
    assert picture.to_pixels(np.array([0.5, 1.0])) == (250, 100)
    assert picture.pixels(0.25) == 25
    assert picture.pixels(0.001) == 1  # a tiny body stays visible


def test_frame_is_the_surface_in_row_major_rgb() -> None:
    picture = PygameWorldRenderer(half=1.0, render_mode="rgb_array", size=50, caption="test")
    picture.surface.fill((1, 2, 3))
    x, y = picture.to_pixels(np.array([0.5, 0.5]))  # upper right quadrant
    picture.surface.set_at((x, y), (200, 100, 50))
    picture.border((9, 9, 9), 1)
    picture.status("t=0", (20, 20, 20), (1, 2, 3))
    frame = picture.finish()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.shape == (50, 50, 3)
    assert frame.flags["C_CONTIGUOUS"]
    assert tuple(frame[y, x]) == (200, 100, 50)  # indexed [row, column]
    assert tuple(frame[0, 49]) == tuple(frame[49, 0]) == (9, 9, 9)
    assert tuple(frame[25, 25]) == (1, 2, 3)
    picture.close()  # an offscreen picture has no window to close


def test_unknown_render_mode_is_refused() -> None:
    with pytest.raises(ValueError, match="render_mode must be 'rgb_array' or 'human'"):
        PygameWorldRenderer(half=1.0, render_mode="ansi", size=10, caption="test")


def test_trails_record_once_per_step_and_restart_on_a_new_episode() -> None:
    trails = StepTrails(maxlen=3)
    assert [list(t) for t in trails.update(0, 0, [(0, 0), (5, 5)])] == [[(0, 0)], [(5, 5)]]
    assert [list(t) for t in trails.update(0, 0, [(1, 0), (5, 6)])] == [[(1, 0)], [(5, 6)]]  # same step: replaced
    for t in range(1, 4):
        trails.update(0, t, [(t, t), (5, 5)])
    assert list(trails.update(0, 4, [(4, 4), (5, 5)])[0]) == [(2, 2), (3, 3), (4, 4)]  # at most maxlen points
    assert [list(t) for t in trails.update(1, 7, [(9, 9)])] == [[(9, 9)]]  # copies are independent
    assert [list(t) for t in trails.update(0, 0, [(7, 7), (8, 8)])] == [[(7, 7)], [(8, 8)]]  # step count went back
    trails.reset()
    assert [list(t) for t in trails.update(1, 8, [(3, 3)])] == [[(3, 3)]]
    unbounded = StepTrails()
    for t in range(50):
        path = unbounded.update(0, t, [(t, 0)])[0]
    assert len(path) == 50
