"""Paths on the occupancy grid, for the follower to reach where a lost person was last seen.

A person who walks through a door leaves the camera's view; heading straight for the last
place they were seen drives the robot into the wall beside the door.  :func:`plan_path`
runs A* (8-connected) over the SLAM grid pooled to ``cell_m`` cells, a costmap in the
manner of ROS ``costmap_2d``: walls grown by the robot's radius plus a margin are
impassable; within ``inflate_m`` of a wall a cell costs up to ``inflation_cost`` times more,
so paths keep to the middle of a door rather than grazing its jamb (a robot that grazes the
jamb stops in front of it, too close to drive on); unknown cells cost more too (the far
side of a door is often still unmapped).  A robot already closer to a wall than the
margin may leave through the impassable band within ``escape_m`` of where it stands.
Returns map-frame waypoints from the start to the goal, or None when no path exists.
"""

import heapq
import math
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

_UNKNOWN_COST = 3.0
_STEPS = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, math.sqrt(2)),
    (1, -1, math.sqrt(2)),
    (-1, 1, math.sqrt(2)),
    (-1, -1, math.sqrt(2)),
]


def plan_path(
    grid: Any,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    robot_radius_m: float = 0.17,
    margin_m: float = 0.06,
    cell_m: float = 0.10,
    max_cells: int = 60000,
    inflate_m: float = 0.5,
    inflation_cost: float = 4.0,
    escape_m: float = 0.3,
    goal_reach: int = 8,
) -> list[tuple[float, float]] | None:
    """Waypoints (x, y) from ``start_xy`` to ``goal_xy`` over ``grid``, or None."""
    pooled = _pooled(grid, robot_radius_m + margin_m, cell_m)
    if pooled is None:
        return None
    wall, known, blocked, res = pooled
    h, w = wall.shape
    cost = np.where(known, 1.0, _UNKNOWN_COST)
    clear_m = cv2.distanceTransform((1 - wall).astype(np.uint8), cv2.DIST_L2, 3) * res
    cost = cost + inflation_cost * np.clip((inflate_m - clear_m) / inflate_m, 0.0, 1.0)
    start, goal = _cell(grid, res, start_xy), _cell(grid, res, goal_xy)
    if not (0 <= goal[0] < h and 0 <= goal[1] < w and 0 <= start[0] < h and 0 <= start[1] < w):
        return None
    # Where the robot can get to: the open space it stands in (or, grazing a wall, the
    # open space next to it).  A goal in a wall, in furniture or behind a wall it cannot
    # get round becomes the nearest cell of that space.
    reach = int(math.ceil(escape_m / res))
    space = _robot_space(blocked, start, reach)
    if space is None:
        return None
    if not space[goal]:
        goal = _nearest_cell(space, goal, goal_reach, sight=wall)
        if goal is None:
            return None
    # The robot is where it is, whatever the inflation says: it may leave from there.
    i0, j0 = max(0, start[0] - reach), max(0, start[1] - reach)
    near = blocked[i0 : start[0] + reach + 1, j0 : start[1] + reach + 1]
    near &= wall[i0 : start[0] + reach + 1, j0 : start[1] + reach + 1].astype(bool)
    blocked[start] = False
    best = {start: 0.0}
    came = {}
    frontier = [(0.0, start)]
    expanded = 0
    while frontier and expanded < max_cells:
        _, here = heapq.heappop(frontier)
        if here == goal:
            break
        expanded += 1
        g_here = best[here]
        for di, dj, length in _STEPS:
            nxt = (here[0] + di, here[1] + dj)
            if not (0 <= nxt[0] < h and 0 <= nxt[1] < w) or blocked[nxt]:
                continue
            g = g_here + length * cost[nxt]
            if g < best.get(nxt, math.inf):
                best[nxt] = g
                came[nxt] = here
                heuristic = math.hypot(goal[0] - nxt[0], goal[1] - nxt[1])
                heapq.heappush(frontier, (g + heuristic, nxt))
    if goal not in came and goal != start:
        return None
    path = [goal]
    while path[-1] != start:
        path.append(came[path[-1]])
    path.reverse()
    return [(grid.origin[0] + (j + 0.5) * res, grid.origin[1] + (i + 0.5) * res) for i, j in path]


