"""Arbitration zones, route following and the flight controller, without a drone."""
import math
from dataclasses import replace

import pytest

from groundstation.control.avoidance import BLIND, DANGER, DECISION, SAFE, Arbiter, Zones
from groundstation.control.flight import FlightConfig, FlightController
from groundstation.control.route import RouteFollower
from groundstation.maps import load_map
from groundstation.planner import plan, tour
from groundstation.types import Pose, WindowDistances


def seen(left, centre, right, t=0.0):
    return WindowDistances(t, left, centre, right, "test")


def pose(x, y, yaw=0.0, t=0.0):
    return Pose(t, x, y, 1.0, yaw, 0.0, 0.0, 0)


def test_zones_follow_the_centre_distance():
    z = Zones()
    arb = Arbiter(z)
    assert arb.decide(seen(3, 3, 3), 0.0).zone == SAFE
    d = arb.decide(seen(3, (z.danger + z.safe) / 2, 2), 0.1)
    assert d.zone == DECISION and d.speed_scale == pytest.approx(0.5) and d.urgency == pytest.approx(0.5)
    assert d.side == 1.0  # more room on the left
    d = arb.decide(seen(3, z.danger - 0.05, 2), 0.2)
    assert d.zone == DANGER and d.speed_scale == 0.0
    assert arb.decide(seen(3, z.back_off - 0.05, 2), 0.3).speed_scale < 0  # backs away


def test_chosen_side_is_kept_until_safe_for_a_while():
    arb = Arbiter(Zones(commit_s=1.0))
    assert arb.decide(seen(2.0, 1.0, 1.5, 0.0), 0.0).side == 1.0
    # The obstacle slides into the left window: the drone keeps going left.
    assert arb.decide(seen(1.2, 1.0, 2.0, 0.2), 0.2).side == 1.0
    arb.decide(seen(3, 3, 3, 0.5), 0.5)
    assert arb.decide(seen(1.2, 1.0, 2.0, 0.9), 0.9).side == 1.0  # safe only briefly: still left
    arb.decide(seen(3, 3, 3, 1.0), 1.0)
    arb.decide(seen(3, 3, 3, 2.1), 2.1)
    assert arb.decide(seen(1.2, 1.0, 2.0, 2.2), 2.2).side == -1.0  # forgotten: chooses afresh


def test_a_chosen_side_that_reads_the_nearer_is_switched():
    # Coming round a corner into a branch with a box at its left side: the left window read
    # further in the turn, and the drone went left into the box (mission 88, seed 0).
    arb = Arbiter()
    assert arb.decide(seen(1.6, 1.0, 1.3, 0.0), 0.0).side == 1.0
    assert arb.decide(seen(0.6, 1.0, 1.3, 0.1), 0.1).side == 1.0  # one frame: kept
    assert arb.decide(seen(1.6, 1.0, 1.3, 0.2), 0.2).side == 1.0
    sides = [arb.decide(seen(0.6, 1.0, 1.3, t), t).side for t in (0.3, 0.4, 0.5, 0.6, 0.7)]
    assert sides[0] == 1.0 and sides[-1] == -1.0
    # Switched, it is not switched back by the same readings.
    assert arb.decide(seen(0.6, 1.0, 1.3, 2.0), 2.0).side == -1.0


@pytest.mark.parametrize("left,right,side", [(0.25, 1.4, -1.0), (1.4, 0.25, 1.0)])
def test_a_close_side_pushes_the_drone_away_from_it(left, right, side):
    d = Arbiter().decide(seen(left, 3.0, right), 0.0)
    assert d.side == side and d.zone == DECISION


def test_close_ahead_and_close_beside_it_backs_away_while_sliding_aside():
    # A person walking up to the hovering drone fills the left and centre windows: sliding
    # right alone lets them walk into it (mission 21 of `eval missions`, seed 0).
    d = Arbiter().decide(seen(0.25, 0.25, 1.2), 0.0)
    assert d.side == -1.0 and d.zone == DANGER and d.speed_scale < 0


def test_a_close_side_does_not_push_the_drone_back_into_what_it_avoids():
    arb = Arbiter()
    assert arb.decide(seen(1.5, 0.9, 0.6, 0.0), 0.0).side == 1.0  # a box ahead right: go left
    d = arb.decide(seen(0.25, 0.9, 0.6, 0.1), 0.1)  # now something close on the left too
    assert d.side == 0.0 and d.zone == DECISION and d.speed_scale <= Zones().creep  # hold, slowly
    c = controller()
    for k in range(10):
        c.step(pose(5.0, 0.0), seen(1.5, 0.9, 0.6, k * 0.1), k * 0.1)
    held = c.offset
    assert held > 0.1
    for k in range(10, 15):
        c.step(pose(5.0, held), seen(0.25, 0.9, 0.6, k * 0.1), k * 0.1)
    assert c.offset == pytest.approx(held)
    # Held on the way there (half-way to the offset): it stays where it is, not carried on
    # toward the close side by the offset it was moving to (mission 76, 1-based).
    c = controller()
    for k in range(10):
        c.step(pose(5.0, 0.0), seen(1.5, 0.9, 0.6, k * 0.1), k * 0.1)
    cmd = c.step(pose(5.0, c.offset / 2), seen(0.25, 0.9, 0.6, 1.0), 1.0)
    assert cmd.decision.side == 0.0 and abs(cmd.vy) < 1e-9
    assert c.offset == pytest.approx(cmd.progress.cross)


def test_stale_or_missing_view_means_no_forward_motion():
    arb = Arbiter()
    assert arb.decide(None, 0.0).zone == BLIND
    assert arb.decide(seen(3, 3, 3, t=0.0), 1.0).zone == BLIND
    assert arb.decide(seen(3, 3, 3, t=0.0), 1.0).speed_scale == 0.0


