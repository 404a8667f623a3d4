"""The location type of a place, from the occupancy grid around it (paper §3.3, Fig. 3).

The paper's five types — ``free`` (l1, adjacent to no wall), ``wall`` (l2, one wall),
``corner`` (l3, two walls at a right angle), ``between_walls`` (l4, two opposite walls) and
``enclosed`` (l5, three walls) — describe the *furniture*: a wall counts when it lies within
``wall_distance_m`` (paper: 20 cm) of the furniture's footprint, side by side.  Two things
make that harder than it sounds, and this module deals with both explicitly:

1. **The place is where the person was, not the furniture.**  A person stands in front of a
   sink and sits on a sofa; measuring wall distances from their position would call every
   sink "free".  So the footprint is estimated from the grid: the compact occupied blob
   nearest the person (the person's own disc excluded — a person standing still for
   minutes shows up in the grid too) is taken as the furniture's outline and its box, in
   the room's axes, as the footprint.  When the grid shows only one face of the piece (its
   sides hidden against walls), the box is extended away from the person to a typical
   depth, stopping at the first wall.
2. **The grid holds furniture as well as walls.**  Walls are long straight occupied runs;
   furniture outlines are compact.  Runs at least ``wall_min_length_m`` long (by default
   a little longer than the longest footprint the model knows) along the room's axes are
   walls, chained across the gaps where furniture hides them from the laser and run on
   behind furniture into corners; thin stubs attached to them (door frames, alcove sides)
   count as wall too, while other furniture — free-standing or against a wall — does not.

The room's axes come from the grid itself (the orientation that makes the occupied cells'
projections sharpest), so a map built in the robot's start frame at any angle works.

Grid layout (the same as ``host.mapping.grid.OccupancyGrid``): ``probability[iy, ix]`` is
the occupancy probability of the cell whose lower-left corner is ``origin + (ix, iy) *
resolution`` (metres, map frame); unknown cells are 0.5 (or NaN).  :func:`as_occupancy`
accepts an ``OccupancyGrid``, such a triple, or an :class:`OccupancyView`.

Known limits: a piece flush inside an alcove whose side walls are shorter than
``wall_min_length_m`` and attached to nothing long merges with those walls into one blob;
furniture seen only as legs is footprinted by its nearest leg.
"""

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike

from actimap.host.geometry import to_parent
from actimap.vocabulary import LOCATION_TYPES

#: Parts of one outline closer than this are one piece (a break in what the laser saw).
JOIN_GAP_M = 0.1

#: A blob no bigger than this is a leg (the laser sees tables, desks, chairs by their legs).
LEG_MAX_M = 0.15
#: Legs of one piece lie no further apart than this (a 1.2 m x 0.8 m table's diagonal).
LEG_SPAN_M = 1.45

#: map_server's free threshold (conventions.md): below it a cell is free floor.
FREE_THRESHOLD = 0.196

#: The shallowest furniture (a shelf): faces nearer together than this are one face.
MIN_DEPTH_M = 0.25

#: Side names of a footprint in the room's axes: (axis, sign); axis 0 = u, 1 = v.
SIDES = {"-u": (0, -1), "+u": (0, 1), "-v": (1, -1), "+v": (1, 1)}


class OccupancyView:
    """A plain occupancy array with its geometry: what the classifier and pictures read."""

    __slots__ = ("probability", "resolution", "origin")

    def __init__(self, probability: ArrayLike, resolution: float, origin: Sequence[float]) -> None:
        self.probability = np.asarray(probability, dtype=np.float64)
        if self.probability.ndim != 2:
            raise ValueError("an occupancy array must be 2-D (rows = y, columns = x)")
        self.resolution = float(resolution)
        if not self.resolution > 0:
            raise ValueError("resolution must be positive (metres per cell)")
        self.origin = (float(origin[0]), float(origin[1]))

    @property
    def height(self) -> int:
        return self.probability.shape[0]

    @property
    def width(self) -> int:
        return self.probability.shape[1]


