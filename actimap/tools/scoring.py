"""How a run's semantic map compares with the world it ran in (DESIGN §4.5's ``pieces``).

The emulated world knows the truth: where the person performed each activity (the place
the map should find), which furniture it was, and the furniture's location type — walls
within the location-type distance of its footprint, by side (DESIGN §3, Fig. 3).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable, Iterable, Sequence

import numpy as np

from actimap.host.mapping.location_type import location_type_of_sides

if TYPE_CHECKING:  # run-time imports would pull the emulators into every scoring caller
    from actimap.host.mapping.grid import OccupancyGrid
    from actimap.tools.emulators.person import StepTruth
    from actimap.tools.emulators.world import Furniture, World

#: A place further than this from every activity's truth is not that piece's place (m).
MAX_PLACE_ERROR_M = 1.0
#: A wall this close to a side of the footprint makes the side walled (m; DESIGN §3).
WALL_DISTANCE_M = 0.20
#: Points checked along each side; most must lie near a wall for it to count.
SIDE_SAMPLES = 7


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def true_location_type(world: World, furniture: Furniture) -> str:
    """The location type of one piece from the world's walls (not from any map)."""
    walls = [(np.asarray(a, float), np.asarray(b, float)) for a, b in world.walls]
    d, w = furniture.depth / 2.0, furniture.width / 2.0
    # local side -> (points along it, just outside the footprint); u = front/back axis
    along = np.linspace(-0.9, 0.9, SIDE_SAMPLES)
    sides = {
        "+u": [(d + 0.01, s * w) for s in along],
        "-u": [(-d - 0.01, s * w) for s in along],
        "+v": [(s * d, w + 0.01) for s in along],
        "-v": [(s * d, -w - 0.01) for s in along],
    }
    walled = set()
    for name, local in sides.items():
        points = np.asarray(furniture.to_map(local), dtype=float).reshape(-1, 2)
        near = np.full(len(points), np.inf)
        for a, b in walls:
            near = np.minimum(near, _segment_distance(points, a, b))
        if np.mean(near <= WALL_DISTANCE_M) >= 0.6:
            walled.add(name)
    return location_type_of_sides(walled)


def in_mapped_space(
    grid: OccupancyGrid, x: float, y: float, reach_m: float = 1.5, rays: int = 8, min_rays: int = 5
) -> bool:
    """True when the map holds the space round (x, y): of ``rays`` directions, at least
    ``min_rays`` meet a known cell of ``grid`` (free floor, a wall, a piece's outline)
    within ``reach_m``.  A place's own cell may stay unknown — the laser sees a bed's or a
    sofa's edge, never the top the person lies or sits on, nor the wall behind it, so the
    three directions toward that wall may all be unknown — but in a room the robot only
    watched through a door, most directions are (issue 13)."""
    classes = grid.classes()
    steps = np.arange(0.0, reach_m + 1e-9, grid.resolution)
    angles = np.arange(rays) * (2.0 * math.pi / rays)
    xs = x + np.cos(angles)[:, None] * steps[None, :]
    ys = y + np.sin(angles)[:, None] * steps[None, :]
    ix, iy = grid.world_to_cell(xs, ys)
    inside = grid.inside(ix, iy)
    known = np.zeros(xs.shape, dtype=bool)
    known[inside] = classes[iy[inside], ix[inside]] >= 0
    return int(known.any(axis=1).sum()) >= min_rays


def score_places(
    places: Iterable[dict],
    steps: Sequence[StepTruth],
    world: World,
    map_to_world: Callable[[float, float], tuple[float, float]],
) -> dict:
    """Per furniture piece the person used: the label, place error and location type of
    the run's place nearest where the person performed its activity.

    ``places``: ``semantic.json``'s places; ``steps``: the person's :class:`StepTruth`
    list; ``map_to_world``: the agent's map frame to world axes.  Returns
    ``{"correct", "total", "pieces": [{furniture, type, label, place (its id), correct, error_m,
    location_type, location_type_correct, in_mapped_space}]}`` (DESIGN §4.5;
    ``in_mapped_space`` is the place's ``"mapped"``, see :func:`in_mapped_space`, None
    when there is no place or it does not say).
    """
    places = list(places)
    pieces, seen = [], set()
    for step in steps:
        if step.furniture_name in seen:
            continue
        seen.add(step.furniture_name)
        furniture = world.furniture[step.furniture_index]
        best, best_d = None, MAX_PLACE_ERROR_M
        for place in places:
            wx, wy = map_to_world(*place["position"])
            dist = math.hypot(wx - step.place[0], wy - step.place[1])
            if dist <= best_d:
                best, best_d = place, dist
        truth_type = true_location_type(world, furniture)
        label = best["label"] if best else None
        pieces.append(
            {
                "furniture": step.furniture_name,
                "type": step.furniture_type,
                "label": label,
                "place": best["id"] if best else None,
                "correct": label == step.furniture_type,
                "error_m": round(best_d, 3) if best else None,
                "location_type": truth_type,
                "location_type_correct": (best.get("location_type") == truth_type)
                if best
                else False,
                "in_mapped_space": best.get("mapped") if best else None,
            }
        )
    return {"correct": sum(p["correct"] for p in pieces), "total": len(pieces), "pieces": pieces}
