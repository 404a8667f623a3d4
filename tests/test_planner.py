"""Paths on the SLAM grid for the follower (through doors, off the jambs, out of corners)
and the wall query its leg finder and the wearer's dead reckoning use."""

import math

import numpy as np
import pytest

from actimap.host.control.planner import plan_path, view_point
from actimap.host.mapping.grid import OccupancyGrid
from actimap.host.mapping.walls import near_wall


def _room_with_door(door=(2.0, 3.1), size=(6.0, 4.0), wall_y=2.0, resolution=0.05):
    """Free floor, a wall across at ``wall_y`` with a door between x = door[0]..door[1]."""
    h, w = int(size[1] / resolution), int(size[0] / resolution)
    log_odds = np.full((h, w), -4.0)
    row = int(wall_y / resolution)
    xs = (np.arange(w) + 0.5) * resolution
    log_odds[row, (xs < door[0]) | (xs > door[1])] = 4.0
    return OccupancyGrid(resolution=resolution, origin=(0.0, 0.0), log_odds=log_odds)


def _clearance(path, grid):
    """Smallest distance (m) from the path's waypoints to a wall cell."""
    ix, iy = grid.occupied_cells()
    wx, wy = grid.cell_to_world(ix, iy)
    pts = np.array(path)
    d = np.hypot(pts[:, :1] - wx[None], pts[:, 1:] - wy[None])
    return float(d.min())


def test_the_path_goes_through_the_middle_of_the_door():
    grid = _room_with_door()
    path = plan_path(grid, (1.0, 1.0), (1.0, 3.0))
    assert path is not None
    crossing = [x for x, y in path if abs(y - 2.0) < 0.1]
    assert crossing and all(2.35 <= x <= 2.75 for x in crossing)   # door 2.0-3.1, middle 2.55
    assert _clearance(path, grid) >= 0.4


def test_a_robot_grazing_a_jamb_can_still_leave():
    """Start 0.12 m from the jamb (inside the grown wall): a path out, not None."""
    grid = _room_with_door()
    path = plan_path(grid, (3.22, 1.9), (4.0, 3.0))
    assert path is not None and len(path) > 3
    assert math.hypot(path[-1][0] - 4.0, path[-1][1] - 3.0) < 0.15


def test_no_way_through_a_closed_wall():
    grid = _room_with_door(door=(10.0, 10.0))
    assert plan_path(grid, (1.0, 1.0), (1.0, 3.0), max_cells=20000) is None


def test_near_wall_sees_the_mapped_jamb_not_the_open_door():
    grid = _room_with_door()
    assert near_wall(grid, 1.98, 2.02)          # the jamb's end
    assert not near_wall(grid, 2.55, 2.0)       # the middle of the door
    assert not near_wall(grid, 50.0, 50.0)      # off the map


def test_a_goal_in_the_wall_is_reached_from_its_own_side():
    """The dead-reckoned person stands just beyond the wall (the goal falls in the grown
    wall): the path goes round through the door to the far side, not up to the near side
    of the wall where the robot would stare at it."""
    grid = _room_with_door()
    path = plan_path(grid, (1.0, 1.5), (1.0, 2.12))
    assert path is not None
    assert path[-1][1] > 2.0                      # ends beyond the wall
    assert max(x for x, _ in path) > 2.2          # by way of the door


def test_a_goal_beyond_a_closed_wall_gives_the_nearest_place_the_robot_can_reach():
    """A second, closed wall at y = 3: the goal lies just beyond it.  The nearest open cell
    is on the far side, which no path reaches; the robot is sent to the nearest cell it
    can reach instead (between the walls, through the door) rather than given no path."""
    grid = _room_with_door()
    row = int(3.0 / grid.resolution)
    grid.log_odds[row, :] = 4.0
    path = plan_path(grid, (1.0, 1.0), (1.0, 3.2))
    assert path is not None
    assert 2.2 < path[-1][1] < 3.0