def as_occupancy(grid: Any) -> OccupancyView:
    """An :class:`OccupancyView` of ``grid``.

    Accepts an ``OccupancyView``; an object with ``resolution``, ``origin`` and either a
    ``probability()`` / ``probabilities()`` method or a ``log_odds`` array (the SLAM's
    ``OccupancyGrid``); or a ``(probability_array, resolution, origin)`` triple.
    """
    if isinstance(grid, OccupancyView):
        return grid
    if isinstance(grid, (tuple, list)) and len(grid) == 3:
        return OccupancyView(*grid)
    resolution = getattr(grid, "resolution", None)
    origin = getattr(grid, "origin", None)
    if resolution is None or origin is None:
        raise TypeError("not an occupancy grid: need resolution, origin and probabilities")
    for name in ("probability", "probabilities"):
        method = getattr(grid, name, None)
        if callable(method):
            return OccupancyView(method(), resolution, origin)
    log_odds = getattr(grid, "log_odds", None)
    if log_odds is not None:
        return OccupancyView(
            1.0 / (1.0 + np.exp(-np.asarray(log_odds, np.float64))), resolution, origin
        )
    raise TypeError("not an occupancy grid: need a probability() method or log_odds")


class LocationAnalysis:
    """The classifier's answer and how it got there (for pictures, tests and debugging).

    ``footprint`` is the furniture box as 4 corners (x, y) in the map frame;
    ``walled_sides`` the sides (of ``SIDES``) with a wall within the distance;
    ``orientation_rad`` the room axis u in the map frame; ``found_furniture`` False when no
    blob was near the person and a default footprint at the person was used.
    """

    __slots__ = ("location_type", "footprint", "walled_sides", "orientation_rad", "found_furniture")

    def __init__(
        self,
        location_type: str,
        footprint: Any,
        walled_sides: Iterable[str],
        orientation_rad: float,
        found_furniture: bool,
    ) -> None:
        self.location_type = location_type
        self.footprint = footprint
        self.walled_sides = walled_sides
        self.orientation_rad = orientation_rad
        self.found_furniture = found_furniture

    def __repr__(self) -> str:
        return (
            f"LocationAnalysis({self.location_type!r}, walls={sorted(self.walled_sides)}, "
            f"furniture={self.found_furniture})"
        )


def location_type_of_sides(walled_sides: Iterable[str]) -> str:
    """Fig. 3 from the set of walled sides: 0 free, 1 wall, 2 adjacent corner, 2 opposite
    between_walls, 3 or 4 enclosed."""
    walled = set(walled_sides)
    if not walled:
        return LOCATION_TYPES[0]
    if len(walled) == 1:
        return LOCATION_TYPES[1]
    if len(walled) == 2:
        axes = {SIDES[s][0] for s in walled}
        return LOCATION_TYPES[2] if len(axes) == 2 else LOCATION_TYPES[3]
    return LOCATION_TYPES[4]