def test_route_follower_switches_legs_near_their_ends():
    m = load_map("maps/lab.yaml")
    f = RouteFollower(plan(m, "room235"))
    p = f.update(1.0, 0.2)
    assert (p.leg, p.along, p.cross) == (0, pytest.approx(1.0), pytest.approx(0.2))
    assert p.left_total == pytest.approx(19.0)
    p = f.update(13.9, 0.0)  # reached the junction: now on the side corridor north
    assert p.leg == 3 and p.heading == pytest.approx(math.pi / 2)
    assert p.cross == pytest.approx(0.1) and p.left_on_leg == pytest.approx(6.0)


def controller(cfg=FlightConfig()):
    m = load_map("maps/lab.yaml")
    return FlightController(plan(m, "room235"), config=cfg)


def test_cruises_along_the_leg_when_the_way_is_clear():
    c = controller()
    cmd = c.step(pose(2.0, 0.0), seen(3, 3, 3), 0.0)
    assert cmd.vx == pytest.approx(0.6, abs=1e-6) and cmd.vy == pytest.approx(0.0, abs=1e-6)
    assert cmd.decision.zone == SAFE and not cmd.arrived
    cmd = c.step(pose(2.0, 0.3, yaw=10.0), seen(3, 3, 3), 0.05)
    assert cmd.yaw_rate < 0  # turns back to the leg's heading
    assert cmd.vy < 0 or cmd.vx * math.sin(math.radians(10)) < 0.2  # and back to its centre line


def test_obstacle_ahead_right_slows_and_moves_left():
    c = controller()
    t, cmd = 0.0, None
    for _ in range(20):
        cmd = c.step(pose(5.0, 0.0), seen(2.5, 1.05, 0.8, t), t)
        t += 0.05
    assert cmd.decision.zone == DECISION and cmd.decision.side == 1.0
    assert 0.0 < cmd.vx < 0.6 * 0.6  # slowed in proportion
    assert c.offset > 0.2 and cmd.vy > 0  # sliding to the left
    assert cmd.yaw_rate > 0  # and looking into the gap
    held = c.offset
    for _ in range(10):  # the box left the view: the offset stays while it is passed
        cmd = c.step(pose(5.5, held), seen(3, 3, 3, t), t)
        t += 0.05
    assert c.offset > 0.8 * held


# Blocked on this side at the edge of the corridor: steadily, or with the view flickering
# between danger and decision in front of the box (the drone gets nowhere either way, so the
# time stopped adds up), it tries the other side.
@pytest.mark.parametrize("centre,limit_s", [(lambda k: 0.4, 6.0),
                                            (lambda k: 0.3 if k % 4 else 0.6, 8.0)])
def test_blocked_at_the_edge_of_the_corridor_tries_the_other_side(centre, limit_s):
    c = controller(FlightConfig(flip_after_s=1.0))
    t = 0.0
    for k in range(400):
        c.step(pose(5.0, c.offset), seen(1.0, centre(k), 0.9, t), t)
        t += 0.05
        if c.arbiter.side < 0:
            break
    assert c.arbiter.side == -1.0 and t < limit_s


def test_passing_a_box_at_the_edge_of_the_corridor_keeps_to_that_side():
    # A box's corner in the centre window while the drone creeps past it at the edge of the
    # room: it must not flip sides (into the box), and keeps the offset a box length on.
    c = controller(FlightConfig(flip_after_s=1.0))
    t, x = 0.0, 5.0
    for _ in range(100):
        cmd = c.step(pose(x, c.offset), seen(1.3, 0.8, 0.6, t), t)
        x, t = x + cmd.vx * 0.05, t + 0.05
    assert c.arbiter.side == 1.0 and c.offset == pytest.approx(0.4)
    assert cmd.decision.zone == DECISION and cmd.vx > 0  # still going on past it
    for _ in range(20):  # the box is beside the drone: clear ahead, the offset holds
        cmd = c.step(pose(x, c.offset), seen(3, 3, 3, t), t)
        x, t = x + cmd.vx * 0.05, t + 0.05
    assert c.offset == pytest.approx(0.4)
    for _ in range(200):  # well past it, back to the centre line
        cmd = c.step(pose(x, c.offset), seen(3, 3, 3, t), t)
        x, t = x + cmd.vx * 0.05, t + 0.05
    assert c.offset < 0.2


def test_turns_in_place_at_a_corner_and_arrives_at_the_goal():
    c = controller()
    cmd = c.step(pose(14.0, 0.0, yaw=0.0), seen(3, 3, 3), 0.0)
    assert cmd.progress.leg == 3 and cmd.vx == pytest.approx(0.0, abs=0.05)
    assert cmd.yaw_rate == pytest.approx(90.0)
    cmd = c.step(pose(14.0, 5.9, yaw=90.0), seen(3, 3, 3), 0.05)
    assert cmd.arrived and math.hypot(cmd.vx, cmd.vy) < 0.15


def test_arrives_only_settled_on_the_goal_or_after_a_while_near_it():
    def at(x, y, vx=0.0, vy=0.0, t=0.0):
        return Pose(t, x, y, 1.0, 90.0, vx, vy, 0)

    c = controller()
    c.step(pose(14.0, 0.0, yaw=90.0), seen(3, 3, 3), 0.0)  # onto the last leg (to y = 6)
    assert not c.step(at(14.0, 5.9, vy=0.3), seen(3, 3, 3), 0.1).arrived  # still moving
    cmd = c.step(at(14.0, 5.9, vy=0.05), seen(3, 3, 3), 0.2)
    assert cmd.arrived
    # Slowing onto the goal: no faster than 1.2 m/s per metre left.
    c = controller()
    c.step(pose(14.0, 0.0, yaw=90.0), seen(3, 3, 3), 0.0)
    assert c.step(at(14.0, 5.7), seen(3, 3, 3), 0.1).vx == pytest.approx(0.36, abs=0.01)
    # 0.3 m across the goal: not there; 3 s after first coming that close (at 0.1 s), it is
    # (held off by something).
    assert not c.step(at(14.3, 5.95), seen(3, 3, 3), 0.2).arrived
    assert not c.step(at(14.3, 5.95), seen(3, 3, 3), 3.0).arrived
    assert c.step(at(14.3, 5.95), seen(3, 3, 3), 3.2).arrived


