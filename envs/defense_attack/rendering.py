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

import numpy as np

from envs.core.drawing import Color, PygameWorldRenderer, StepTrails
from envs.defense_attack.config import DefenseAttackConfig
from envs.defense_attack.scenario import DefenseAttackCore

#: Picture side in pixels.
SIZE = 500
#: Positions kept per body for its trail.
TRAIL_LENGTH = 10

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


class DefenseAttackRenderer(PygameWorldRenderer):
    """
    Draws one copy of a :class:`DefenseAttackCore`.

    :param config: the game (field, radii, episode length)
    :param render_mode: ``"rgb_array"`` (``draw`` returns an ``(H, W, 3)`` uint8 frame) or ``"human"`` (a window)
    """

    def __init__(self, config: DefenseAttackConfig, render_mode: str) -> None:
        super().__init__(config.field_size, render_mode, SIZE, "defense_attack_v0")
        self.config = config
        # One trail per body: attackers, then defenders.
        self._trails = StepTrails(TRAIL_LENGTH)

    def reset(self) -> None:
        """Forget the trails (a new episode starts)."""
        self._trails.reset()

    def draw(self, core: DefenseAttackCore, copy: int) -> np.ndarray | None:
        """
        :param core: the game state
        :param copy: which copy to draw
        :return: an ``(H, W, 3)`` uint8 frame (``rgb_array``), ``None`` after updating the window (``human``)
        """
        import pygame

        c = self.config
        n = core.att_pos.shape[1]
        bodies = [self.to_pixels(p) for p in core.att_pos[copy]] + [self.to_pixels(p) for p in core.def_pos[copy]]
        trails = self._trails.update(copy, int(core.t[copy]), bodies)
        surface = self.surface
        surface.fill(BACKGROUND)
        centre = self.to_pixels(np.zeros(2))
        pygame.draw.circle(surface, ZONE, centre, self.pixels(c.zone_radius))
        pygame.draw.circle(surface, HIT_RING, centre, self.pixels(c.hit_distance), width=1)
        self.border(BORDER, 1)

        for k, trail in enumerate(trails):
            color = ATTACKER if k < n else DEFENDER
            points = list(trail)
            for i in range(1, len(points)):
                if points[i] == points[i - 1]:  # a frozen body: no dot at its centre
                    continue
                weight = 0.25 + 0.6 * i / (len(points) - 1)
                pygame.draw.line(surface, _fade(color, weight), points[i - 1], points[i], width=2)

        radius = self.pixels(c.agent_radius)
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

        hits, captures = int(core.hit[copy].sum()), int(core.captured[copy].sum())
        self.status(f"t={int(core.t[copy])}/{c.max_cycles} hits={hits} captures={captures}", TEXT, BACKGROUND)
        return self.finish()
