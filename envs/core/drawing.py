"""
Drawing a square 2-D world with pygame, as the pygame renderers of the package's envs do it.

:class:`PygameWorldRenderer` owns a ``size x size`` picture of the world square ``[-half, half]^2`` (x to the right,
y up): the offscreen surface, the world-to-pixel transform, a status line in the top-left corner, the ``rgb_array``
frame and the ``human`` window. :class:`StepTrails` keeps the recent pixel positions of each body, recorded once per
env step. A renderer subclasses the first, draws its bodies on ``self.surface`` and ends ``draw`` with
:meth:`PygameWorldRenderer.finish`. pygame is imported only when a renderer is made, so the envs do not need it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pygame

Color = tuple[int, int, int]
Pixel = tuple[int, int]
#: Render modes a pygame renderer accepts.
RENDER_MODES = ("rgb_array", "human")
#: Frames per second of the ``human`` window.
WINDOW_FPS = 10
#: Status line: font size and top-left corner in pixels.
FONT_SIZE = 22
STATUS_CORNER: Pixel = (6, 6)


class PygameWorldRenderer:
    """
    A ``size x size`` pygame picture of the world square ``[-half, half]^2``, offscreen or in a window.

    :param half: half the side of the world square (world units)
    :param render_mode: ``"rgb_array"`` (:meth:`finish` returns an ``(H, W, 3)`` uint8 frame) or ``"human"`` (a window)
    :param size: picture side in pixels
    :param caption: title of the ``human`` window
    """

    def __init__(self, half: float, render_mode: str, size: int, caption: str) -> None:
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        import pygame

        self.render_mode = render_mode
        self.half = half
        self.size = size
        self.caption = caption
        self.scale = size / (2.0 * half)
        self.surface = pygame.Surface((size, size))
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        self._font: Any = None
        try:
            if not pygame.font.get_init():
                pygame.font.init()
            self._font = pygame.font.Font(None, FONT_SIZE)
        except Exception:  # no font support (SDL_ttf missing): no status line
            self._font = None

    # --------------------------------------------------------------------------------------------- geometry
    def to_pixels(self, point: np.ndarray) -> Pixel:
        """:return: the pixel of a world point (x to the right, y up)"""
        x = (float(point[0]) + self.half) * self.scale
        y = (self.half - float(point[1])) * self.scale
        return round(x), round(y)

    def pixels(self, length: float) -> int:
        """:return: a world length in pixels, at least 1"""
        return max(1, round(length * self.scale))

    # ------------------------------------------------------------------------------------------------ draw
    def border(self, color: Color, width: int) -> None:
        """Draw a frame of ``width`` pixels around the picture."""
        import pygame

        pygame.draw.rect(self.surface, color, pygame.Rect(0, 0, self.size, self.size), width=width)

    def status(self, line: str, color: Color, background: Color) -> None:
        """Write ``line`` in the top-left corner (nothing without font support; a broken font is dropped)."""
        if self._font is None:
            return
        try:
            self.surface.blit(self._font.render(line, True, color, background), STATUS_CORNER)
        except Exception:  # a broken font: skip the status line from now on
            self._font = None

    def finish(self) -> np.ndarray | None:
        """
        :return: the picture as an ``(H, W, 3)`` uint8 frame (``rgb_array``), ``None`` after showing it in the
            window (``human``)
        """
        import pygame

        if self.render_mode == "rgb_array":
            return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(self.surface), (1, 0, 2)), dtype=np.uint8)
        if self._window is None:
            pygame.display.init()
            pygame.display.set_caption(self.caption)
            self._window = pygame.display.set_mode((self.size, self.size))
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        self._window.blit(self.surface, (0, 0))
        pygame.display.flip()
        if self._clock is not None:
            self._clock.tick(WINDOW_FPS)
        return None

    def close(self) -> None:
        """Close the window (``human``); the offscreen surface needs nothing."""
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None
            self._clock = None


class StepTrails:
    """
    Per env copy, the recent pixel positions of each body, recorded once per env step.

    Drawing twice at one step replaces the last point instead of adding one; a step count lower than the last one
    (a new episode the renderer was not told about) starts new trails.

    :param maxlen: points kept per body (``None``: the whole episode)
    """

    def __init__(self, maxlen: int | None = None) -> None:
        self.maxlen = maxlen
        self._t: dict[int, int] = {}
        self._trails: dict[int, list[deque[Pixel]]] = {}

    def reset(self) -> None:
        """Forget every trail (a new episode starts)."""
        self._t.clear()
        self._trails.clear()

    def update(self, copy: int, t: int, points: Sequence[Pixel]) -> list[deque[Pixel]]:
        """
        :param copy: which env copy
        :param t: its step count
        :param points: the bodies' current pixels, in a fixed order
        :return: one trail per body, oldest point first, ending at ``points``
        """
        last = self._t.get(copy)
        if last is None or t < last:
            self._trails[copy] = [deque(maxlen=self.maxlen) for _ in points]
        trails = self._trails[copy]
        for trail, point in zip(trails, points, strict=True):
            if last == t and trail:
                trail[-1] = point
            else:
                trail.append(point)
        self._t[copy] = t
        return trails