class LocationTypeClassifier:
    """Classifies places into the five location types; every distance is in metres.

    ``wall_distance_m``: the paper's adjacency threshold (20 cm).  ``footprints``: typical
    ``{type: (width_m, depth_m)}`` (the model's); they set the default wall length and the
    depth a one-faced blob is extended to.  ``search_radius_m``: how far from the person the
    furniture outline may start.  ``person_radius_m``: the person's own disc, ignored.
    ``side_coverage``: the fraction of a side that must have wall within the distance.
    """

    def __init__(
        self,
        wall_distance_m: float = 0.2,
        footprints: Mapping[str, tuple[float, float]] | None = None,
        occupied_threshold: float = 0.65,
        wall_min_length_m: float | None = None,
        search_radius_m: float = 1.0,
        person_radius_m: float = 0.2,
        window_m: float = 3.0,
        side_coverage: float = 0.5,
        default_size_m: float = 0.5,
    ) -> None:
        sizes = [max(w, d) for w, d in dict(footprints or {}).values()]
        depths = [min(w, d) for w, d in dict(footprints or {}).values()]
        self.wall_distance_m = float(wall_distance_m)
        self.occupied_threshold = float(occupied_threshold)
        self.wall_min_length_m = float(
            wall_min_length_m if wall_min_length_m is not None else max(sizes, default=2.0) + 0.2
        )
        self.max_depth_m = float(max(depths, default=default_size_m))
        self.largest_footprint_m = (max(sizes, default=2.0), max(depths, default=1.5))
        self.search_radius_m = float(search_radius_m)
        self.person_radius_m = float(person_radius_m)
        self.window_m = float(max(window_m, 2 * self.wall_min_length_m))
        self.side_coverage = float(side_coverage)
        self.hidden_reach_m = float(max(sizes, default=2.0))
        self.default_size_m = float(default_size_m)

    def classify(self, grid: Any, x: float, y: float) -> str:
        """The location type name of a place where the person stood/sat at (x, y)."""
        return self.analyse(grid, x, y).location_type

    def analyse(self, grid: Any, x: float, y: float) -> LocationAnalysis:
        view = as_occupancy(grid)
        res = view.resolution
        probability = np.nan_to_num(view.probability, nan=0.5)
        occupied = probability > self.occupied_threshold
        # The raster is centred on the grid cell holding the person, so an unrotated room
        # maps cell to cell exactly.
        x = view.origin[0] + (math.floor((x - view.origin[0]) / res) + 0.5) * res
        y = view.origin[1] + (math.floor((y - view.origin[1]) / res) + 0.5) * res
        theta = _room_orientation(occupied, view, x, y, self.window_m)
        aligned = _aligned_raster(occupied, view, x, y, theta, self.window_m)
        free = _sampled_raster(probability < FREE_THRESHOLD, view, x, y, theta, self.window_m)
        free &= ~aligned  # a rotated line's samples can fall beside it, on the floor
        half = aligned.shape[0] // 2  # the person is in cell (half, half)
        walls, hidden = _wall_lines(
            aligned,
            free,
            max(2, int(round(self.wall_min_length_m / res))),
            max(1, int(round(self.hidden_reach_m / res))),
        )
        # Stubs are wall *evidence* for this piece, but never ruled out as this piece: a
        # one-faced piece flush in a corner looks like one.
        structure = (
            walls | hidden | _wall_stubs(aligned & ~walls, walls, int(round(MIN_DEPTH_M / res)))
        )

        jj, ii = np.mgrid[0 : aligned.shape[0], 0 : aligned.shape[1]]
        dist_m = np.hypot(ii - half, jj - half) * res
        blob, legged = self._nearest_blob(
            aligned & ~walls & (dist_m > self.person_radius_m), dist_m, res, walls
        )
        found = blob is not None
        if found:
            j_idx, i_idx = np.nonzero(blob)
            box = [i_idx.min(), i_idx.max() + 1, j_idx.min(), j_idx.max() + 1]
            box = self._extend_thin_box(
                box, free, walls | hidden, res, away_from=half if legged else None
            )
        else:
            blob = np.zeros_like(aligned)
            k = max(1, int(round(self.default_size_m / res / 2)))
            box = [half - k + 1, half + k, half - k + 1, half + k]

        evidence = structure & ~blob
        walled = {side for side in SIDES if self._wall_on_side(evidence, box, side, res)}
        corners = _box_corners(box, half, res, theta, x, y)
        return LocationAnalysis(location_type_of_sides(walled), corners, walled, theta, found)

    def _nearest_blob(self, candidates, dist_m, res, walls):
        """The compact blob nearest the person within the search radius, and whether it
        is a set of legs.

        Pieces of one outline that the laser saw with a small break (a bed's two long
        sides, a leg apart from its frame) are joined: components within
        ``JOIN_GAP_M`` of the blob are added as long as the whole stays furniture-sized —
        except straight runs from wall to wall, which are short walls (an alcove's end).
        """
        count, labels, stats, _ = cv2.connectedComponentsWithStats(
            candidates.astype(np.uint8), connectivity=8
        )
        max_cells = self.wall_min_length_m / res
        compact = [
            label
            for label in range(1, count)
            if max(stats[label, cv2.CC_STAT_WIDTH], stats[label, cv2.CC_STAT_HEIGHT]) <= max_cells
        ]
        near_wall = cv2.dilate(walls.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        joinable = {
            label
            for label in compact
            if not _wall_to_wall(stats[label], labels == label, near_wall)
        }
        best, best_d = None, self.search_radius_m
        for label in compact:
            d = dist_m[labels == label].min()
            if d <= best_d:
                best, best_d = label, d
        if best is None:
            return None, False
        blob = labels == best
        if max(stats[best, cv2.CC_STAT_WIDTH], stats[best, cv2.CC_STAT_HEIGHT]) * res <= LEG_MAX_M:
            blob = self._join_legs(blob, labels, stats, compact, res)
            return blob, _count_components(blob) > 1
        join = 2 * max(1, int(round(JOIN_GAP_M / res))) + 1
        while True:
            near = cv2.dilate(blob.astype(np.uint8), np.ones((join, join), np.uint8)).astype(bool)
            touching = set(np.unique(labels[near & (labels > 0)]).tolist()) & joinable
            grown = np.isin(labels, sorted(touching)) | blob
            j_idx, i_idx = np.nonzero(grown)
            too_big = max(np.ptp(i_idx), np.ptp(j_idx)) + 1 > max_cells
            if too_big or grown.sum() == blob.sum():
                return blob, False
            blob = grown

    def _join_legs(self, blob, labels, stats, compact, res):
        """A table, desk or chair shows the laser only its legs: join the leg-sized blobs
        nearest the first one, no two further apart than ``LEG_SPAN_M``, while together
        they still fit the largest footprint."""
        long_cells, short_cells = (
            self.largest_footprint_m[0] / res + 1,
            self.largest_footprint_m[1] / res + 1,
        )
        legs = [
            label
            for label in compact
            if max(stats[label, cv2.CC_STAT_WIDTH], stats[label, cv2.CC_STAT_HEIGHT]) * res
            <= LEG_MAX_M
        ]
        j_idx, i_idx = np.nonzero(blob)
        box = [i_idx.min(), i_idx.max(), j_idx.min(), j_idx.max()]
        cx, cy = (box[0] + box[1]) / 2, (box[2] + box[3]) / 2

        def centre(label):
            return (
                stats[label, cv2.CC_STAT_LEFT] + stats[label, cv2.CC_STAT_WIDTH] / 2,
                stats[label, cv2.CC_STAT_TOP] + stats[label, cv2.CC_STAT_HEIGHT] / 2,
            )

        span_cells = LEG_SPAN_M / res
        joined = [(cx, cy)]
        for label in sorted(legs, key=lambda lb: math.dist(centre(lb), (cx, cy))):
            if any(math.dist(centre(label), other) > span_cells for other in joined):
                continue
            x0, y0 = stats[label, cv2.CC_STAT_LEFT], stats[label, cv2.CC_STAT_TOP]
            x1 = x0 + stats[label, cv2.CC_STAT_WIDTH] - 1
            y1 = y0 + stats[label, cv2.CC_STAT_HEIGHT] - 1
            union = [min(box[0], x0), max(box[1], x1), min(box[2], y0), max(box[3], y1)]
            w, h = union[1] - union[0] + 1, union[3] - union[2] + 1
            if max(w, h) <= long_cells and min(w, h) <= short_cells:
                box = union
                blob = blob | (labels == label)
                joined.append(centre(label))
        return blob

    def _extend_thin_box(self, box, free, walls, res, away_from=None):
        """A blob one face thick (its sides hidden against walls or never seen) is
        extended into the side the laser could not see — the furniture's inside is
        unknown, the room in front of it free — through unknown cells, up to the deepest
        footprint the model knows, stopping short of a wall or of free floor.  This is
        what puts a sofa's footprint under the person sitting on it and a sink's behind
        the person standing at it.

        Legged furniture (``away_from`` = the person's raster index) has free floor under
        it, so a row of legs is extended away from the person instead, to the wall at the
        latest: the person sits in front of a desk, not under it.
        """
        depth_cells = max(1, int(round(self.max_depth_m / res)))
        thin_cells = max(3, int(round(MIN_DEPTH_M / res)))
        size = walls.shape[0]
        for axis in (0, 1):
            lo, hi = box[2 * axis], box[2 * axis + 1]
            if hi - lo >= thin_cells:
                continue
            across = slice(box[2 - 2 * axis], box[3 - 2 * axis])

            def line(k, mask, across=across, axis=axis):
                return mask[k, across] if axis == 1 else mask[across, k]

            def open_line(k):
                # Under a desk the laser sees free floor; inside a sofa it sees nothing.
                # A wall across stops it; side walls touching the line's ends do not.
                return line(k, walls).mean() < 0.5 and (
                    away_from is not None or line(k, free).mean() < 0.5
                )

            probe = range(1, 4)
            free_below = sum(line(lo - d, free).mean() for d in probe if lo - d >= 0)
            free_above = sum(line(hi - 1 + d, free).mean() for d in probe if hi - 1 + d < size)
            if away_from is not None:
                upwards = (lo + hi - 1) / 2.0 > away_from
            else:
                upwards = free_below > free_above  # the room is below: the piece extends up
            if upwards:
                while hi - lo < depth_cells and hi < size and open_line(hi):
                    hi += 1
            else:
                while hi - lo < depth_cells and lo > 0 and open_line(lo - 1):
                    lo -= 1
            box[2 * axis], box[2 * axis + 1] = lo, hi
        return box

    def _wall_on_side(self, evidence, box, side, res):
        """Whether wall cells lie within the distance of one side along enough of it."""
        axis, sign = SIDES[side]
        reach = int(math.floor(self.wall_distance_m / res + 1e-9)) + 1
        i0, i1, j0, j1 = box
        size = evidence.shape[0]
        if axis == 0:
            lo, hi = (max(0, i0 - reach), i0) if sign < 0 else (i1, min(size, i1 + reach))
            band = evidence[j0:j1, lo:hi]
            hits = band.any(axis=1)
        else:
            lo, hi = (max(0, j0 - reach), j0) if sign < 0 else (j1, min(size, j1 + reach))
            band = evidence[lo:hi, i0:i1]
            hits = band.any(axis=0)
        return hits.size > 0 and hits.mean() >= self.side_coverage


def classify_location(grid: Any, x: float, y: float, **options: Any) -> str:
    """One-shot :meth:`LocationTypeClassifier.classify` (options as its constructor)."""
    return LocationTypeClassifier(**options).classify(grid, x, y)


def _window_points(occupied, view, x, y, window_m):
    """Centres (x, y) of occupied cells within ``window_m`` of (x, y), relative to it."""
    res = view.resolution
    ix0 = max(0, int((x - window_m - view.origin[0]) / res))
    ix1 = min(view.width, int((x + window_m - view.origin[0]) / res) + 1)
    iy0 = max(0, int((y - window_m - view.origin[1]) / res))
    iy1 = min(view.height, int((y + window_m - view.origin[1]) / res) + 1)
    iy, ix = np.nonzero(occupied[iy0:iy1, ix0:ix1])
    px = view.origin[0] + (ix + ix0 + 0.5) * res - x
    py = view.origin[1] + (iy + iy0 + 0.5) * res - y
    return px, py


def _room_orientation(occupied, view, x, y, window_m):
    """The room's axis angle in [0, π/2): where the occupied cells' histograms along both
    axes are sharpest (walls collapse into few bins only when aligned with them)."""
    px, py = _window_points(occupied, view, x, y, window_m)
    if px.size < 4:
        return 0.0
    angles = np.deg2rad(np.arange(0.0, 90.0, 1.0))
    bins = int(2 * window_m / view.resolution) + 4
    best, best_score = 0.0, -1.0
    for angle in angles:
        c, s = math.cos(angle), math.sin(angle)
        u = np.floor((c * px + s * py) / view.resolution).astype(np.int64) + bins // 2
        v = np.floor((-s * px + c * py) / view.resolution).astype(np.int64) + bins // 2
        score = (np.bincount(np.clip(u, 0, bins - 1), minlength=bins) ** 2).sum() + (
            np.bincount(np.clip(v, 0, bins - 1), minlength=bins) ** 2
        ).sum()
        if score > best_score:
            best, best_score = float(angle), score
    return best


def _aligned_raster(occupied, view, x, y, theta, window_m):
    """The occupancy around (x, y) on a raster along the room's axes.

    Cell (j, i) is centred at u = (i − half)·res, v = (j − half)·res from the person.  Each
    occupied grid cell is splatted into the raster cell its centre falls in (so a rotated
    one-cell line keeps its cells, at most one apart), and when the room is rotated a 3×3
    closing joins those neighbours back into an unbroken line.
    """
    res = view.resolution
    half = int(math.ceil(window_m / res))
    px, py = _window_points(occupied, view, x, y, window_m * math.sqrt(2.0))
    c, s = math.cos(theta), math.sin(theta)
    i = np.rint((c * px + s * py) / res).astype(np.int64) + half
    j = np.rint((-s * px + c * py) / res).astype(np.int64) + half
    size = 2 * half + 1
    keep = (i >= 0) & (i < size) & (j >= 0) & (j < size)
    raster = np.zeros((size, size), bool)
    raster[j[keep], i[keep]] = True
    if abs(theta) > 1e-9:
        closed = cv2.morphologyEx(
            raster.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)
        )
        raster = closed.astype(bool)
    return raster


