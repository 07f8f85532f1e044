"""The occupancy grid of the camera's readings (control/obstacle_grid.py)."""
import math

import pytest

from groundstation.control.avoidance import DANGER
from groundstation.control.flight import FlightConfig, FlightController
from groundstation.control.obstacle_grid import GridConfig, ObstacleGrid, bounds, marked
from groundstation.maps import parse_map
from groundstation.planner import plan
from groundstation.types import Pose, WindowDistances


def _hall(width=4.0):
    return parse_map({"name": "hall", "cruise_height": 1.0, "ceiling": 2.5,
                      "places": [{"id": "a", "xy": [0.0, 0.0]}, {"id": "b", "xy": [8.0, 0.0]}],
                      "corridors": [{"between": ["a", "b"], "width": width}]})


BAND = GridConfig().band_m  # a hit is marked this much either side: held up to it nearer


def _near(held, true):
    """``held`` no further than the truth, and nearer by no more than the hit's band."""
    return true - BAND - 0.04 <= held <= true + 0.03


def _fly(grid, readings, x0=0.0, speed=0.4, dt=0.05, y=0.0, yaw=0.0):
    """Fly along +x, one frame a tick, ``readings(x)`` → (left, centre, right); returns the
    grid's (left, centre, right) after each frame."""
    out = []
    for k in range(len(readings)):
        x, t = x0 + speed * dt * k, dt * k
        p = Pose(t, x, y, 1.0, yaw, speed, 0.0, 0)
        grid.see(WindowDistances(t, *readings[k](x), "test"), p)
        out.append(grid.ranges(p))
    return out


def test_the_sectors_take_the_largest_of_their_windows_and_a_nearer_centre_goes_to_a_side():
    assert bounds((2.0, 1.0, 1.0)) == [2.0, 2.0, 1.0, 1.0]  # ahead-right, as the windows agree
    assert bounds((1.0, 1.0, 1.0)) == [1.0, 1.0, 1.0, 1.0]  # a face across the picture
    # The centre read nearer than both sides (they disagree): believed, on the nearer side.
    assert bounds((1.6, 0.8, 2.0)) == [1.6, 0.8, 2.0, 2.0]
    assert bounds((2.0, 0.8, 1.6)) == [2.0, 2.0, 0.8, 1.6]


def test_the_fewest_sectors_that_explain_the_readings_are_marked():
    assert marked((2.0, 0.8, 0.8)) == [False, False, True, False]  # ahead-right: one half
    assert marked((0.8, 0.8, 2.0)) == [False, True, False, False]
    assert marked((1.0, 1.0, 1.0)) == [False, True, True, False]  # across the middle
    assert marked((0.8, 2.0, 0.8)) == [True, False, False, True]  # both edges, not between
    assert marked((1.6, 0.8, 2.0)) == [False, True, False, False]  # (as ``bounds``)
    # In the grid: something ahead-right, read alike in the centre and right windows from one
    # place turned three ways, is held in the picture's right half (bearing -13°), not
    # across the right window's outer sector as well (-36°).
    grid = ObstacleGrid(_hall())
    for k, yaw in enumerate((-6.0, 0.0, 6.0)):
        grid.see(WindowDistances(0.1 * k, 3.0, 0.9, 0.9, "test"),
                 Pose(0.1 * k, 1.0, 0.0, 1.0, yaw, 0.0, 0.0, 0))
    at = lambda deg: (1.03 + 0.9 * math.cos(math.radians(deg)),  # noqa: E731
                      0.9 * math.sin(math.radians(deg)))
    assert grid.occupied([at(-13.0)])[0] and not grid.occupied([at(-36.0)])[0]