def test_tour_visits_every_place_of_every_shipped_map():
    for name in ("lab", "ring", "office"):
        m = load_map(f"maps/{name}.yaml")
        r = tour(m)
        assert {p.id for p in r.places} == {p.id for p in m.places}
        for a, b in zip(r.legs, r.legs[1:]):
            assert a.end == b.start


# ---------------------------------------------------------------------- re-localisation
def _hall():
    from groundstation.maps import parse_map
    return parse_map({"name": "hall", "cruise_height": 1.0, "ceiling": 2.5,
                      "places": [{"id": "a", "xy": [0.0, 0.0]}, {"id": "b", "xy": [6.0, 0.0]}],
                      "corridors": [{"between": ["a", "b"], "width": 2.0}]})


def test_free_distance_is_the_map_wall_along_a_ray():
    from groundstation.maps import free_distance
    m = _hall()  # free for x in [-1, 7], y in [-1, 1]
    assert free_distance(m, 5.0, 0.0, 0.0) == pytest.approx(2.0)
    assert free_distance(m, 5.0, 0.0, math.pi / 2) == pytest.approx(1.0)
    assert free_distance(m, 5.0, 0.5, math.pi / 4) == pytest.approx(0.5 * math.sqrt(2))
    assert free_distance(m, 0.0, 0.0, math.pi, reach=0.5) == pytest.approx(0.5)  # nothing nearer


def test_readings_of_the_wall_ahead_pull_a_drifted_estimate_to_the_truth():
    from groundstation.control.relocalise import RelocaliseConfig, Relocaliser
    m = _hall()
    reloc = Relocaliser(m, 1.0, RelocaliseConfig(facing=True))
    # 30 m flown with the estimate 0.3 m short: the drone is at x = 5.8, 1.17 m from the end
    # wall's face as the camera (3 cm ahead) sees it; it believes it is at x = 5.5.
    for k in range(301):
        reloc.update(pose(k * 0.1 - 24.5, 0.0, t=k * 0.01), None)
    for k in range(40):
        t = 3.1 + k * 0.04
        reloc.update(pose(5.5, 0.0, t=t), seen(3.0, 1.17, 3.0, t=t))
    assert reloc.fixes == 40
    assert reloc.correct(pose(5.5, 0.0)).x == pytest.approx(5.8, abs=0.05)
    assert abs(reloc.correct(pose(5.5, 0.0)).y) < 0.01  # no information across
    assert not reloc.update(pose(5.5, 0.0, t=9.0), seen(3, 1.17, 3, t=3.1 + 39 * 0.04))  # seen


def test_a_box_before_the_wall_and_a_grazed_side_wall_leave_the_estimate_alone():
    from groundstation.control.relocalise import RelocaliseConfig, Relocaliser
    m = _hall()
    reloc = Relocaliser(m, 1.0, RelocaliseConfig(facing=True))
    for k in range(100):
        reloc.update(pose(k * 0.1 - 4.5, 0.0, t=k * 0.01), None)
    assert not reloc.update(pose(5.5, 0.0, t=2.0), seen(3, 0.6, 3, t=2.0))  # a box 0.9 m nearer
    # Down the middle of the corridor the window's edge grazes the side walls 2.2 m away
    # only; off-centre it grazes one at 1.1 m: not a wall that faces the camera.
    assert not reloc.update(pose(2.0, 0.5, t=2.1), seen(3, 1.0, 3, t=2.1))
    assert reloc.fixes == 0 and reloc.offset.tolist() == [0.0, 0.0]



def test_the_controller_flies_on_the_corrected_pose():
    from groundstation.control.relocalise import RelocaliseConfig, Relocaliser
    m = _hall()
    route = plan(m, "b", "a")
    ctrl = FlightController(route, relocaliser=Relocaliser(m, 1.0, RelocaliseConfig(facing=True)))
    for k in range(301):  # 30 m of drift-prone flight, then the end wall read 0.3 m nearer
        ctrl.relocaliser.update(pose(k * 0.1 - 24.5, 0.0, t=k * 0.01), None)
    for k in range(40):
        t = 3.1 + k * 0.04
        cmd = ctrl.step(pose(5.5, 0.0, t=t), seen(3.0, 1.17, 3.0, t=t), t)
    assert ctrl.map_pose(pose(5.5, 0.0)).x == pytest.approx(5.8, abs=0.05)
    assert cmd.progress.left_total == pytest.approx(0.2, abs=0.05)  # 6 − 5.8, not 6 − 5.5


def _approach(memory, readings, speed=0.4, dt=0.05, people=(False, False, False), x0=0.0,
              y=0.0):
    """Fly straight along +x at ``speed``, one frame a tick; returns what the memory hands
    on for each reading (a function of the distance flown)."""
    out = []
    for k, read in enumerate(readings):
        x = x0 + speed * dt * k
        p = Pose(k * dt, x, y, 1.0, 0.0, speed, 0.0, 0)
        d = WindowDistances(k * dt, 3.0, read(x), 3.0, "test", people)
        out.append(memory(d, p).centre)
    return out


def test_the_closing_memory_catches_a_face_misread_all_the_way_in():
    from groundstation.control.closing import ClosingMemory
    # A box face at x = 2: read right from 1.4 m, then stuck at 0.8 m from 1.0 m in.
    truth = lambda x: 2.0 - x  # noqa: E731
    read = lambda x: truth(x) if truth(x) > 1.0 else 0.8  # noqa: E731
    believed = _approach(ClosingMemory(), [read] * 90)  # 1.8 m flown
    xs = [0.4 * 0.05 * k for k in range(90)]
    late = [(b, truth(x)) for b, x in zip(believed, xs) if truth(x) < 0.6]
    assert late and all(b <= t + 0.05 for b, t in late)  # the truth (a frame's lag), not 0.8
    assert believed[-1] < 0.25