def view_point(
    grid: Any,
    start_xy: tuple[float, float],
    target_xy: tuple[float, float],
    tried: Sequence[tuple[float, float]] = (),
    near_m: float = 0.7,
    far_m: float = 2.0,
    robot_radius_m: float = 0.17,
    margin_m: float = 0.06,
    cell_m: float = 0.10,
    escape_m: float = 0.3,
    skip_m: float = 0.4,
    tried_m: float = 0.6,
    approach_xy: tuple[float, float] | None = None,
) -> tuple[float, float] | None:
    """A spot (x, y) the robot can reach from ``start_xy`` between ``near_m`` and ``far_m``
    from ``target_xy`` with no mapped wall on the line of sight to it, nearest the robot
    and at least ``tried_m`` from every spot in ``tried``; None if there is none.

    The last ``skip_m`` of the sight line is not checked: a person sits on a sofa or at a
    table whose outline the grid holds, and the camera looks over it.  Unknown cells do
    not block the view (the room the person went into may not be mapped yet: going to
    look is how it gets mapped).

    The grid cannot tell the sofa the person sits on from a wall they stand beside, so a
    dead-reckoned person 0.15 m beyond the bathroom wall looked in sight from the bedroom
    through that wall (seed 3 of the default world: the robot tried two bedroom spots
    while the person stood at the bath sink).  ``approach_xy``, a point on the floor the
    person walked over on their way there (their position ``skip_m`` back along their
    way), settles which side they are on: a spot must also see it over its whole length.
    Should no spot do so, the rule without it stands."""
    pooled = _pooled(grid, robot_radius_m + margin_m, cell_m)
    if pooled is None:
        return None
    wall, _, blocked, res = pooled
    h, w = wall.shape
    start, target = _cell(grid, res, start_xy), _cell(grid, res, target_xy)
    if not (0 <= start[0] < h and 0 <= start[1] < w):
        return None
    space = _robot_space(blocked, start, int(math.ceil(escape_m / res)))
    if space is None:
        return None
    ring = int(math.ceil(far_m / res))
    i0, j0 = max(0, target[0] - ring), max(0, target[1] - ring)
    cells = np.argwhere(space[i0 : target[0] + ring + 1, j0 : target[1] + ring + 1])
    if len(cells) == 0:
        return None
    cells = cells + (i0, j0)
    xs = grid.origin[0] + (cells[:, 1] + 0.5) * res
    ys = grid.origin[1] + (cells[:, 0] + 0.5) * res
    tx, ty = target_xy
    dist = np.hypot(xs - tx, ys - ty)
    keep = (dist >= near_m) & (dist <= far_m)
    for px, py in tried:
        keep &= np.hypot(xs - px, ys - py) >= tried_m
    xs, ys, dist = xs[keep], ys[keep], dist[keep]
    if len(xs) == 0:
        return None
    clear = _sight_clear(grid, wall, res, xs, ys, target_xy, skip_m, far_m)
    if not clear.any():
        return None
    if approach_xy is not None:
        # The approach point lies on open floor: only its own cell may be a wall's.
        seen = clear & _sight_clear(grid, wall, res, xs, ys, approach_xy, 0.5 * res, far_m + skip_m)
        if seen.any():
            clear = seen
    sx, sy = start_xy
    k = int(np.argmin(np.where(clear, np.hypot(xs - sx, ys - sy), np.inf)))
    return float(xs[k]), float(ys[k])


