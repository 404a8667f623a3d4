"""The metric map: a log-odds occupancy grid, ROS map_server files, and a picture of it.

Layout (REP-103, map frame): ``log_odds[iy, ix]`` is the cell whose lower-left corner is at
``origin + (ix, iy) * resolution``; row ``iy = 0`` is the *lowest* y, so the array is the map
seen from below.  That is the nav_msgs/OccupancyGrid order (row-major from cell (0, 0), x
fastest), and the PGM of map_server is the same array flipped upside down (PGM row 0 is the
top of the picture).

A cell holds the log-odds ``l = log(p / (1 - p))`` of being occupied; 0 means never observed.
Scans are integrated with a fixed inverse sensor model (``hit_log_odds`` at a return,
``miss_log_odds`` on the free space before it), clamped so the map can still change its mind
about a door that opens.  The clamp is lopsided: 6 hits turn a certainly free cell occupied
(a door closes, a person steps in), but a wall cell that many scans have hit takes 14 misses
to drop below occupied, not 9.  A cell a wall runs through is partly free, and rays that
graze the wall or pass along it through that free part erase, within a dozen scans, a wall
seen squarely before: with a symmetric clamp of 4, a metre of the bedroom wall on the
emulated apartment drive, even in a map made from the true poses.

Integration is vectorised: the free space of a scan is the star-shaped polygon from the
sensor through the ray ends, filled once by OpenCV, so every cell is updated at most once
per scan however many rays cross it.
"""

import copy
import io
import math
import os
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike
from PIL import Image, ImageDraw

from actimap.host.atomic import write_bytes, write_text
from actimap.host.errors import InputError

#: map_server thresholds (conventions.md): 0.196, not 0.25, so unknown (205) reloads unknown.
FREE_THRESH = 0.196
OCCUPIED_THRESH = 0.65
#: map_saver's trinary pixel values.
PGM_OCCUPIED = 0
PGM_UNKNOWN = 205
PGM_FREE = 254

#: nav_msgs/OccupancyGrid cell values.
MSG_UNKNOWN = -1
#: Returns within this many cells of a cell say where its wall is (see wall_mask).
WALL_SPREAD = 2
#: ... and a cell is wall when that mean lies within this many cells of its centre.
WALL_REACH = 0.5

#: The most cells a grid may grow to (docs/limits.md): 24 bytes a cell, so 240 MB — a
#: 158 m square at 5 cm.  An odometry jump of 10^9 counts, or a 0.1 mm cell, would
#: otherwise ask for hundreds of GiB.
MAX_CELLS = 10_000_000

_SUBPIXEL_BITS = 3  # cv2.fillPoly fixed-point vertices: 1/8 cell
_NEIGHBOURS = np.ones((3, 3), np.uint8)


def probability(log_odds: ArrayLike) -> np.ndarray:
    """Occupancy probability of log-odds values (array or scalar)."""
    return 1.0 / (1.0 + np.exp(-np.asarray(log_odds, dtype=np.float64)))


class MapTooLarge(InputError):
    """A scan would grow the grid past :data:`MAX_CELLS`, or lies at no finite place."""


def _logit(p):
    return math.log(p / (1.0 - p))