def test_the_closing_memory_does_not_keep_scattered_stray_readings():
    from groundstation.control.closing import ClosingMemory
    # A face at x = 3, read right, but for pairs of stray 0.3 m frames (they pass the median
    # of three) at three places along the way: no four places agree, nothing is kept.
    strays = {10, 11, 30, 31, 50, 51}
    reads = [(lambda x, k=k: 0.3 if k in strays else 3.0 - x) for k in range(70)]
    believed = _approach(ClosingMemory(), reads)
    xs = [0.4 * 0.05 * k for k in range(70)]
    after = [(b, 3.0 - x) for k, (b, x) in enumerate(zip(believed, xs)) if k > 52]
    assert all(b == pytest.approx(t) for b, t in after)


def test_the_closing_memory_is_kept_through_a_person_flagged_on_the_face():
    from groundstation.control.closing import ClosingMemory
    # The first test's face, stuck at 0.8 m from 1 m in, and the detector taking the face
    # for a person on and off from 0.8 m in: what was recorded before still holds.
    truth = lambda x: 2.0 - x  # noqa: E731
    read = lambda x: truth(x) if truth(x) > 1.0 else 0.8  # noqa: E731
    flagged = [(False, k >= 60 and k % 5 < 2, False) for k in range(90)]
    mem, believed, xs = ClosingMemory(), [], [0.4 * 0.05 * k for k in range(90)]
    for k, x in enumerate(xs):
        d = WindowDistances(k * 0.05, 3.0, read(x), 3.0, "test", flagged[k])
        believed.append(mem(d, Pose(k * 0.05, x, 0.0, 1.0, 0.0, 0.4, 0.0, 0)).centre)
    late = [(b, truth(x)) for b, x in zip(believed, xs) if truth(x) < 0.6]
    assert late and all(b <= t + 0.05 for b, t in late)


def test_the_closing_memory_leaves_a_person_walking_ahead_alone():
    from groundstation.control.closing import ClosingMemory
    ahead = lambda x: 1.0  # noqa: E731 - walking away as fast as the drone closes in
    flagged = _approach(ClosingMemory(), [ahead] * 60, people=(False, True, False))
    assert flagged == pytest.approx([1.0] * 60)
    # Unflagged (the detector missed them) it is believed to close in, and the drone slows.
    assert _approach(ClosingMemory(), [ahead] * 60)[-1] < 0.2


# Flagged while still: a walker waiting for the drone that hovers before them (the memory
# kept through the flags held the drone there until its time ran out, mission 5, seed 0).
@pytest.mark.parametrize("people", [(False, False, False), (False, True, False)])
def test_the_closing_memory_forgets_on_a_turn_and_after_reading_further_while_still(people):
    from groundstation.control.closing import ClosingMemory
    mem = ClosingMemory()
    _approach(mem, [lambda x: 1.0] * 40)  # remembered: something at x = 1.0 from the start
    p = mem._last
    # Stopped, reading 1.2 m for 1 s: it moved (or was misread); the window is free again.
    for k in range(1, 30):
        t = p.t + 0.05 * k
        out = mem(WindowDistances(t, 3.0, 1.2, 3.0, "test", people), replace(p, t=t, vx=0.0))
    assert out.centre == pytest.approx(1.2)
    _approach(mem, [lambda x: 1.0] * 20, x0=p.x)
    turned = mem._last
    out = mem(WindowDistances(turned.t + 0.05, 3.0, 2.5, 3.0, "test"),
              replace(turned, t=turned.t + 0.05, yaw=30.0))
    assert out.centre == pytest.approx(2.5)  # turned away: what was ahead is not ahead now


def test_the_controller_stops_short_of_a_misread_face():
    from groundstation.control.closing import ClosingMemory
    m = _hall()
    ctrl = FlightController(plan(m, "a", "b"), closing=ClosingMemory(m, 1.0))
    zones = []
    for k in range(100):  # a box face 2 m ahead, stuck at 0.8 m from 1 m in
        x, t = 1.5 + 0.02 * k, 0.05 * k
        true = 3.5 - x
        cmd = ctrl.step(Pose(t, x, 0.0, 1.0, 0.0, 0.4, 0.0, 0),
                        seen(3.0, true if true > 1.0 else 0.8, 3.0, t=t), t)
        zones.append((true, cmd.decision.zone))
    assert all(z == DANGER for true, z in zones if true < 0.4)


def test_the_closing_memory_leaves_the_map_walls_to_the_map():
    from groundstation.control.closing import ClosingMemory
    m = _hall()  # side walls at y = ±1
    # Flying 0.45 m from the side wall, the window's edge ray meets it 0.45 / sin 22.5° =
    # 1.18 m away however far the drone flies: the map explains the reading; handed on as is.
    believed = _approach(ClosingMemory(m, 1.0), [lambda x: 1.18] * 40, y=0.55)
    assert believed == pytest.approx([1.18] * 40)
    # Down the middle, the same reading is nothing the map shows: remembered.
    assert _approach(ClosingMemory(m, 1.0), [lambda x: 1.18] * 40)[-1] < 0.6


def test_the_side_walls_pull_a_drifted_estimate_across_to_the_truth():
    from groundstation.control.relocalise import Relocaliser
    m = _hall()  # side walls at y = ±1
    route = plan(m, "b", "a")
    reloc = Relocaliser(m, 1.0)
    for k in range(301):  # 30 m flown: the estimate may be well off by now
        reloc.update(pose(k * 0.1 - 28.0, 0.0, t=k * 0.01), None)
    # It believes it flies 0.3 m left of the centre line; it is 0.37 m right of it. The
    # windows' edge rays (45°) meet the walls √2 times as far as the walls are beside it.
    for k in range(40):
        t = 3.1 + k * 0.04
        x = 2.0 + 0.05 * k
        reloc.update(pose(x, 0.3, t=t), seen(1.37 * math.sqrt(2), 3.0, 0.63 * math.sqrt(2), t=t),
                     route.legs[0])
    assert reloc.side_fixes == 40 and reloc.fixes == 0  # (facing fixes are off by default)
    assert reloc.correct(pose(4.0, 0.3)).y == pytest.approx(-0.37, abs=0.05)
    assert abs(reloc.correct(pose(4.0, 0.3)).x - 4.0) < 0.01  # nothing learnt along


