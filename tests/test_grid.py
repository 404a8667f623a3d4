"""The occupancy grid: frames, scan integration, map_server files, nav_msgs data, picture."""

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from PIL import Image

from actimap.host.errors import InputError
from actimap.host.mapping.grid import (FREE_THRESH, OCCUPIED_THRESH, PGM_FREE, PGM_OCCUPIED,
                               PGM_UNKNOWN, OccupancyGrid)


def room_scan(sensor, half_size, n=683, fov=math.radians(240), yaw=0.0):
    """Ray ends (scan order) from ``sensor`` to the walls of a square room centred on 0."""
    angles = yaw - fov / 2 + fov * np.arange(n) / (n - 1)
    dx, dy = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(dx > 0, (half_size - sensor[0]) / dx, (-half_size - sensor[0]) / dx)
        ty = np.where(dy > 0, (half_size - sensor[1]) / dy, (-half_size - sensor[1]) / dy)
    t = np.minimum(np.abs(tx), np.abs(ty))
    return np.stack([sensor[0] + t * dx, sensor[1] + t * dy], axis=1)


def mapped_room(half_size=2.0, scans=8):
    grid = OccupancyGrid(0.05)
    for k in range(scans):
        yaw = k * 2 * math.pi / scans
        ends = room_scan((0.0, 0.0), half_size, yaw=yaw)
        grid.integrate_scan((0.0, 0.0), ends, np.ones(len(ends), bool))
    return grid


@settings(max_examples=50, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50))
def test_world_to_cell_and_back_lands_in_the_same_cell(x, y):
    grid = OccupancyGrid(0.05, origin=(-3.0, 7.5))
    ix, iy = grid.world_to_cell(x, y)
    cx, cy = grid.cell_to_world(ix, iy)
    assert abs(cx - x) <= 0.025 + 1e-9 and abs(cy - y) <= 0.025 + 1e-9
    assert grid.world_to_cell(cx, cy) == (ix, iy)


def test_cell_zero_has_its_lower_left_corner_at_the_origin():
    grid = OccupancyGrid(0.1, origin=(1.0, -2.0))
    assert grid.world_to_cell(1.0001, -1.9999) == (0, 0)
    assert grid.world_to_cell(0.9999, -2.0001) == (-1, -1)
    assert grid.cell_to_world(0, 0) == pytest.approx((1.05, -1.95))


def test_one_scan_marks_walls_occupied_the_room_free_and_behind_unknown():
    grid = OccupancyGrid(0.05)
    ends = room_scan((0.0, 0.0), 2.0)
    grid.integrate_scan((0.0, 0.0), ends, np.ones(len(ends), bool))
    # Every cell changes at most once per scan, whatever number of rays cross it.
    assert set(np.unique(grid.log_odds)) <= {0.0, np.float32(grid.miss_log_odds),
                                             np.float32(grid.hit_log_odds)}
    value = lambda x, y: grid.log_odds[grid.world_to_cell(y=y, x=x)[::-1]]
    assert value(1.0, 0.3) == pytest.approx(grid.miss_log_odds)       # inside, in view
    assert value(2.01, 0.3) == pytest.approx(grid.hit_log_odds)      # the east wall
    assert value(1.97, 0.3) == 0.0        # next to this scan's return: left alone
    assert value(2.3, 0.3) == 0.0                                     # behind the wall
    assert value(-1.5, -0.3) == 0.0                                   # behind the laser


def test_rays_without_a_return_clear_nothing():
    grid = OccupancyGrid(0.05)
    ends = room_scan((0.0, 0.0), 2.0)
    hit = np.ones(len(ends), bool)
    ends[300:380] = (0.0, 0.0)          # a gap: those rays came back with no return
    hit[300:380] = False
    grid.integrate_scan((0.0, 0.0), ends, hit)
    gap_angle = math.radians(-120 + 240 * 340 / 682)
    ix, iy = grid.world_to_cell(1.5 * math.cos(gap_angle), 1.5 * math.sin(gap_angle))
    assert grid.log_odds[iy, ix] == 0.0


