"""Is there a mapped wall near a point?  The one grid query the person's trackers need.

A door jamb or a wall's corner seen end-on is as thin as a leg in one scan, and a
dead-reckoned wearer must not walk through a wall; the occupancy grid has held the walls
for many scans, so either question is a look at the cells round the point.
"""

import math

import cv2
import numpy as np
from numpy.typing import ArrayLike

from actimap.host.mapping.grid import OCCUPIED_THRESH, OccupancyGrid

_OCCUPIED_LOG_ODDS = math.log(OCCUPIED_THRESH / (1.0 - OCCUPIED_THRESH))


def near_wall(grid: OccupancyGrid, x: float, y: float, radius_m: float = 0.1) -> bool:
    """True when a cell within ``radius_m`` of map point (x, y) is occupied in ``grid``."""
    return bool(near_walls(grid, np.array([x], float), np.array([y], float), radius_m)[0])


def near_walls(
    grid: OccupancyGrid, xs: ArrayLike, ys: ArrayLike, radius_m: float = 0.1
) -> np.ndarray:
    """``near_wall`` for arrays of points at once (a boolean array); off the map is free.

    One look at the cells round the points' bounding box (grown by ``radius_m``), dilated
    once: this runs for every waist sample while the wearer is out of view."""
    ix, iy = grid.world_to_cell(xs, ys)
    out = np.zeros(np.shape(ix), bool)
    inside = (iy >= 0) & (ix >= 0) & (iy < grid.height) & (ix < grid.width)
    if not inside.any():
        return out
    reach = max(0, int(math.ceil(radius_m / grid.resolution)))
    i0, j0 = max(0, int(iy[inside].min()) - reach), max(0, int(ix[inside].min()) - reach)
    i1 = min(grid.height, int(iy[inside].max()) + reach + 1)
    j1 = min(grid.width, int(ix[inside].max()) + reach + 1)
    occupied: np.ndarray = (grid.log_odds[i0:i1, j0:j1] > _OCCUPIED_LOG_ODDS).astype(np.uint8)
    if reach:
        occupied = cv2.dilate(occupied, np.ones((2 * reach + 1, 2 * reach + 1), np.uint8))
    out[inside] = occupied[iy[inside] - i0, ix[inside] - j0] > 0
    return out