def test_a_scale_error_learnt_after_a_turn_corrects_the_next_leg_too():
    from groundstation.control.relocalise import RelocaliseConfig, Relocaliser
    from groundstation.maps import parse_map
    ell = parse_map({"name": "ell", "cruise_height": 1.0, "ceiling": 2.5,
                     "places": [{"id": "a", "xy": [0.0, 0.0]}, {"id": "b", "xy": [20.0, 0.0]},
                                {"id": "c", "xy": [20.0, 14.0]}],
                     "corridors": [{"between": ["a", "b"], "width": 2.0},
                                   {"between": ["b", "c"], "width": 2.0}]})
    route = plan(ell, "c", "a")
    reloc = Relocaliser(ell, 1.0, RelocaliseConfig(scale_std=0.02))  # (off by default)
    scale = 1.02  # the estimate moves 2 % further than the drone
    t = 0.0
    for k in range(201):  # 20 m east down the middle: the side walls say nothing of it
        t += 0.05
        x = 0.1 * k
        reloc.update(pose(scale * x, 0.0, t=t), seen(1.41, 3.0, 1.41, t=t), route.legs[0])
    for k in range(1, 101):  # then north, down the middle of the second corridor
        t += 0.05
        y = 0.1 * k
        reloc.update(pose(scale * 20.0, scale * y, yaw=90.0, t=t),
                     seen(1.41, 3.0, 1.41, t=t), route.legs[1])
    # The side walls put the drone 0.4 m west of where it believes: most of that is taken
    # as the scale error (the rest as a shift), so most of the 0.2 m it has over-counted of
    # the 10 m north is taken out too (a shift alone would leave all 0.2 m).
    assert 0.01 < reloc.scale_error < 0.025
    p = reloc.correct(pose(scale * 20.0, scale * 10.0, yaw=90.0))
    assert p.x == pytest.approx(20.0, abs=0.05)
    assert p.y == pytest.approx(10.0, abs=0.1)


def test_a_flight_without_a_route_fixes_on_the_corridor_it_faces_along():
    """Following a person there is no route: the leg the side walls are read against is the
    corridor the drone is in, the way it faces, and none where it faces across one."""
    from groundstation.control.relocalise import corridor_leg
    from groundstation.maps import parse_map
    ell = parse_map({"name": "ell", "cruise_height": 1.0, "ceiling": 2.5,
                     "places": [{"id": "a", "xy": [0.0, 0.0]}, {"id": "b", "xy": [20.0, 0.0]},
                                {"id": "c", "xy": [20.0, 14.0]}],
                     "corridors": [{"between": ["a", "b"], "width": 2.0},
                                   {"between": ["b", "c"], "width": 2.0}]})

    def ends(x, y, yaw_deg):
        leg = corridor_leg(ell, x, y, math.radians(yaw_deg))
        return leg and (leg.start.id, leg.end.id, leg.width)

    assert ends(10.0, 0.4, 0.0) == ("a", "b", 2.0)
    assert ends(10.0, 0.4, 170.0) == ("b", "a", 2.0)  # facing back: the leg runs back
    assert ends(10.0, 0.4, 45.0) is None  # across the corridor: its walls are not beside
    assert ends(20.3, 7.0, 95.0) == ("b", "c", 2.0)
    assert ends(10.0, 1.5, 0.0) is None  # beyond its wall
    # At the turn, in both: the one faced along.
    assert ends(20.0, 0.0, 90.0) == ("b", "c", 2.0) and ends(20.0, 0.0, 0.0) == ("a", "b", 2.0)


@pytest.mark.parametrize("what", ["box ahead", "person beside", "near the end wall",
                                  "turned away"])
def test_the_side_walls_leave_the_estimate_alone_when_something_else_is_seen(what):
    from groundstation.control.relocalise import Relocaliser
    m = _hall()
    route = plan(m, "b", "a")
    reloc = Relocaliser(m, 1.0)
    for k in range(301):
        reloc.update(pose(k * 0.1 - 28.0, 0.0, t=k * 0.01), None)
    x, yaw, d = 3.0, 0.0, seen(1.41, 3.0, 1.41, t=3.1)  # down the middle: taken in
    if what == "box ahead":  # nearer than the walls in both windows: the two disagree
        d = seen(0.8, 0.8, 0.8, t=3.1)
    elif what == "person beside":
        d = replace(d, people=(True, False, False))
    elif what == "near the end wall":  # (x = 7): it fills the windows' inner rays
        x = 6.2
    else:
        yaw = 30.0
    assert not reloc.update(pose(x, 0.0, yaw, t=3.1), d, route.legs[0])
    assert reloc.side_fixes == 0 and reloc.offset.tolist() == [0.0, 0.0]
    assert reloc.update(pose(3.0, 0.0, t=4.0), seen(1.41, 3.0, 1.41, t=4.0), route.legs[0])


def test_the_side_walls_are_read_only_nearer_than_a_person_in_the_picture():
    """A follow flight has its person in the middle of the picture, in both side windows: a
    wall is read only where it is nearer than they are, by ``clear_margin_m``."""
    from groundstation.control.relocalise import Relocaliser
    m = _hall()  # 2 m wide: down the middle the windows' edge rays meet the walls at 1.41 m
    route = plan(m, "b", "a")
    d = seen(1.41, 3.0, 1.41, t=1.0)
    near, far = Relocaliser(m, 1.0), Relocaliser(m, 1.0)
    assert not near.update(pose(3.0, 0.0, t=1.0), d, route.legs[0], clear_to_m=1.6)
    assert far.update(pose(3.0, 0.0, t=1.0), d, route.legs[0], clear_to_m=2.0)
    assert (near.side_fixes, far.side_fixes) == (0, 1)