def _sight_clear(grid, wall, res, xs, ys, target_xy, skip_m, far_m):
    """For each spot (``xs``, ``ys``): no wall cell of the pooled ``wall`` on the line to
    ``target_xy`` but in its last ``skip_m``; sampled every half cell."""
    h, w = wall.shape
    tx, ty = target_xy
    dist = np.maximum(np.hypot(xs - tx, ys - ty), 1e-6)
    steps = int(math.ceil(far_m / (0.5 * res))) + 1
    frac = np.linspace(0.0, 1.0, steps)[None, :] * np.maximum(1.0 - skip_m / dist, 0.0)[:, None]
    lx = xs[:, None] + (tx - xs)[:, None] * frac
    ly = ys[:, None] + (ty - ys)[:, None] * frac
    li = np.clip(np.floor((ly - grid.origin[1]) / res).astype(int), 0, h - 1)
    lj = np.clip(np.floor((lx - grid.origin[0]) / res).astype(int), 0, w - 1)
    return ~wall.astype(bool)[li, lj].any(axis=1)


def _pooled(grid, grow_m, cell_m):
    """The grid pooled to ``cell_m`` cells: (wall uint8, known bool, blocked bool — walls
    grown by ``grow_m`` — and the pooled cell size), or None for a grid too small."""
    classes = grid.classes()
    pool = max(1, int(round(cell_m / grid.resolution)))
    h, w = classes.shape[0] // pool, classes.shape[1] // pool
    if h < 2 or w < 2:
        return None
    blocks = classes[: h * pool, : w * pool].reshape(h, pool, w, pool)
    wall = (blocks == 100).any(axis=(1, 3)).astype(np.uint8)
    known = (blocks == 0).any(axis=(1, 3))
    res = grid.resolution * pool
    grow = int(math.ceil(grow_m / res))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))
    return wall, known, cv2.dilate(wall, kernel).astype(bool), res


def _cell(grid, res, xy):
    return (
        int(math.floor((xy[1] - grid.origin[1]) / res)),
        int(math.floor((xy[0] - grid.origin[0]) / res)),
    )


def _robot_space(blocked, start, reach):
    """The open space the robot at cell ``start`` stands in (or, grazing a wall, the open
    space within ``reach`` cells of it), as a boolean mask; None if there is none."""
    _, regions = cv2.connectedComponents((~blocked).astype(np.uint8), connectivity=8)
    exit_cell = _nearest_cell(regions > 0, start, reach)
    if exit_cell is None:
        return None
    return regions == regions[exit_cell]


def _nearest_cell(mask, target, reach, sight=None):
    """The True cell of boolean ``mask`` nearest ``target`` within ``reach`` cells, or None.

    With ``sight`` (the wall cells), the nearest one with no wall cell on the straight
    line from ``target`` comes first: a goal just beyond a wall (where the person was
    dead-reckoned to, 0.15 m inside the bathroom, by the sink) is reached on its own side,
    not on the floor of the room behind the wall that the grown walls left a cell nearer
    (seed 3 of the default world: the robot reached the bathroom door, then turned back
    for the bedroom).  Only when no cell is in sight (a goal inside a piece's outline)
    does the nearest of all do."""
    i0, j0 = max(0, target[0] - reach), max(0, target[1] - reach)
    cells = np.argwhere(mask[i0 : target[0] + reach + 1, j0 : target[1] + reach + 1])
    if len(cells) == 0:
        return None
    cells = cells + (i0, j0)
    d = (cells[:, 0] - target[0]) ** 2 + (cells[:, 1] - target[1]) ** 2
    if sight is not None:
        # Each line sampled every half cell; the target's own cell may be a wall's.
        frac = np.linspace(0.0, 1.0, 4 * reach + 2)[None, :]
        li = np.rint(target[0] + (cells[:, :1] - target[0]) * frac).astype(int)
        lj = np.rint(target[1] + (cells[:, 1:] - target[1]) * frac).astype(int)
        own = (li == target[0]) & (lj == target[1])
        hidden = (sight[li, lj].astype(bool) & ~own).any(axis=1)
        if not hidden.all():
            d = np.where(hidden, np.iinfo(d.dtype).max, d)
    k = int(np.argmin(d))
    return int(cells[k, 0]), int(cells[k, 1])
