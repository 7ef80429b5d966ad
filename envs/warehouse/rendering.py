"""
Pygame drawing of one copy of the warehouse task.

The floor ``[-world_half, world_half]^2`` fills a ``SIZE x SIZE`` picture (y up). Drawn, back to front: the shelves
(grey squares), each AGV's path so far (a thin line in its colour), the targets (small rings in the AGV's colour,
filled once the AGV touches it), the AGVs (discs in their colour) and a status line ``t=.. arrived=.. collisions=..``.
``rgb_array`` draws on an offscreen surface (no display needed); ``human`` shows the same picture in a pygame window.
pygame is imported only when a renderer is made, so the env itself does not need it.
"""

from __future__ import annotations

import numpy as np

from envs.core.drawing import Color, PygameWorldRenderer, StepTrails
from envs.warehouse.config import WarehouseConfig
from envs.warehouse.scenario import WarehouseCore

#: Picture side in pixels.
SIZE = 500

BACKGROUND: Color = (250, 250, 245)
BORDER: Color = (60, 60, 60)
SHELF: Color = (150, 120, 90)
TEXT: Color = (20, 20, 20)
#: AGV colours, cycled (tab10).
PALETTE: tuple[Color, ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)


class WarehouseRenderer(PygameWorldRenderer):
    """
    Draws one copy of a :class:`WarehouseCore`.

    :param config: the task (floor, shelves, radii)
    :param render_mode: ``"rgb_array"`` (``draw`` returns an ``(H, W, 3)`` uint8 frame) or ``"human"`` (a window)
    """

    def __init__(self, config: WarehouseConfig, render_mode: str) -> None:
        super().__init__(config.world_half, render_mode, SIZE, "warehouse_v0")
        self.config = config
        # One path per AGV, the whole episode.
        self._paths = StepTrails()

    def reset(self) -> None:
        """Forget the paths (a new episode starts)."""
        self._paths.reset()

    def draw(self, core: WarehouseCore, copy: int) -> np.ndarray | None:
        """
        :param core: the task state
        :param copy: which copy to draw
        :return: an ``(H, W, 3)`` uint8 frame (``rgb_array``), ``None`` after updating the window (``human``)
        """
        import pygame

        c = self.config
        surface = self.surface
        surface.fill(BACKGROUND)
        side = self.pixels(2 * c.shelf_half)
        for centre in core.shelves:
            left, top = self.to_pixels(centre + np.array([-c.shelf_half, c.shelf_half]))
            pygame.draw.rect(surface, SHELF, pygame.Rect(left, top, side, side))
        self.border(BORDER, 2)
        paths = self._paths.update(copy, int(core.t[copy]), [self.to_pixels(p) for p in core.pos[copy]])
        touching = core.distance[copy] <= c.arrival_distance
        for i, path in enumerate(paths):
            color = PALETTE[i % len(PALETTE)]
            if len(path) > 1:
                pygame.draw.lines(surface, color, False, list(path), width=2)
            goal = self.to_pixels(core.goal[copy, i])
            pygame.draw.circle(surface, color, goal, self.pixels(c.target_radius), width=0 if touching[i] else 2)
        for i, p in enumerate(core.pos[copy]):
            color = PALETTE[i % len(PALETTE)]
            centre = self.to_pixels(p)
            pygame.draw.circle(surface, color, centre, self.pixels(c.agent_radius))
            pygame.draw.circle(surface, BORDER, centre, self.pixels(c.agent_radius), width=1)
        line = (
            f"t={int(core.t[copy])}/{c.max_cycles} arrived={int(touching.sum())}/{core.n_agents} "
            f"collisions agv={int(core.collisions_agv[copy])} shelf={int(core.collisions_shelf[copy])}"
        )
        self.status(line, TEXT, BACKGROUND)
        return self.finish()