def _hall_with_side_corridor():
    from groundstation.maps import parse_map
    # The hall of _hall with a 1.6 m corridor off its left wall at x = 3: a mouth from 2.2 to 3.8.
    return parse_map({"name": "tee", "cruise_height": 1.0, "ceiling": 2.5,
                      "places": [{"id": "a", "xy": [0.0, 0.0]}, {"id": "j", "xy": [3.0, 0.0]},
                                 {"id": "b", "xy": [6.0, 0.0]}, {"id": "c", "xy": [3.0, 4.0]}],
                      "corridors": [{"between": ["a", "j"], "width": 2.0},
                                    {"between": ["j", "b"], "width": 2.0},
                                    {"between": ["j", "c"], "width": 1.6}]})


def _fly_past_the_mouth(m, believed_x, open_from):
    """Readings down the middle of the tee's hall at 5 cm a frame, the left window on the
    wall (1.41 m) until the true x reaches ``open_from`` and past the mouth's far side after
    it; the estimate is the truth minus ``believed_x`` ahead. Returns the relocaliser."""
    from groundstation.control.relocalise import RelocaliseConfig, Relocaliser
    route = plan(m, "b", "a")
    reloc = Relocaliser(m, 1.0, RelocaliseConfig(mouths=True))  # (off by default)
    for k in range(301):  # 30 m flown before: the estimate may be well off along the hall
        reloc.update(pose(k * 0.1 - 30.0, 0.0, t=k * 0.01), None)
    for k in range(16):
        t, x = 3.1 + k * 0.04, 0.6 + 0.05 * k
        left = 1.41 if x < open_from else 2.0
        reloc.update(pose(x - believed_x, 0.0, t=t), seen(left, 3.0, 1.41, t=t), route.legs[0])
    return reloc


@pytest.mark.parametrize("lag", [0.3, -0.3])
def test_a_side_wall_that_opens_fixes_the_estimate_along_the_leg(lag):
    m = _hall_with_side_corridor()
    # The left window's edge ray (45°) meets the wall 1 m ahead, so it passes the mouth's near
    # edge (x = 2.2) with the drone at x = 1.2; the estimate is 0.3 m behind, or ahead.
    reloc = _fly_past_the_mouth(m, lag, open_from=1.2)
    assert reloc.mouth_fixes == 1
    # 30 m flown: σ ≈ 0.35 m against the fix's 0.15 m, so most of the error is taken out;
    # the side walls, read each frame, hold the cross-track.
    assert reloc.offset[0] == pytest.approx(0.85 * lag, abs=0.06)
    assert abs(reloc.offset[1]) < 0.05


def test_a_side_wall_that_opens_as_the_camera_turns_fixes_nothing():
    from groundstation.control.relocalise import RelocaliseConfig, Relocaliser
    m = _hall_with_side_corridor()
    route = plan(m, "b", "a")
    reloc = Relocaliser(m, 1.0, RelocaliseConfig(mouths=True))
    for k in range(301):
        reloc.update(pose(k * 0.1 - 30.0, 0.0, t=k * 0.01), None)
    # Hovering at x = 0.9, the camera swings left 1° a frame: the wall gives way in the left
    # window as it would flying on, but nothing says where along the leg the drone is.
    for k in range(10):
        t = 3.1 + k * 0.04
        reloc.update(pose(0.9, 0.0, yaw=float(k), t=t), seen(1.41 if k < 5 else 2.0, 3.0, 1.41, t=t),
                     route.legs[0])
    assert reloc.mouth_fixes == 0


def test_a_reading_that_opens_where_the_map_shows_a_wall_fixes_nothing():
    # A plain hall: a far reading on the left (a stray, an open door) is nothing the map has.
    reloc = _fly_past_the_mouth(_hall(), 0.3, open_from=1.2)
    assert reloc.mouth_fixes == 0 and abs(reloc.offset[0]) < 1e-9


def test_a_person_seen_near_is_remembered_where_they_stood():
    from groundstation.control.person_memory import PersonMemory
    mem = PersonMemory(keep_s=3.0, near_m=2.0, radius=0.25, keep_m=0.8)
    # 0.7 m dead ahead of the camera (3 cm ahead of the drone at the origin, facing +x).
    first = replace(seen(3.0, 0.7, 3.0, t=0.0), people=(False, True, False),
                    people_at=((0.7, 0.0),))
    mem.see(first, pose(0.0, 0.0, t=0.0))
    assert [(round(p.x, 2), round(p.y, 2)) for p in mem.people] == [(0.98, 0.0)]
    # Lost by the detector and read far: still there, and nearer after 0.3 m of flight.
    later = seen(3.0, 1.9, 3.0, t=0.5)
    mem.see(later, pose(0.3, 0.0, t=0.5))
    d = mem(later, pose(0.3, 0.0, t=0.5))
    # (The side windows overlap the middle of the picture: they see them too.)
    assert d.as_tuple() == pytest.approx((0.4, 0.4, 0.4), abs=0.01) and not any(d.people)
    # Turned 60° left: out of the centre window, at the edge of the right one.
    turned = mem(later, pose(0.3, 0.0, yaw=60.0, t=0.5))
    assert turned.centre == 1.9 and turned.left == 3.0
    assert turned.right == pytest.approx(0.48, abs=0.01)
    # Out of view (the drone turned away), it still keeps the drone from sliding into them:
    # facing +y, a velocity toward +x loses what closes on them; moving away is untouched.
    assert mem.keep_out(0.3, 0.2, pose(0.3, 0.0, yaw=90.0)) == pytest.approx((0.0, 0.2))
    assert mem.keep_out(-0.3, 0.2, pose(0.3, 0.0, yaw=90.0)) == (-0.3, 0.2)
    # In view, the readings carry them and the arbiter steers: no keep-out there.
    assert mem.keep_out(0.3, 0.0, pose(0.3, 0.0)) == (0.3, 0.0)
    # Forgotten 3 s after the last sighting; far people and non-people are not remembered.
    mem.see(seen(3.0, 3.0, 3.0, t=3.1), pose(0.3, 0.0, t=3.1))
    assert mem.people == []
    mem.see(replace(seen(3.0, 2.5, 3.0, t=4.0), people_at=((2.5, 0.0),)), pose(0.0, 0.0))
    mem.see(seen(3.0, 0.5, 3.0, t=4.1), pose(0.0, 0.0))
    assert mem.people == []