def test_the_grid_grows_and_keeps_what_it_knew():
    grid = mapped_room(scans=1)
    probe = (1.0, 0.0)
    ix, iy = grid.world_to_cell(*probe)
    before = grid.log_odds[iy, ix]
    far = np.array([[20.0, -15.0]])
    grid.integrate_scan((19.0, -15.0), far, [True])
    ix, iy = grid.world_to_cell(*probe)
    assert grid.log_odds[iy, ix] == before
    x0, y0, x1, y1 = grid.extent()
    assert x0 <= -2.0 and x1 >= 20.0 and y0 <= -15.0


def test_smeared_walls_export_one_cell_thick():
    # A wall at x = 1.0 seen with 5 cm range noise: hits scatter over ~5 cells.
    rng = np.random.default_rng(3)
    grid = OccupancyGrid(0.05)
    for _ in range(60):
        y = np.linspace(-1.0, 1.0, 200)
        x = 1.0 + rng.normal(0.0, 0.05, y.shape)
        grid.integrate_scan((-1.0, 0.0), np.stack([x, y], axis=1), np.ones(len(y), bool))
    occupied = grid.log_odds > math.log(OCCUPIED_THRESH / (1 - OCCUPIED_THRESH))
    ix, iy = grid.occupied_cells()
    wall_x, _ = grid.cell_to_world(ix, iy)
    assert occupied.sum() > 2.5 * len(ix)            # the raw band is several cells thick
    assert np.all(np.abs(wall_x - 1.0) <= 0.05 + 1e-9)  # the exported wall is not
    rows = np.unique(iy)
    assert len(rows) >= 0.9 * len(np.unique(grid.world_to_cell(1.0, np.linspace(-0.95, 0.95, 40))[1]))


def test_a_wall_seen_for_long_outlasts_rays_along_it_and_still_gives_way_to_a_door():
    # A wall at y = 1.02 (cell row 20) seen squarely by 40 scans; a post at y = 1.62 hit by
    # 6 (a person standing for a moment).
    grid = OccupancyGrid(0.05)
    x = np.linspace(0.5, 2.5, 150)
    wall, post = np.stack([x, np.full_like(x, 1.02)], axis=1), np.array([[1.5, 1.62]])
    for k in range(40):
        grid.integrate_scan((1.5, 0.0), wall, np.ones(len(x), bool))
        if k < 6:
            grid.integrate_scan((1.5, 2.5), post, [True])
    occupied = math.log(OCCUPIED_THRESH / (1 - OCCUPIED_THRESH))
    wall_cells = grid.world_to_cell(np.linspace(0.7, 2.3, 30), np.full(30, 1.02))[::-1]
    post_cell = grid.world_to_cell(1.5, 1.62)[::-1]
    # A dozen scans whose rays run 1 cm above the wall's face, through the free part of its
    # cells, to a return far beyond (a robot standing in line with a thin wall), and that
    # see straight through where the post stood.
    along = np.stack([np.full(5, 4.0), 1.03 + np.linspace(-0.002, 0.002, 5)], axis=1)
    beyond_post = np.stack([1.5 + np.linspace(-0.01, 0.01, 5), np.full(5, 1.3)], axis=1)
    for _ in range(12):
        grid.integrate_scan((-1.0, 1.03), along, np.ones(5, bool))
        grid.integrate_scan((1.5, 2.5), beyond_post, np.ones(5, bool))
    assert np.all(grid.log_odds[wall_cells] > occupied)
    assert grid.log_odds[post_cell] < occupied
    # The wall opens (a door): rays through it for 2 s of scans clear it.
    through = np.stack([2.0 * x - 1.5, np.full_like(x, 2.0)], axis=1)   # twice as far, as wide
    for _ in range(20):
        grid.integrate_scan((1.5, 0.0), through, np.ones(len(x), bool))
    assert np.all(grid.log_odds[wall_cells] < 0.0)