def test_a_reading_that_jumps_between_two_classes_is_still_held():
    # NSIDORA's classes are ~0.1 m apart at 1 m and its reading jumps by one from frame to
    # frame: the hits must overlap to add up.
    classes = [0.61, 0.69, 0.78, 0.87, 0.97, 1.08, 1.2, 1.32, 1.45]
    def read(x, k=[0]):
        k[0] += 1
        true = 2.0 - x
        i = min(range(len(classes)), key=lambda j: abs(classes[j] - true))
        return 3.0, classes[min(max(i + (k[0] % 2), 0), len(classes) - 1)], 3.0
    held = _fly(ObstacleGrid(_hall()), [read] * 25, x0=0.7)
    assert held[-1][1] < 1.0


def test_a_face_read_from_afar_is_kept_when_it_is_misread_far_close_in():
    # A face at x = 2, read right from 1.4 m to 0.7 m, then 1.5 m from there in (as NSIDORA
    # reads a face that fills the picture): the grid still puts it where it is.
    grid = ObstacleGrid(_hall())
    read = lambda x: (3.0, 2.0 - x if 2.0 - x > 0.7 else 1.5, 3.0)  # noqa: E731
    xs = [0.6 + 0.02 * k for k in range(70)]
    held = _fly(grid, [read] * 70, x0=0.6)
    late = [(c, 1.97 - x) for (_, c, _), x in zip(held, xs) if 0.06 < 1.97 - x < 0.6]
    assert late and all(_near(c, true) for c, true in late)  # (camera 3 cm ahead)
    # Held 0.4 m off it, looking left and right (new looks) and reading it 1.5 m off all
    # the while: a far reading of a face that close says nothing, and it stays.
    for k in range(40):
        p = Pose(4.0 + 0.05 * k, 1.57, 0.0, 1.0, 6.0 if k % 2 else -6.0, 0.0, 0.0, 0)
        grid.see(WindowDistances(p.t, 3.0, 1.5, 3.0, "test"), p)
    assert grid.ranges(Pose(6.0, 1.57, 0.0, 1.0, 0.0, 0.0, 0.0, 0))[1] < 0.45


def test_a_reading_that_creeps_along_just_behind_what_it_marked_does_not_clear_it():
    # A face at x = 2, read right from 1.15 m to 1.0 m, then 0.15 m too far all the way in:
    # what the first looks marked stays where it is.
    read = lambda x: (3.0, 2.0 - x if 2.0 - x > 1.0 else 2.15 - x, 3.0)  # noqa: E731
    xs = [0.85 + 0.02 * k for k in range(30)]
    held = _fly(ObstacleGrid(_hall()), [read] * 30, x0=0.85)
    late = [(c, 1.97 - x) for (_, c, _), x in zip(held, xs) if 1.97 - x < 0.95]
    assert late and all(_near(c, true) for c, true in late)


def test_one_stray_near_reading_is_not_acted_on_and_a_phantom_is_cleared_by_looking_past():
    grid = ObstacleGrid(_hall())
    stray = [lambda x: (3.0, 3.0, 3.0)] * 10
    stray[4] = lambda x: (3.0, 0.9, 3.0)
    assert all(c == math.inf for _, c, _ in _fly(grid, stray))
    # A steady phantom 0.9 m ahead, read from three places, is held; read past from further
    # back (3 m), it is gone.
    grid = ObstacleGrid(_hall())
    phantom = _fly(grid, [lambda x: (3.0, 0.9 - x, 3.0)] * 3, speed=1.2)  # a thing at x = 0.9
    assert phantom[-1][1] < 1.0
    back = [Pose(1.0 + 0.1 * k, -1.0 - 0.06 * k, 0.0, 1.0, 0.0, 0.0, 0.0, 0) for k in range(30)]
    for p in back:
        grid.see(WindowDistances(p.t, 3.0, 3.0, 3.0, "test"), p)
    assert grid.ranges(back[-1]) == (math.inf, math.inf, math.inf)


def test_frames_from_one_place_are_one_look():
    # Hovering, NSIDORA misreads alike frame after frame: that is one look, not three.
    grid = ObstacleGrid(_hall())
    p = Pose(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0)
    for k in range(20):
        grid.see(WindowDistances(0.05 * k, 3.0, 0.9, 3.0, "test"), p)
    assert grid.ranges(p)[1] == math.inf