def test_two_people_side_by_side_are_both_remembered():
    from groundstation.control.person_memory import PersonMemory
    mem = PersonMemory()
    d = replace(seen(1.0, 1.0, 3.0, t=0.0), people_at=((1.0, math.radians(20)),
                                                       (1.0, math.radians(45))))
    mem.see(d, pose(0.0, 0.0))
    assert len(mem.people) == 2
    # The same person seen again a little further on moves; the other stays.
    mem.see(replace(d, t=0.1, people_at=((1.05, math.radians(20)),)), pose(0.0, 0.0, t=0.1))
    assert len(mem.people) == 2 and max(p.t for p in mem.people) == 0.1


def test_nothing_carries_the_drone_forward_in_the_danger_zone():
    m = _hall()
    # Turned 90° off the leg (as at a corner) and 0.3 m right of its line: the cross-track
    # term pulls it left, which is straight ahead of the camera.
    for d, forward in ((seen(3, 3, 3), True), (seen(3, 0.4, 3), False)):
        ctrl = FlightController(plan(m, "b", "a"))
        cmd = ctrl.step(pose(3.0, -0.3, yaw=90.0), d, 0.0)
        assert cmd.vx > 0.3 if forward else cmd.vx <= 0.0


@pytest.mark.parametrize("y,switched", [(0.0, True), (0.4, False)])
def test_a_chosen_side_is_not_switched_for_the_wall_at_the_edge_of_the_room(y, switched):
    # _hall is 2 m wide: 0.4 m of room either side of the centre line. Moved all the way to
    # the chosen (left) side, the left window reads the wall it moved to.
    ctrl = FlightController(plan(_hall(), "b", "a"))
    assert ctrl.step(pose(3.0, y, t=0.0), seen(1.6, 1.0, 1.3, t=0.0), 0.0).decision.side == 1.0
    sides = [ctrl.step(pose(3.0, y, t=t), seen(0.6, 1.0, 1.3, t=t), t).decision.side
             for t in (0.1, 0.3, 0.5, 0.7, 0.9)]
    assert (sides[-1] == -1.0) == switched


def _hall_with(box, height):
    from groundstation.maps import parse_map
    return parse_map({"name": "hall", "cruise_height": 1.0, "ceiling": 2.5,
                      "places": [{"id": "a", "xy": [0.0, 0.0]}, {"id": "b", "xy": [6.0, 0.0]}],
                      "corridors": [{"between": ["a", "b"], "width": 2.0}],
                      "obstacles": [{"box": {"min": box[0], "max": box[1]}, "height": height}]})


def test_the_maps_own_boxes_are_put_into_the_readings():
    from groundstation.control.map_obstacles import MapObstacles
    m = _hall_with(((3.0, -0.9), (3.5, -0.3)), 1.4)  # a cabinet at the right wall
    known = MapObstacles(m, 1.0)
    left, centre, right = known.ranges(pose(2.0, 0.0))
    # The camera, 3 cm ahead, is 0.97 m from the box's face, which starts 0.3 m to the right:
    # rays 17.2° right and more meet it, 0.97 / cos 17.2° = 1.02 m away and further; the
    # centre window's edge ray (26.6°) at 1.08 m.
    assert left == math.inf
    assert 1.01 < centre < 1.09 and 1.01 < right < 1.09
    # A blind reading is handed on with the box in it: the drone slows for what the map shows.
    ctrl = FlightController(plan(m, "b", "a"), known=known)
    assert ctrl.step(pose(2.0, 0.0), seen(3, 3, 3), 0.0).decision.zone == DECISION
    assert ctrl.step(pose(2.0, 0.0, yaw=180.0), seen(3, 3, 3), 0.1).decision.zone == SAFE  # behind
    low = MapObstacles(_hall_with(((3.0, -0.9), (3.5, -0.3)), 0.8), 1.0)  # below the flight
    assert low.ranges(pose(2.0, 0.0)) == (math.inf, math.inf, math.inf)


def test_the_progress_line_names_what_the_drone_acted_on_where_it_was_not_what_it_read():
    from groundstation.control.map_obstacles import MapObstacles
    from groundstation.mission import progress_line
    m = _hall_with(((3.0, -0.9), (3.5, -0.3)), 1.4)  # a cabinet at the right wall
    route = plan(m, "b", "a")
    ctrl = FlightController(route, known=MapObstacles(m, 1.0))
    read = seen(3, 3, 3)
    cmd = ctrl.step(pose(2.0, 0.0), read, 0.0)
    assert cmd.acted_on.right < 1.1 and cmd.acted_on.left == 3.0  # the box put in
    line = progress_line(1.0, cmd, route, read, 4.0, "oracle")
    assert "L  3.0 C  3.0 R  3.0 m (oracle)  acting on L  3.0 C  1.0 R  1.0 m  decision" in line
    # Facing away from the box the readings are what decided: said once.
    cmd = ctrl.step(pose(2.0, 0.0, yaw=180.0), read, 0.1)
    assert "acting on" not in progress_line(1.1, cmd, route, read, 4.0, "oracle")


