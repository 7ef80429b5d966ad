"""
Pygame drawing of one copy of the defense-and-attack game.

The square field ``[-field_size, field_size]^2`` fills a ``SIZE x SIZE`` picture (y up). Drawn, back to front: the
defense zone (filled disc of ``zone_radius``, thin ring at ``hit_distance``), short fading trails of every body,
defenders (blue discs), attackers (red discs while active; once stopped a red ring if it hit the zone, a grey ring if
it was captured) and a status line ``t=.. hits=.. captures=..``. ``rgb_array`` draws on an offscreen surface (no
display needed); ``human`` shows the same picture in a pygame window. pygame is imported only when a renderer is
made, so the env itself does not need it. The frame depends only on the state and the recent positions (trails).
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from envs.defense_attack.scenario import DefenseAttackConfig, DefenseAttackCore

if TYPE_CHECKING:
    import pygame

#: Picture side in pixels.
SIZE = 500
#: Positions kept per body for its trail.
TRAIL_LENGTH = 10

Color = tuple[int, int, int]
BACKGROUND: Color = (255, 255, 255)
BORDER: Color = (60, 60, 60)
ZONE: Color = (120, 200, 120)
HIT_RING: Color = (60, 140, 60)
DEFENDER: Color = (40, 90, 220)
ATTACKER: Color = (220, 40, 40)
CAPTURED: Color = (140, 140, 140)
TEXT: Color = (20, 20, 20)
OUTLINE_WIDTH = 3


def _fade(color: Color, weight: float) -> Color:
    """``color`` mixed with the background: ``weight`` 1 is the colour, 0 the background."""
    return (
        round(BACKGROUND[0] + (color[0] - BACKGROUND[0]) * weight),
        round(BACKGROUND[1] + (color[1] - BACKGROUND[1]) * weight),
        round(BACKGROUND[2] + (color[2] - BACKGROUND[2]) * weight),
    )


class DefenseAttackRenderer:
    """
    Draws one copy of a :class:`DefenseAttackCore`.

    :param config: the game (field, radii, episode length)
    :param render_mode: ``"rgb_array"`` (``draw`` returns an ``(H, W, 3)`` uint8 frame) or ``"human"`` (a window)
    """

    def __init__(self, config: DefenseAttackConfig, render_mode: str) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        import pygame

        self.config = config
        self.render_mode = render_mode
        self.size = SIZE
        self.scale = SIZE / (2.0 * config.field_size)
        self.surface = pygame.Surface((SIZE, SIZE))
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        self._font: Any = None
        try:
            if not pygame.font.get_init():
                pygame.font.init()
            self._font = pygame.font.Font(None, 22)
        except Exception:  # no font support (SDL_ttf missing): no status line
            self._font = None
        # Per copy: the step count of the last recorded position, and one trail per body (attackers, then defenders).
        self._trail_t: dict[int, int] = {}
        self._trails: dict[int, list[deque[tuple[int, int]]]] = {}

    # --------------------------------------------------------------------------------------------- geometry
    def to_pixels(self, point: np.ndarray) -> tuple[int, int]:
        """:return: the pixel of a field point (x to the right, y up)"""
        x = (float(point[0]) + self.config.field_size) * self.scale
        y = (self.config.field_size - float(point[1])) * self.scale
        return round(x), round(y)

    def _pixels(self, length: float) -> int:
        return max(1, round(length * self.scale))

    # ---------------------------------------------------------------------------------------------- trails
    def reset(self) -> None:
        """Forget the trails (a new episode starts)."""
        self._trail_t.clear()
        self._trails.clear()

    def _update_trails(self, core: DefenseAttackCore, copy: int) -> list[deque[tuple[int, int]]]:
        """Record the bodies' current pixels once per step (drawing twice at one step records once)."""
        t = int(core.t[copy])
        last = self._trail_t.get(copy)
        if last is None or t < last:  # first frame, or a new episode the renderer was not told about
            n_bodies = core.att_pos.shape[1] + core.def_pos.shape[1]
            self._trails[copy] = [deque(maxlen=TRAIL_LENGTH) for _ in range(n_bodies)]
        trails = self._trails[copy]
        points = [self.to_pixels(p) for p in core.att_pos[copy]] + [self.to_pixels(p) for p in core.def_pos[copy]]
        for trail, point in zip(trails, points, strict=True):
            if last == t and trail:
                trail[-1] = point
            else:
                trail.append(point)
        self._trail_t[copy] = t
        return trails

    # ------------------------------------------------------------------------------------------------ draw
    def draw(self, core: DefenseAttackCore, copy: int) -> np.ndarray | None:
        """
        :param core: the game state
        :param copy: which copy to draw
        :return: an ``(H, W, 3)`` uint8 frame (``rgb_array``), ``None`` after updating the window (``human``)
        """
        import pygame

        c = self.config
        n = core.att_pos.shape[1]
        trails = self._update_trails(core, copy)
        surface = self.surface
        surface.fill(BACKGROUND)
        centre = self.to_pixels(np.zeros(2))
        pygame.draw.circle(surface, ZONE, centre, self._pixels(c.zone_radius))
        pygame.draw.circle(surface, HIT_RING, centre, self._pixels(c.hit_distance), width=1)
        pygame.draw.rect(surface, BORDER, pygame.Rect(0, 0, self.size, self.size), width=1)

        for k, trail in enumerate(trails):
            color = ATTACKER if k < n else DEFENDER
            points = list(trail)
            for i in range(1, len(points)):
                if points[i] == points[i - 1]:  # a frozen body: no dot at its centre
                    continue
                weight = 0.25 + 0.6 * i / (len(points) - 1)
                pygame.draw.line(surface, _fade(color, weight), points[i - 1], points[i], width=2)

        radius = self._pixels(c.agent_radius)
        for p in core.def_pos[copy]:
            pygame.draw.circle(surface, DEFENDER, self.to_pixels(p), radius)
        for i, p in enumerate(core.att_pos[copy]):  # attackers on top: a captured one's ring stays visible
            centre = self.to_pixels(p)
            if not core.stopped[copy, i]:
                pygame.draw.circle(surface, ATTACKER, centre, radius)
            elif core.hit[copy, i]:
                pygame.draw.circle(surface, ATTACKER, centre, radius, width=OUTLINE_WIDTH)
            else:
                pygame.draw.circle(surface, CAPTURED, centre, radius, width=OUTLINE_WIDTH)

        if self._font is not None:
            hits, captures = int(core.hit[copy].sum()), int(core.captured[copy].sum())
            line = f"t={int(core.t[copy])}/{c.max_cycles} hits={hits} captures={captures}"
            try:
                surface.blit(self._font.render(line, True, TEXT, BACKGROUND), (6, 6))
            except Exception:  # a broken font: skip the status line from now on
                self._font = None

        if self.render_mode == "rgb_array":
            return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2)), dtype=np.uint8)
        self._show(surface)
        return None

    def _show(self, surface: pygame.Surface) -> None:
        import pygame

        if self._window is None:
            pygame.display.init()
            pygame.display.set_caption("defense_attack_v0")
            self._window = pygame.display.set_mode((self.size, self.size))
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        self._window.blit(surface, (0, 0))
        pygame.display.flip()
        if self._clock is not None:
            self._clock.tick(10)

    def close(self) -> None:
        """Close the window (``human``); the offscreen surface needs nothing."""
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None
            self._clock = None