def _sampled_raster(mask, view, x, y, theta, window_m):
    """``mask`` of the grid on the aligned raster by nearest-cell sampling (for dense
    masks such as free space, where splatting would leave holes)."""
    res = view.resolution
    half = int(math.ceil(window_m / res))
    offsets = (np.arange(2 * half + 1) - half) * res
    u, v = np.meshgrid(offsets, offsets)
    c, s = math.cos(theta), math.sin(theta)
    ix = np.floor((x + c * u - s * v - view.origin[0]) / res).astype(np.int64)
    iy = np.floor((y + s * u + c * v - view.origin[1]) / res).astype(np.int64)
    inside = (ix >= 0) & (ix < view.width) & (iy >= 0) & (iy < view.height)
    raster = np.zeros(u.shape, bool)
    raster[inside] = mask[iy[inside], ix[inside]]
    return raster


def _wall_lines(occupied, free, min_cells, reach_cells):
    """The walls of an aligned raster: ``(walls, hidden)``.

    A wall is a straight line of occupied runs along a row or column.  Furniture standing
    against a wall hides the wall behind it from the laser, so a wall is usually seen in
    pieces with *unknown* cells between them (a door shows *free* cells instead).  Runs
    on one line are chained across gaps holding no free cell, and a chain whose runs add
    up to ``min_cells`` is a wall: its occupied cells are ``walls``; its unknown gaps, and
    up to ``reach_cells`` of unknown beyond its ends (a wall running on into a corner
    behind a refrigerator), are ``hidden`` wall.  A run may wobble one cell sideways (a
    wall not quite on the room's axes, rasterised) and skip one-cell gaps.
    """
    rows_wall, rows_hidden = _wall_rows(occupied, free, min_cells, reach_cells)
    cols_wall, cols_hidden = _wall_rows(occupied.T, free.T, min_cells, reach_cells)
    walls = occupied & (rows_wall | cols_wall.T)
    hidden = (rows_hidden | cols_hidden.T) & ~occupied & ~free
    return walls, hidden