def test_a_goal_just_beyond_a_wall_is_reached_on_its_own_side():
    """The person dead-reckoned 0.12 m beyond the wall, by a sink-like piece whose face
    the map holds: the grown wall and piece leave the floor behind the wall the nearest
    to the goal; the end of the path is on the goal's side, through the door."""
    grid = _room_with_door()
    res = grid.resolution
    xs = (np.arange(grid.log_odds.shape[1]) + 0.5) * res
    grid.log_odds[int(2.35 / res), (xs > 0.6) & (xs < 1.4)] = 4.0     # the piece's face
    path = plan_path(grid, (1.0, 1.0), (1.0, 2.12))
    assert path is not None and path[-1][1] > 2.0
    assert max(x for x, _ in path) > 2.0                       # round by the door


def test_a_goal_beyond_an_outer_wall_is_reached_round_its_end():
    """Beyond the outer wall (y = 3) lies unmapped floor, open round the wall's end: a
    goal out there is sought out there."""
    grid = _room_with_door()
    row = int(3.0 / grid.resolution)
    xs = (np.arange(grid.width) + 0.5) * grid.resolution
    grid.log_odds[row, xs < 5.0] = 4.0
    grid.log_odds[row + 1:, :] = 0.0            # never seen: unknown
    path = plan_path(grid, (1.0, 1.0), (1.0, 3.15))
    assert path is not None
    assert path[-1][1] > 3.0 and max(px for px, _ in path) > 5.0


def _sight_clear(grid, a, b, skip_m=0.4):
    d = math.hypot(b[0] - a[0], b[1] - a[1])
    for f in np.linspace(0.0, max(1.0 - skip_m / d, 0.0), 60):
        x, y = a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
        if grid.classes()[int(y / grid.resolution), int(x / grid.resolution)] == 100:
            return False
    return True


def test_a_viewpoint_sees_a_person_behind_the_wall_through_the_door():
    """The person stands beyond the wall, left of the door; the robot below it.  The spot
    offered is reachable (through the door), in range and in sight; a second ask, with the
    first spot tried, gives another."""
    grid = _room_with_door()
    person = (1.0, 3.0)
    spot = view_point(grid, (1.0, 1.0), person)
    assert spot is not None and spot[1] > 2.0
    assert 0.7 <= math.hypot(spot[0] - person[0], spot[1] - person[1]) <= 2.0
    assert _sight_clear(grid, spot, person)
    other = view_point(grid, (1.0, 1.0), person, tried=(spot,))
    assert other is not None and math.hypot(other[0] - spot[0], other[1] - spot[1]) >= 0.6
    assert _sight_clear(grid, other, person)


def test_a_person_just_beyond_a_wall_is_looked_at_from_their_side_of_it():
    """Dead reckoning puts the person 0.15 m beyond the wall (they walked in through the
    door and west along it): within the sight line's unchecked end, so a spot on the
    robot's side looks through the wall.  The floor they walked over on their way says
    which side they are on."""
    grid = _room_with_door()
    person, approach = (1.0, 2.15), (1.4, 2.15)
    blind = view_point(grid, (1.0, 1.0), person)
    assert blind is not None and blind[1] < 2.0
    spot = view_point(grid, (1.0, 1.0), person, approach_xy=approach)
    assert spot is not None and spot[1] > 2.0
    assert _sight_clear(grid, spot, approach, skip_m=0.0)


def test_no_viewpoint_through_a_closed_wall():
    grid = _room_with_door(door=(7.0, 7.0))
    assert view_point(grid, (1.0, 1.0), (1.0, 3.0)) is None


def test_a_place_is_in_mapped_space_only_where_the_map_holds_the_room_round_it():
    """The scorer's check (issue 13: the bed placed in a room never mapped).  A place on
    an unknown bed top inside a mapped room counts; one in a room never seen does not."""
    from actimap.tools.scoring import in_mapped_space

    grid = _room_with_door()
    cells = int(1.0 / grid.resolution)
    grid.log_odds[cells:2 * cells, cells:2 * cells] = 0.0     # a 1 m bed top, never seen
    assert in_mapped_space(grid, 1.5, 1.5)
    grid.log_odds[:, int(4.0 / grid.resolution):] = 0.0      # x > 4 m never seen
    assert in_mapped_space(grid, 3.5, 1.0)
    assert not in_mapped_space(grid, 5.2, 1.0)
    assert not in_mapped_space(grid, 30.0, 30.0)            # off the grid