def test_no_velocity_closes_on_a_map_box_beside_the_drone_out_of_view():
    from groundstation.control.map_obstacles import MapObstacles
    m = _hall_with(((3.0, -0.9), (3.5, -0.3)), 1.4)  # a cabinet at the right wall
    known = MapObstacles(m, 1.0, keep_gain=1.0)
    # Past it, facing back down the hall (-x) and 0.2 m from its corner (3.0, -0.3), which
    # is behind and beside the camera: sliding right (-y) toward the line is cut, along
    # the hall and away from it is kept.
    wx, wy = known.keep_out(-0.3, -0.3, pose(2.9, -0.1, yaw=180.0))
    ux, uy = 0.1 / math.hypot(0.1, 0.2), -0.2 / math.hypot(0.1, 0.2)  # toward the corner
    gap = math.hypot(0.1, 0.2)
    assert wx * ux + wy * uy == pytest.approx(gap - 0.2, abs=1e-9)  # 1/s × (gap - 0.2 m)
    assert -wx * uy + wy * ux == pytest.approx(0.3 * uy - 0.3 * ux)  # the rest is kept
    assert known.keep_out(-0.3, 0.2, pose(2.9, -0.1, yaw=180.0)) == (-0.3, 0.2)
    assert known.keep_out(-0.3, -0.3, pose(2.0, 0.6, yaw=180.0)) == (-0.3, -0.3)  # far off
    # At 0.2 m from its face nothing may close on it.
    assert known.keep_out(0.0, -0.3, pose(3.2, -0.1))[1] == pytest.approx(0.0, abs=1e-9)
    # In flight, 0.05 m right of its line (flying -x) and 0.15 m beside a box's face that
    # reaches to 0.1 m of the line: the pull back toward the line closes on the face
    # without the map's box, not with it.
    wide = _hall_with(((3.0, -0.9), (3.5, -0.1)), 1.4)

    def closing(known):
        ctrl = FlightController(plan(wide, "a", "b"), known=known)
        cmd = ctrl.step(pose(3.2, 0.05, yaw=180.0), seen(3, 3, 3), 0.0)
        return cmd.vy  # (body → map at yaw 180°: +vy toward -y, the face)
    assert closing(None) > 0.02
    assert closing(MapObstacles(wide, 1.0)) > 0.02  # (off by default)
    assert closing(MapObstacles(wide, 1.0, keep_gain=1.0)) == pytest.approx(0.0, abs=1e-9)


def test_the_correction_spread_tells_a_failing_estimate_from_a_drifting_one():
    from groundstation.control.relocalise import Relocaliser
    m = _hall()
    leg = plan(m, "b", "a").legs[0]
    # Truly on the centre line. Drifting: the estimate 0.3 m off, steadily. Failing: thrown
    # 0.4 m one way, then the other, each after many metres of (believed) flight. (The
    # supervisor's threshold is held to in test_safety's flow-drift row.)
    for offsets, fails in (([0.3, 0.3, 0.3], False), ([0.4, -0.4, 0.4], True)):
        reloc, t = Relocaliser(m, 1.0), 0.0
        for y in offsets:
            for k in range(40):  # 20 m of estimated flight, no reading
                t += 0.01
                reloc.update(pose(2.0 + 0.5 * (k % 2), y, t=t), None)
            for k in range(10):
                t += 0.1
                reloc.update(pose(2.5, y, t=t), seen(1.41, 3.0, 1.41, t=t), leg)
        assert reloc.spread(t, 5.0) > 0.6 if fails else reloc.spread(t, 5.0) < 0.3
    assert reloc.spread(t + 10.0, 5.0) == 0.0  # forgotten after the window


def test_a_face_that_grows_fast_is_near_whatever_it_looks_like():
    from groundstation.control.closing import ClosingMemory
    # Creeping at 0.15 m/s toward a face NSIDORA reads at 0.8 m from 1 m in; it grows at
    # 0.15 / d per second in the picture, measured on one frame in three. The drone stops
    # (danger) 0.45 m short of it, not on it, and stays stopped between the measurements.
    m = load_map("maps/lab.yaml")
    c = FlightController(plan(m, "room235"), closing=ClosingMemory())
    zones = []
    for k in range(120):  # (the drone's own commands are not flown: it is carried in)
        t, x = k * 0.07, 5.0 + 0.15 * 0.07 * k
        true = 6.0 - x
        grows = 0.15 / true if k % 3 == 0 and true > 0 else None
        cmd = c.step(Pose(t, x, 0.0, 1.0, 0.0, 0.15, 0.0, 0),
                     replace(seen(3, 0.8, 3, t), expansion=grows), t)
        zones.append((true, cmd.decision.zone))
    assert all(z == DANGER for true, z in zones if 0 < true < 0.42)
    # Hovering, growth says nothing about distance (a walker's, or noise): the reading stands.
    mem = ClosingMemory()
    out = mem(replace(seen(3, 0.8, 3, 0.0), expansion=0.5), pose(5.0, 0.0))
    assert out.centre == pytest.approx(0.8)


def test_a_side_is_not_carried_onto_the_next_leg_nor_chosen_facing_away_from_it():
    # Lab to room235: east along the corridor, then north at the junction (14, 0).
    c = controller()
    t = 0.0
    for _ in range(5):  # the end wall ahead, more room on the left: left chosen on this leg
        c.step(pose(13.5, 0.0), seen(2.0, 1.0, 0.8, t), t)
        t += 0.05
    assert c.arbiter.side == 1.0
    for _ in range(5):  # round the corner, still facing east: its left is the leg's behind
        cmd = c.step(pose(14.0, 0.1, yaw=0.0), seen(2.0, 1.0, 0.8, t), t)
        t += 0.05
        assert cmd.progress.leg == 3 and c.arbiter.side == 0.0 and cmd.decision.side == 0.0
    cmd = c.step(pose(14.0, 0.1, yaw=90.0), seen(0.8, 1.0, 2.0, t), t)  # facing north now
    assert c.arbiter.side == -1.0 and cmd.decision.side == -1.0


def test_a_side_holds_straight_on_past_a_place():
    # Office, reception → a01 → a02, east along y = 0: at a01 the route goes straight on, and
    # a side chosen beside a walker before it still holds after it.
    route = plan(load_map("maps/office.yaml"), "a02", "reception")
    assert [(leg.start.id, leg.end.id) for leg in route.legs] == [("reception", "a01"),
                                                                   ("a01", "a02")]
    c = FlightController(route)
    t = 0.0
    for x in (3.0, 3.2, 3.4):  # a walker ahead-right: left chosen
        c.step(pose(x, 0.0), seen(2.0, 1.0, 0.8, t), t)
        t += 0.05
    assert c.arbiter.side == 1.0
    cmd = c.step(pose(4.0, 0.3), seen(0.9, 1.0, 1.2, t), t)  # past a01, reading the other way
    assert cmd.progress.leg == 1 and c.arbiter.side == 1.0