class OccupancyGrid:
    """A growable log-odds occupancy grid in the ``map`` frame.

    ``resolution`` is metres per cell; ``origin`` the (x, y) in metres of the lower-left
    corner of cell (0, 0) — the map_server ``origin``.  The grid grows (in whole chunks of
    ``growth_m``) whenever a scan reaches past its edge, so a SLAM run needs no size guess.
    """

    def __init__(
        self,
        resolution: float = 0.05,
        origin: tuple[float, float] = (0.0, 0.0),
        log_odds: ArrayLike | None = None,
        *,
        hit_log_odds: float = 0.85,
        miss_log_odds: float = -0.4,
        clamp_log_odds: tuple[float, float] = (-4.0, 6.0),
        growth_m: float = 8.0,
    ) -> None:
        if resolution <= 0:
            raise ValueError("resolution must be positive (metres per cell)")
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.log_odds = (
            np.zeros((0, 0), np.float32)
            if log_odds is None
            else np.ascontiguousarray(log_odds, dtype=np.float32)
        )
        # Where in each cell the returns fell: running sums of hit x, y (world metres) and
        # their count.  A wall's position is then known to a fraction of a cell, which is
        # what lets scan matching beat the cell size.
        self.hit_sum = np.zeros(self.log_odds.shape + (2,), np.float64)
        self.hit_count = np.zeros(self.log_odds.shape, np.float32)
        self.hit_log_odds = float(hit_log_odds)
        self.miss_log_odds = float(miss_log_odds)
        self.clamp_log_odds = (float(clamp_log_odds[0]), float(clamp_log_odds[1]))
        self._growth_cells = max(1, int(round(growth_m / self.resolution)))
        self._delta_lut = np.array([0.0, self.miss_log_odds, self.hit_log_odds], np.float32)

    def copy(self) -> "OccupancyGrid":
        """An independent copy (the agent writes its files from one, off the SLAM thread)."""
        twin = copy.copy(self)
        twin.log_odds = self.log_odds.copy()
        twin.hit_sum = self.hit_sum.copy()
        twin.hit_count = self.hit_count.copy()
        return twin

    # -- geometry -------------------------------------------------------------------------

    @property
    def height(self) -> int:
        return self.log_odds.shape[0]

    @property
    def width(self) -> int:
        return self.log_odds.shape[1]

    def world_to_cell(self, x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices (ix, iy) containing world points (metres); may lie outside the grid."""
        ix = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(np.int64)
        return ix, iy

    def cell_to_world(self, ix: ArrayLike, iy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates (metres) of the centres of cells (ix, iy)."""
        x = self.origin[0] + (np.asarray(ix) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(iy) + 0.5) * self.resolution
        return x, y

    def inside(self, ix: ArrayLike, iy: ArrayLike) -> np.ndarray:
        """Boolean mask: which cells lie inside the grid."""
        ix = np.asarray(ix)
        iy = np.asarray(iy)
        return (ix >= 0) & (iy >= 0) & (ix < self.width) & (iy < self.height)

    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the grid in metres."""
        x0, y0 = self.origin
        return (x0, y0, x0 + self.width * self.resolution, y0 + self.height * self.resolution)

    def grow_to_include(self, x_min: float, y_min: float, x_max: float, y_max: float) -> None:
        """Enlarge the grid (by whole chunks) so the box is inside it; cells keep their values.

        Raises :class:`MapTooLarge`, the grid unchanged, if that would take more than
        :data:`MAX_CELLS` cells or the box is not finite.
        """
        res = self.resolution
        if not all(math.isfinite(v) for v in (x_min, y_min, x_max, y_max)):
            raise MapTooLarge(
                "a scan lies at no finite position (the robot's pose is NaN or infinite)"
            )
        box = (x_min, y_min, x_max, y_max)
        if self.log_odds.size:
            grid = self.extent()
            box = (
                min(box[0], grid[0]),
                min(box[1], grid[1]),
                max(box[2], grid[2]),
                max(box[3], grid[3]),
            )
        width_m, height_m = box[2] - box[0], box[3] - box[1]
        cells = (width_m / res + 1) * (height_m / res + 1)
        if cells > MAX_CELLS:
            raise MapTooLarge(
                f"the map would grow to {width_m:.4g} x {height_m:.4g} m, over "
                f"{cells:.3g} cells at {res:g} m a cell, more than the "
                f"{MAX_CELLS} a map may have (docs/limits.md)"
            )
        if self.log_odds.size == 0:
            chunk = self._growth_cells
            ix0 = math.floor(x_min / res) - chunk // 4
            iy0 = math.floor(y_min / res) - chunk // 4
            width = math.ceil(x_max / res) - ix0 + chunk // 4
            height = math.ceil(y_max / res) - iy0 + chunk // 4
            self.origin = (_tidy(ix0 * res), _tidy(iy0 * res))
            self.log_odds = np.zeros((height, width), np.float32)
            self.hit_sum = np.zeros((height, width, 2), np.float64)
            self.hit_count = np.zeros((height, width), np.float32)
            return
        (ix_lo, ix_hi), (iy_lo, iy_hi) = self.world_to_cell(
            np.array([x_min, x_max]), np.array([y_min, y_max])
        )
        pad_left = self._chunks(-ix_lo)
        pad_bottom = self._chunks(-iy_lo)
        pad_right = self._chunks(ix_hi - self.width + 1)
        pad_top = self._chunks(iy_hi - self.height + 1)
        if pad_left or pad_bottom or pad_right or pad_top:
            pads = ((pad_bottom, pad_top), (pad_left, pad_right))
            self.log_odds = np.pad(self.log_odds, pads)
            self.hit_sum = np.pad(self.hit_sum, pads + ((0, 0),))
            self.hit_count = np.pad(self.hit_count, pads)
            self.origin = (
                _tidy(self.origin[0] - pad_left * res),
                _tidy(self.origin[1] - pad_bottom * res),
            )

    def _chunks(self, missing_cells):
        if missing_cells <= 0:
            return 0
        return -(-int(missing_cells) // self._growth_cells) * self._growth_cells

    # -- sensor update --------------------------------------------------------------------

    def integrate_scan(
        self, sensor_xy: tuple[float, float], ends_xy: np.ndarray, hit: np.ndarray
    ) -> None:
        """Fold one scan into the map.

        ``sensor_xy``: the laser's position (metres, map frame).  ``ends_xy`` (N, 2): where
        each ray ends, **in scan (angular) order** — the free region is the star-shaped
        polygon from the sensor through these ends, so a ray that should clear nothing (no
        return, invalid) is given its end at the sensor.  ``hit`` (N,) bool: the end is an
        obstacle.  Free space stops half a cell short of each end so walls stay one cell
        thick when rays graze them.
        """
        sensor = np.asarray(sensor_xy, dtype=np.float64)
        ends = np.asarray(ends_xy, dtype=np.float64).reshape(-1, 2)
        hit = np.asarray(hit, dtype=bool)
        if ends.shape[0] == 0:
            return
        res = self.resolution
        lo = np.minimum(ends.min(axis=0), sensor)
        hi = np.maximum(ends.max(axis=0), sensor)
        self.grow_to_include(lo[0] - res, lo[1] - res, hi[0] + res, hi[1] + res)

        # Window of cells touched by this scan, one cell of margin.
        (wx0, wx1), (wy0, wy1) = self.world_to_cell(
            np.array([lo[0], hi[0]]), np.array([lo[1], hi[1]])
        )
        wx0, wy0 = max(int(wx0) - 1, 0), max(int(wy0) - 1, 0)
        wx1, wy1 = min(int(wx1) + 2, self.width), min(int(wy1) + 2, self.height)
        label = np.zeros((wy1 - wy0, wx1 - wx0), np.uint8)

        rays = ends - sensor
        length = np.hypot(rays[:, 0], rays[:, 1])
        keep = np.clip(1.0 - 0.5 * res / np.maximum(length, 1e-9), 0.0, 1.0)
        free_ends = sensor + rays * keep[:, None]
        polygon = np.vstack([sensor[None, :], free_ends])
        # Pixel coordinates: cell (ix, iy) has its centre at integer (ix - wx0, iy - wy0).
        px = (polygon[:, 0] - self.origin[0]) / res - 0.5 - wx0
        py = (polygon[:, 1] - self.origin[1]) / res - 0.5 - wy0
        scale = 1 << _SUBPIXEL_BITS
        vertices = np.round(np.stack([px, py], axis=1) * scale).astype(np.int32)
        cv2.fillPoly(label, [vertices], 1, lineType=cv2.LINE_8, shift=_SUBPIXEL_BITS)

        if hit.any():
            hit_xy = ends[hit]
            hx, hy = self.world_to_cell(hit_xy[:, 0], hit_xy[:, 1])
            # Per window cell: how many returns, and the sums of their x and y.
            shape = label.shape
            local = (hy - wy0) * shape[1] + (hx - wx0)
            cells = shape[0] * shape[1]
            count = np.bincount(local, minlength=cells).reshape(shape)
            hits = (count > 0).astype(np.uint8)
            # Rays grazing a wall would clear the wall's own cells next to where they
            # end: no free-space update within one cell of this scan's returns.
            label[cv2.dilate(hits, _NEIGHBOURS) > 0] = 0
            label[hits > 0] = 2
            self.hit_count[wy0:wy1, wx0:wx1] += count
            sums = self.hit_sum[wy0:wy1, wx0:wx1]
            sums[..., 0] += np.bincount(local, hit_xy[:, 0], cells).reshape(shape)
            sums[..., 1] += np.bincount(local, hit_xy[:, 1], cells).reshape(shape)

        window = self.log_odds[wy0:wy1, wx0:wx1]
        window += self._delta_lut[label]
        np.clip(window, self.clamp_log_odds[0], self.clamp_log_odds[1], out=window)

    # -- views ----------------------------------------------------------------------------

    def probability(self) -> np.ndarray:
        """Occupancy probability of every cell (0.5 where never observed)."""
        return probability(self.log_odds)

    def trinary(self) -> np.ndarray:
        """map_saver pixel value of every cell, grid layout (row 0 = lowest y), uint8."""
        classes = self.classes()
        out = np.full(classes.shape, PGM_UNKNOWN, np.uint8)
        out[classes == 0] = PGM_FREE
        out[classes == 100] = PGM_OCCUPIED
        return out

    def to_msg_data(self) -> np.ndarray:
        """nav_msgs/OccupancyGrid ``data``: int8, row-major from cell (0, 0), x fastest.

        The trinary classes (0 free, 100 occupied, −1 unknown), the values map_server
        gives the same map loaded from its PGM.
        """
        return self.classes().ravel()

    def wall_points(
        self, x0: int, y0: int, x1: int, y1: int, spread: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Where the walls lie in the window of cells [x0, x1) × [y0, y1): world (x, y) arrays.

        Each cell's point is the mean of the returns that fell within ``spread`` cells of it —
        for a wall smeared over a few cells by range noise, that is the wall's middle, not
        the cell's own sliver of the scatter.  A cell with no returns near it (a map loaded
        from a file) gets its centre.
        """
        size = (2 * spread + 1, 2 * spread + 1)
        count: np.ndarray = self.hit_count[y0:y1, x0:x1].astype(np.float64)
        sums: np.ndarray = self.hit_sum[y0:y1, x0:x1]
        if spread:
            count = cv2.boxFilter(count, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
            sums = cv2.boxFilter(sums, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
        centre_x, centre_y = self.cell_to_world(
            np.arange(x0, x1)[None, :], np.arange(y0, y1)[:, None]
        )
        seen = count > 0
        safe = np.where(seen, count, 1.0)
        x = np.where(seen, sums[..., 0] / safe, centre_x)
        y = np.where(seen, sums[..., 1] / safe, centre_y)
        return x, y

    def wall_mask(self) -> np.ndarray:
        """Cells that are walls: occupied, and holding the middle of the returns around them.

        Range noise (1 % of range on a URG-04LX) smears a wall seen from afar over several
        cells, all of which collect hits and no misses (nothing sees behind a wall).  Only
        the cells that contain the mean of the returns within ``WALL_SPREAD`` cells are the
        wall; the fringe is left out, so walls come out one cell thick where they are.
        """
        occupied = self.log_odds > _logit(OCCUPIED_THRESH)
        if not occupied.any():
            return occupied
        x, y = self.wall_points(0, 0, self.width, self.height, spread=WALL_SPREAD)
        centre_x, centre_y = self.cell_to_world(
            np.arange(self.width)[None, :], np.arange(self.height)[:, None]
        )
        reach = WALL_REACH * self.resolution
        walls = (
            occupied & (np.abs(x - centre_x) <= reach) & (np.abs(y - centre_y) <= reach)
        ).astype(np.uint8)
        # Close one-cell gaps, where the middle of the returns fell just between two cells,
        # with occupied cells only.
        closed = cv2.morphologyEx(walls, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        return occupied & (closed > 0)

    def classes(self) -> np.ndarray:
        """Per cell: 0 free, 100 occupied (a wall), −1 unknown — the trinary map."""
        out = np.full(self.log_odds.shape, MSG_UNKNOWN, np.int8)
        out[self.log_odds < _logit(FREE_THRESH)] = 0
        out[self.wall_mask()] = 100
        return out

    def occupied_cells(self) -> tuple[np.ndarray, np.ndarray]:
        """(ix, iy) of every wall cell (what map_server will read as occupied)."""
        iy, ix = np.nonzero(self.wall_mask())
        return ix, iy

    # -- map_server files -----------------------------------------------------------------

    def save(self, yaml_path: str | os.PathLike, image_name: str | None = None) -> str:
        """Write ``map.yaml`` and its PGM (map_server format), both atomically.

        ``image_name`` defaults to the YAML's name with ``.pgm``; it is written beside the
        YAML and referred to relatively, as map_server expects.
        """
        yaml_path = os.fspath(yaml_path)
        if image_name is None:
            image_name = os.path.splitext(os.path.basename(yaml_path))[0] + ".pgm"
        pgm_path = os.path.join(os.path.dirname(yaml_path), image_name)
        picture = Image.fromarray(np.flipud(self.trinary()))
        buffer = io.BytesIO()
        picture.save(buffer, format="PPM")  # Pillow writes mode L as binary PGM (P5)
        write_bytes(pgm_path, buffer.getvalue())
        write_text(yaml_path, self.yaml_text(image_name))
        return pgm_path

    def yaml_text(self, image_name: str) -> str:
        """The map_server YAML describing this grid with image ``image_name``."""
        return (
            f"image: {image_name}\n"
            f"resolution: {self.resolution!r}\n"
            f"origin: [{self.origin[0]!r}, {self.origin[1]!r}, 0.0]\n"
            f"negate: 0\n"
            f"occupied_thresh: {OCCUPIED_THRESH}\n"
            f"free_thresh: {FREE_THRESH}\n"
            f"mode: trinary\n"
        )

    @classmethod
    def load(cls, yaml_path: str | os.PathLike, **model: Any) -> "OccupancyGrid":
        """Read a map_server map (YAML + image); occupied/free cells get the clamp log-odds.

        Supports ``mode`` trinary and scale, ``negate`` 0 or 1, origin yaw 0.  Anything else
        is an :class:`InputError` naming the file and the key.
        """
        import yaml  # only map loading needs it

        yaml_path = os.fspath(yaml_path)
        try:
            with open(yaml_path, encoding="utf-8") as handle:
                meta = yaml.safe_load(handle)
        except FileNotFoundError:
            raise InputError(f"{yaml_path}: no such map file") from None
        except (OSError, yaml.YAMLError, UnicodeDecodeError) as err:
            raise InputError(f"{yaml_path}: not a readable map YAML ({_first_line(err)})") from None
        if not isinstance(meta, dict):
            raise InputError(f"{yaml_path}: expected 'key: value' lines of a map_server map")
        for key in ("image", "resolution", "origin"):
            if key not in meta:
                raise InputError(f"{yaml_path}: missing '{key}'")
        try:
            resolution = float(meta["resolution"])
            origin = [float(v) for v in meta["origin"]]
            negate = int(meta.get("negate", 0))
            occupied_thresh = float(meta.get("occupied_thresh", OCCUPIED_THRESH))
            free_thresh = float(meta.get("free_thresh", FREE_THRESH))
        except (TypeError, ValueError):
            raise InputError(
                f"{yaml_path}: resolution, origin, negate and thresholds must be numbers"
            ) from None
        mode = meta.get("mode", "trinary")
        if len(origin) != 3 or origin[2] != 0.0:
            raise InputError(
                f"{yaml_path}: origin must be [x, y, 0]; rotated maps are not supported"
            )
        if mode not in ("trinary", "scale") or negate not in (0, 1) or resolution <= 0:
            raise InputError(
                f"{yaml_path}: unsupported mode '{mode}', negate {negate} or "
                f"resolution {resolution} (trinary/scale, 0/1, > 0)"
            )
        image_path = os.path.join(os.path.dirname(yaml_path), str(meta["image"]))
        try:
            with Image.open(image_path) as picture:
                pixels = np.asarray(picture.convert("L"), dtype=np.float64)
        except FileNotFoundError:
            raise InputError(
                f"{yaml_path}: image '{meta['image']}' not found at {image_path}"
            ) from None
        except OSError as err:
            raise InputError(
                f"{image_path}: not a readable map image ({_first_line(err)})"
            ) from None

        occupancy = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
        grid = cls(resolution, (origin[0], origin[1]), **model)
        lo, hi = grid.clamp_log_odds
        log_odds = np.zeros(occupancy.shape, np.float32)
        occupied = occupancy > occupied_thresh
        free = occupancy < free_thresh
        if mode == "trinary":
            log_odds[occupied] = hi
            log_odds[free] = lo
        else:
            known = occupied | free
            p = np.clip(occupancy[known], 1e-6, 1 - 1e-6)
            log_odds[known] = np.clip(np.log(p / (1 - p)), lo, hi)
        grid.log_odds = np.ascontiguousarray(np.flipud(log_odds))
        grid.hit_sum = np.zeros(log_odds.shape + (2,), np.float64)
        grid.hit_count = np.zeros(log_odds.shape, np.float32)
        return grid

    # -- picture --------------------------------------------------------------------------

    def to_image(
        self, trajectory: Sequence[tuple[float, float]] | None = None, scale: int | None = None
    ) -> Image.Image:
        """An RGB picture of the map (north up), optionally with a trajectory drawn on it.

        Walls black, unknown grey, free space from grey (barely seen) to white (certain).
        ``trajectory``: iterable of (x, y) in metres, drawn in blue with a green start and a
        red end.  ``scale``: pixels per cell (default: enough for a ~1000 pixel picture).
        """
        if scale is None:
            scale = max(1, min(4, round(1200 / max(1, self.width, self.height))))
        # Free space shaded by how sure the map is; walls black; unknown, and the fringe
        # of noisy returns around walls (see wall_mask), map_server's unknown grey.
        free_shade = np.clip(self.probability() * 2.0, 0.0, 1.0)
        grey = np.rint(255.0 - (255.0 - PGM_UNKNOWN) * free_shade).astype(np.uint8)
        grey[self.log_odds >= 0.0] = PGM_UNKNOWN
        grey[self.wall_mask()] = PGM_OCCUPIED
        rgb = np.repeat(np.flipud(grey)[:, :, None], 3, axis=2)
        picture = Image.fromarray(rgb)
        if scale != 1:
            picture = picture.resize(
                (self.width * scale, self.height * scale), Image.Resampling.NEAREST
            )
        if trajectory is not None:
            points = np.asarray(list(trajectory), dtype=np.float64).reshape(-1, 2)
            if len(points):
                u = (points[:, 0] - self.origin[0]) / self.resolution * scale
                v = (self.height - (points[:, 1] - self.origin[1]) / self.resolution) * scale
                draw = ImageDraw.Draw(picture)
                path = list(zip(u.tolist(), v.tolist()))
                if len(path) > 1:
                    draw.line(path, fill=(40, 90, 230), width=max(1, scale))
                marker = 2 + scale
                for (pu, pv), colour in ((path[0], (20, 170, 40)), (path[-1], (220, 30, 30))):
                    draw.ellipse((pu - marker, pv - marker, pu + marker, pv + marker), fill=colour)
        return picture

    def save_png(
        self,
        path: str | os.PathLike,
        trajectory: Sequence[tuple[float, float]] | None = None,
        scale: int | None = None,
    ) -> None:
        """Write :meth:`to_image` as a PNG, atomically."""
        buffer = io.BytesIO()
        self.to_image(trajectory, scale).save(buffer, format="PNG", compress_level=1)
        write_bytes(path, buffer.getvalue())


def _tidy(metres):
    """Round away float noise (−2.3000000000000003) so map.yaml origins read cleanly."""
    return round(metres, 9)


def _first_line(err):
    return str(err).splitlines()[0] if str(err) else type(err).__name__