def _wall_rows(occupied, free, min_cells, reach_cells):
    """:func:`_wall_lines` along rows only: (line cells, hidden cells) masks."""
    cells = occupied.astype(np.uint8)
    lines = cv2.morphologyEx(
        cv2.dilate(cells, np.ones((3, 1), np.uint8)), cv2.MORPH_CLOSE, np.ones((1, 3), np.uint8)
    ).astype(bool)
    wall = np.zeros(occupied.shape, bool)
    hidden = np.zeros(occupied.shape, bool)
    padded = np.zeros((lines.shape[0], lines.shape[1] + 2), np.int8)
    padded[:, 1:-1] = lines
    edges = np.diff(padded, axis=1)
    width = occupied.shape[1]
    for j in np.flatnonzero(lines.any(axis=1)):
        starts = np.flatnonzero(edges[j] == 1)
        ends = np.flatnonzero(edges[j] == -1)
        blocked = np.concatenate(([0], np.cumsum(free[j])))  # free cells before index i
        chain = [(starts[0], ends[0])]
        for start, end in list(zip(starts[1:], ends[1:])) + [(None, None)]:
            if start is not None and blocked[start] == blocked[chain[-1][1]]:
                chain.append((start, end))  # only unknown/occupied in between: same wall
                continue
            if sum(e - s for s, e in chain) >= min_cells:
                first, last = chain[0][0], chain[-1][1]
                wall[j, first:last] = True
                lo = first
                while lo > 0 and first - lo < reach_cells and not free[j, lo - 1]:
                    lo -= 1
                hi = last
                while hi < width and hi - last < reach_cells and not free[j, hi]:
                    hi += 1
                hidden[j, lo:hi] = True
            if start is not None:
                chain = [(start, end)]
    return wall, hidden