def test_the_maps_walls_are_left_to_the_map():
    # Flying 0.55 m left of the middle past a post at (2, 1), read in the left window (and in
    # the centre while it is within 26.6° of the axis).
    def post(x, y=0.55):
        gap = math.hypot(2.0 - x, 1.0 - y) - 0.03
        inside = math.degrees(math.atan2(1.0 - y, 2.0 - x)) < 26.5
        return gap, (gap if inside else 3.0), 3.0
    xs = [0.6 + 0.02 * k for k in range(45)]
    readings = [lambda x: post(x)] * 45
    # In a 6 m hall the post stands free: marked where it is (the window's wide beam and the
    # hit's band put it nearer, never further).
    held = _fly(ObstacleGrid(_hall(6.0)), readings, x0=0.6, y=0.55)
    assert post(xs[-1])[0] - 0.25 < held[-1][0] <= post(xs[-1])[0] + 0.03
    # In a 2 m hall (walls at y = ±1) it is on the wall, which the map shows: not marked.
    held = _fly(ObstacleGrid(_hall(2.0)), readings, x0=0.6, y=0.55)
    assert held[-1] == (math.inf, math.inf, math.inf)


def test_what_was_seen_ahead_is_kept_out_of_the_way_beside():
    grid = ObstacleGrid(_hall())
    # A box face at x = 2, seen from 1.4 m to 0.8 m away in the right half of the picture.
    _fly(grid, [lambda x: (3.0, 1.97 - x, 1.97 - x)] * 40, x0=0.6, speed=0.3)
    # Then turned 90° left, facing +y at x = 1.6, y = 0: the face is 0.4 m to the right
    # (-x in the map ... the drone's right is +x now), out of the picture.
    p = Pose(3.0, 1.6, 0.0, 1.0, 90.0, 0.0, 0.0, 0)
    wx, wy = grid.keep_out(0.4, 0.0, p)  # sliding toward it at 0.4 m/s
    assert 0.02 < wx <= GridConfig().keep_gain * (0.37 - GridConfig().stop_m) + 0.03
    assert grid.keep_out(-0.4, 0.3, p) == (-0.4, 0.3)  # away from it and along: kept


def test_the_controller_acts_on_the_grid():
    m = _hall()
    ctrl = FlightController(plan(m, "a", "b"), config=FlightConfig(grid=True),
                            grid=ObstacleGrid(m))
    zones = []
    for k in range(100):  # a box face at x = 3.5, read right to 0.7 m, then 1.5 m
        x, t = 1.5 + 0.02 * k, 0.05 * k
        true = 3.47 - x
        cmd = ctrl.step(Pose(t, x, 0.0, 1.0, 0.0, 0.4, 0.0, 0),
                        WindowDistances(t, 3.0, true if true > 0.7 else 1.5, 3.0, "test"), t)
        zones.append((true, cmd.decision.zone))
    assert all(z == DANGER for true, z in zones if 0.08 < true < 0.45)
    # Without it (nor the closing memory) the misread face is flown into.
    plain = FlightController(plan(m, "a", "b"))
    cmd = plain.step(Pose(0.0, 3.2, 0.0, 1.0, 0.0, 0.4, 0.0, 0),
                     WindowDistances(0.0, 3.0, 1.5, 3.0, "test"), 0.0)
    assert cmd.decision.zone != DANGER