def test_map_server_files_round_trip(tmp_path):
    grid = mapped_room()
    yaml_path = tmp_path / "map.yaml"
    pgm_path = grid.save(yaml_path)
    assert os.path.basename(pgm_path) == "map.pgm"
    text = yaml_path.read_text()
    assert "image: map.pgm\n" in text
    assert "free_thresh: 0.196\n" in text and "occupied_thresh: 0.65\n" in text
    assert "negate: 0\n" in text and "mode: trinary\n" in text
    assert f"origin: [{grid.origin[0]!r}, {grid.origin[1]!r}, 0.0]" in text
    raw = (tmp_path / "map.pgm").read_bytes()
    assert raw.startswith(b"P5")
    pixels = np.asarray(Image.open(tmp_path / "map.pgm"))
    assert set(np.unique(pixels)) == {PGM_OCCUPIED, PGM_UNKNOWN, PGM_FREE}
    loaded = OccupancyGrid.load(yaml_path)
    assert loaded.resolution == grid.resolution and loaded.origin == grid.origin
    assert np.array_equal(loaded.trinary(), grid.trinary())
    assert np.array_equal(loaded.to_msg_data(), grid.to_msg_data())
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_pgm_row_zero_is_the_top_of_the_map(tmp_path):
    grid = OccupancyGrid(0.1, origin=(0.0, 0.0), log_odds=np.full((4, 5), -4.0))
    grid.log_odds[3, 1] = 4.0      # the highest y row: north
    grid.save(tmp_path / "map.yaml")
    pixels = np.asarray(Image.open(tmp_path / "map.pgm"))
    assert pixels.shape == (4, 5)
    assert pixels[0, 1] == PGM_OCCUPIED and (pixels[1:] == PGM_FREE).all()


def test_loading_follows_map_server_thresholds(tmp_path):
    # Pixel -> occupancy p = (255 - v) / 255; p > occupied_thresh occupied, p < free free.
    values = np.array([[0, 100, 160, 205, 254]], np.uint8)
    Image.fromarray(values).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.1\norigin: [-1.0, 2.0, 0.0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    grid = OccupancyGrid.load(tmp_path / "m.yaml")
    assert grid.to_msg_data().tolist() == [100, -1, -1, -1, 0]
    p = (255 - values[0]) / 255.0
    assert p[3] > FREE_THRESH        # 205 is unknown with 0.196 (it would be free with 0.25)
    assert grid.origin == (-1.0, 2.0)


def test_negated_maps_load_the_other_way_round(tmp_path):
    Image.fromarray(np.array([[0, 255]], np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                     "negate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    assert OccupancyGrid.load(tmp_path / "m.yaml").to_msg_data().tolist() == [0, 100]


def test_nav_msgs_data_is_row_major_from_cell_zero_x_fastest():
    grid = OccupancyGrid(0.1, log_odds=np.zeros((3, 4)))
    grid.log_odds[1, 3] = 4.0       # cell (ix=3, iy=1)
    grid.log_odds[0, 0] = -4.0
    data = grid.to_msg_data()
    assert data.dtype == np.int8 and data.shape == (12,)
    assert data[1 * 4 + 3] == 100 and data[0] == 0
    assert (np.delete(data, [0, 7]) == -1).all()


@pytest.mark.parametrize("yaml_text, complaint", [
    (None, "no such map file"),
    ("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", "not found"),
    ("resolution: 0.05\norigin: [0, 0, 0]\n", "missing 'image'"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n", "rotated"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: raw\n", "unsupported mode"),
    ("image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n", "must be numbers"),
    ("image: [unclosed\n", "not a readable map YAML"),
])
def test_bad_map_files_name_the_file(tmp_path, yaml_text, complaint):
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "m.pgm")
    path = tmp_path / "map.yaml"
    if yaml_text is not None:
        path.write_text(yaml_text)
    with pytest.raises(InputError) as caught:
        OccupancyGrid.load(path)
    assert str(path) in str(caught.value) or "m.pgm" in str(caught.value)
    assert complaint in str(caught.value)


def test_picture_is_north_up_with_the_path_drawn(tmp_path):
    grid = OccupancyGrid(0.1, origin=(0.0, 0.0), log_odds=np.full((20, 30), -4.0))
    grid.log_odds[19, :] = 4.0          # northern wall
    picture = grid.to_image(trajectory=[(0.5, 0.5), (2.5, 1.5)], scale=2)
    assert picture.size == (60, 40)
    rgb = np.asarray(picture)
    assert (rgb[0:2, 10] == 0).all()                  # the wall is along the top
    assert tuple(rgb[39 - 10, 10]) == (20, 170, 40)   # green start at (0.5, 0.5)
    assert tuple(rgb[40 - 30, 50]) == (220, 30, 30)   # red end at (2.5, 1.5)
    grid.save_png(tmp_path / "map.png", [(0.5, 0.5)])
    assert Image.open(tmp_path / "map.png").format == "PNG"
