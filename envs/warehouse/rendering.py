"""
Pygame drawing of one copy of the warehouse task.

The floor ``[-world_half, world_half]^2`` fills a ``SIZE x SIZE`` picture (y up). Drawn, back to front: the shelves
(grey squares), each AGV's path so far (a thin line in its colour), the targets (small rings in the AGV's colour,
filled once the AGV touches it), the AGVs (discs in their colour) and a status line ``t=.. arrived=.. collisions=..``.
``rgb_array`` draws on an offscreen surface (no display needed); ``human`` shows the same picture in a pygame window.
pygame is imported only when a renderer is made, so the env itself does not need it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from envs.warehouse.scenario import WarehouseConfig, WarehouseCore

if TYPE_CHECKING:
    import pygame

#: Picture side in pixels.
SIZE = 500

Color = tuple[int, int, int]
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


class WarehouseRenderer:
    """
    Draws one copy of a :class:`WarehouseCore`.

    :param config: the task (floor, shelves, radii)
    :param render_mode: ``"rgb_array"`` (``draw`` returns an ``(H, W, 3)`` uint8 frame) or ``"human"`` (a window)
    """

    def __init__(self, config: WarehouseConfig, render_mode: str) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        import pygame

        self.config = config
        self.render_mode = render_mode
        self.size = SIZE
        self.scale = SIZE / (2.0 * config.world_half)
        self.surface = pygame.Surface((SIZE, SIZE))
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        try:
            if not pygame.font.get_init():
                pygame.font.init()
            self._font: Any = pygame.font.Font(None, 22)
        except Exception:  # no font support (SDL_ttf missing): no status line
            self._font = None
        self._paths: dict[int, list[list[tuple[int, int]]]] = {}
        self._path_t: dict[int, int] = {}

    def to_pixels(self, point: np.ndarray) -> tuple[int, int]:
        """:return: the pixel of a floor point (x to the right, y up)"""
        w = self.config.world_half
        return round((float(point[0]) + w) * self.scale), round((w - float(point[1])) * self.scale)

    def _pixels(self, length: float) -> int:
        return max(1, round(length * self.scale))

    def reset(self) -> None:
        """Forget the paths (a new episode starts)."""
        self._paths.clear()
        self._path_t.clear()

    def _update_paths(self, core: WarehouseCore, copy: int) -> list[list[tuple[int, int]]]:
        t = int(core.t[copy])
        last = self._path_t.get(copy)
        if last is None or t < last:
            self._paths[copy] = [[] for _ in range(core.n_agents)]
        paths = self._paths[copy]
        for path, p in zip(paths, core.pos[copy], strict=True):
            point = self.to_pixels(p)
            if last == t and path:
                path[-1] = point
            else:
                path.append(point)
        self._path_t[copy] = t
        return paths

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
        side = self._pixels(2 * c.shelf_half)
        for centre in core.shelves:
            left, top = self.to_pixels(centre + np.array([-c.shelf_half, c.shelf_half]))
            pygame.draw.rect(surface, SHELF, pygame.Rect(left, top, side, side))
        pygame.draw.rect(surface, BORDER, pygame.Rect(0, 0, self.size, self.size), width=2)
        paths = self._update_paths(core, copy)
        touching = core.distance[copy] <= c.arrival_distance
        for i, path in enumerate(paths):
            color = PALETTE[i % len(PALETTE)]
            if len(path) > 1:
                pygame.draw.lines(surface, color, False, path, width=2)
            goal = self.to_pixels(core.goal[copy, i])
            pygame.draw.circle(surface, color, goal, self._pixels(c.target_radius), width=0 if touching[i] else 2)
        for i, p in enumerate(core.pos[copy]):
            color = PALETTE[i % len(PALETTE)]
            centre = self.to_pixels(p)
            pygame.draw.circle(surface, color, centre, self._pixels(c.agent_radius))
            pygame.draw.circle(surface, BORDER, centre, self._pixels(c.agent_radius), width=1)
        if self._font is not None:
            line = (
                f"t={int(core.t[copy])}/{c.max_cycles} arrived={int(touching.sum())}/{core.n_agents} "
                f"collisions agv={int(core.collisions_agv[copy])} shelf={int(core.collisions_shelf[copy])}"
            )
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
            pygame.display.set_caption("warehouse_v0")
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