def _run_lengths(mask):
    """For every True cell of a 2-D mask, the length of the horizontal run it belongs to."""
    out = np.zeros(mask.shape, np.int64)
    padded = np.zeros((mask.shape[0], mask.shape[1] + 2), np.int8)
    padded[:, 1:-1] = mask
    edges = np.diff(padded, axis=1)
    for row in range(mask.shape[0]):
        starts = np.flatnonzero(edges[row] == 1)
        ends = np.flatnonzero(edges[row] == -1)
        for start, end in zip(starts, ends):
            out[row, start:end] = end - start
    return out


def _count_components(mask):
    return cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)[0] - 1


def _wall_to_wall(stat, component, near_wall):
    """Whether a component is a thin straight run whose two ends touch walls."""
    x, y, w, h = (
        stat[cv2.CC_STAT_LEFT],
        stat[cv2.CC_STAT_TOP],
        stat[cv2.CC_STAT_WIDTH],
        stat[cv2.CC_STAT_HEIGHT],
    )
    if min(w, h) > 3 or max(w, h) < 4:
        return False
    if w >= h:
        ends = (component[y : y + h, x], component[y : y + h, x + w - 1])
        walls = (near_wall[y : y + h, x], near_wall[y : y + h, x + w - 1])
    else:
        ends = (component[y, x : x + w], component[y + h - 1, x : x + w])
        walls = (near_wall[y, x : x + w], near_wall[y + h - 1, x : x + w])
    return all((end & wall).any() for end, wall in zip(ends, walls))