def test_what_a_person_flag_was_on_fades_fast_unless_also_seen_unflagged():
    # A walker 0.9 m ahead, flagged by the detector, seen from three places: held, then gone
    # in a few seconds (they walk on). The same seen once more unflagged (a box face the
    # detector fired on) fades as slowly as any box.
    def looks(grid, flags):
        for k, flag in enumerate(flags):
            p = Pose(0.1 * k, 0.06 * k, 0.0, 1.0, 0.0, 0.0, 0.0, 0)
            grid.see(WindowDistances(p.t, 3.0, 0.9 - 0.06 * k, 3.0, "test", (False, flag, False)),
                     p)
        return Pose(0.1 * len(flags), 0.06 * (len(flags) - 1), 0.0, 1.0, 0.0, 0.0, 0.0, 0)
    walker = ObstacleGrid(_hall())
    p = looks(walker, [True] * 4)
    assert walker.ranges(p)[1] < 1.0
    walker._now += 4.0
    assert walker.ranges(p)[1] == math.inf
    box = ObstacleGrid(_hall())
    p = looks(box, [True] * 3 + [False])
    box._now += 4.0
    assert box.ranges(p)[1] < 1.0


def test_eval_missions_set_reaches_the_grids_settings():
    from groundstation.cli import _config_setting, build_parser, with_settings
    args = build_parser().parse_args(["eval", "missions", "--grid"])
    assert args.grid
    config = with_settings(FlightConfig(), [_config_setting("grid=yes"),
                                            _config_setting("grid.blind_m=0.5")])
    assert config.grid and config.grid_config.blind_m == 0.5
    with pytest.raises(Exception, match="grid.FIELD"):
        _config_setting("grid.nothing=1")


def _phantom(grid):
    """A steady phantom 0.9 m ahead of x = 0, read from three places: held."""
    _fly(grid, [lambda x: (3.0, 0.9 - x, 3.0)] * 3, speed=1.2)
    p = Pose(0.2, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0)
    assert grid.ranges(p)[1] < 1.0
    return p


def test_stuck_in_front_of_what_it_holds_the_grid_stands_aside_until_the_drone_gets_on():
    grid = ObstacleGrid(_hall())
    p = _phantom(grid)
    c = grid.cfg
    d = WindowDistances(0.2, 3.0, 3.0, 3.0, "test")
    for k in range(int(c.stall_s / 0.5) + 2):  # hovering at 8 m to go, shuffling 0.1 m
        grid.progress(8.0 - 0.1 * (k % 2), 0.2 + 0.5 * k)
    assert not grid.acting and grid.stood_aside == 1
    # Standing aside it holds nothing, acts on nothing and takes nothing in.
    assert grid(d, p) is d and grid.keep_out(0.4, 0.0, p) == (0.4, 0.0)
    grid.see(WindowDistances(20.0, 3.0, 0.9, 3.0, "test"), Pose(20.0, 0.1, 0.0, 1.0, 0, 0, 0, 0))
    assert grid.ranges(p) == (math.inf, math.inf, math.inf)
    grid.progress(7.5, 21.0)  # on, but not yet resume_m
    assert not grid.acting
    grid.progress(grid.aside_at - c.resume_m - 0.05, 22.0)
    assert grid.acting
    # Acting again, it takes frames in as before.
    _phantom(grid)


def test_a_creep_along_the_route_is_progress_and_zero_stall_s_never_stands_aside():
    grid = ObstacleGrid(_hall())
    for k in range(60):  # 0.6 m on every 12 s (0.05 m/s): held for
        grid.progress(8.0 - 0.05 * k, float(k))
    assert grid.acting and grid.stood_aside == 0
    never = ObstacleGrid(_hall(), config=GridConfig(stall_s=0.0))
    for k in range(100):
        never.progress(8.0, float(k))
    assert never.acting


def test_the_controller_tells_the_grid_where_it_is_along_the_route():
    m = _hall()
    grid = ObstacleGrid(m)
    ctrl = FlightController(plan(m, "a", "b"), config=FlightConfig(grid=True), grid=grid)
    for k in range(int(grid.cfg.stall_s / 0.05) + 40):  # hovering at the start
        t = 0.05 * k
        ctrl.step(Pose(t, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0),
                  WindowDistances(t, 3.0, 0.6, 3.0, "test"), t)
    assert grid.stood_aside == 1 and not grid.acting