def _far_spans(blob, walls, half, min_depth):
    """Straight runs of ``blob`` that reach from wall to wall with a shorter parallel face
    of the blob (covering at least half of them, at least ``min_depth`` cells nearer)
    between them and the person (raster cell (half, half)): walls, not the piece's own
    face.  A piece's back face is as long as its front and a thick face is one face, so
    neither is taken for a wall."""

    def row_spans(mask, anchor):
        found = np.zeros_like(mask)
        lengths = _run_lengths(mask)
        grown = cv2.dilate(anchor.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        for j in np.flatnonzero(mask.any(axis=1)):
            if j == half:
                continue
            row = lengths[j]
            i = 0
            while i < row.size:
                if row[i] < 2:
                    i += 1
                    continue
                start, end = i, i + row[i]
                i = end
                if not (grown[j, start] and grown[j, end - 1]):
                    continue
                between = (
                    slice(j + min_depth, half)
                    if j < half
                    else slice(half + 1, max(half + 1, j - min_depth + 1))
                )
                facing = mask[between, start:end].mean(axis=1) if j != half else ()
                if len(facing) and 0.5 <= facing.max() < 1.0 - 1.5 / (end - start):
                    found[j, start:end] = True
        return found

    return row_spans(blob, walls) | row_spans(blob.T, walls.T).T


def _wall_stubs(cells, anchor, max_thickness):
    """Parts of ``cells`` touching ``anchor`` (8-connectivity) and no thicker than
    ``max_thickness`` cells (thinner than any furniture): short walls such as door frames
    and alcove sides.  A piece of furniture against a wall touches it too, but its outline
    has depth, and a neighbouring piece is not a wall."""
    if not anchor.any() or not cells.any():
        return np.zeros_like(cells)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        cells.astype(np.uint8), connectivity=8
    )
    grown = cv2.dilate(anchor.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    touching = [
        label
        for label in np.unique(labels[grown & cells])
        if label > 0
        and min(stats[label, cv2.CC_STAT_WIDTH], stats[label, cv2.CC_STAT_HEIGHT]) <= max_thickness
    ]
    return np.isin(labels, touching)


def _box_corners(box, half, res, theta, x, y):
    """The footprint box (raster cell bounds) as 4 map-frame corners, counter-clockwise."""
    i0, i1, j0, j1 = box
    u0, u1 = (i0 - half - 0.5) * res, (i1 - half - 0.5) * res
    v0, v1 = (j0 - half - 0.5) * res, (j1 - half - 0.5) * res
    return [to_parent((x, y, theta), u, v) for u, v in ((u0, v0), (u1, v0), (u1, v1), (u0, v1))]
