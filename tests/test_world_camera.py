"""The MuJoCo world built from a map, the simulated FPV camera and the OpenCV capture path."""
import asyncio
import math

import cv2
import numpy as np
import pytest

from groundstation.camera import CaptureCamera, parse_source
from groundstation.errors import CameraError
from dataclasses import replace

from groundstation.maps import Obstacle, load_map, parse_map
from groundstation.sim import SimCrazyflie
from groundstation.sim.camera import Artefacts, SimCamera
from groundstation.sim.people import Appearance, Walker
from groundstation.sim.world import DRONE_RADIUS, KEEP_CLEAR_M, CameraSpec, MapWorld, wall_segments

# A straight corridor along x: free for y in [-1, 1], x in [-1, 11]; a box on its right side.
BOX = {"min": [6.0, -1.0], "max": [6.6, -0.3]}


def corridor(obstacles=(), people=()):
    return parse_map({
        "name": "straight", "cruise_height": 1.0,
        "places": [{"id": "a", "xy": [0, 0]}, {"id": "b", "xy": [10, 0]}],
        "corridors": [{"between": ["a", "b"], "width": 2.0}],
        "obstacles": [{"box": b, "height": 1.5} for b in obstacles],
        "people": [{"path": p, "speed": 1.0} for p in people]}, "straight")


def ray_to_scene(x, y, angle, boxes):
    """Independent 2D ray caster for the straight corridor: walls at y = ±1 and x = -1, 11,
    and axis-aligned boxes (slab method)."""
    dx, dy = math.cos(angle), math.sin(angle)
    hits = []
    if dy > 1e-9:
        hits.append((1 - y) / dy)
    if dy < -1e-9:
        hits.append((-1 - y) / dy)
    if dx > 1e-9:
        hits.append((11 - x) / dx)
    if dx < -1e-9:
        hits.append((-1 - x) / dx)
    for (x0, y0), (x1, y1) in boxes:
        lo, hi = -math.inf, math.inf
        for p, d, a, b in ((x, dx, x0, x1), (y, dy, y0, y1)):
            if abs(d) < 1e-12:
                if not a <= p <= b:
                    lo, hi = math.inf, -math.inf
                continue
            t0, t1 = sorted(((a - p) / d, (b - p) / d))
            lo, hi = max(lo, t0), min(hi, t1)
        if lo <= hi and hi > 0:
            hits.append(max(lo, 0.0))
    return min(hits)


def test_walls_enclose_exactly_the_free_space():
    m = load_map("maps/lab.yaml")
    walls = wall_segments(m)
    assert walls
    for a, b, out in walls:
        for u in (0.1, 0.5, 0.9):
            p = a + (b - a) * u
            inside, outside = p - out * 0.03, p + out * 0.03
            assert m.is_free(*inside), (a, b)
            assert not m.is_free(*outside), (a, b)
    # The corner where the side corridor to room235 leaves the main one is open.
    w = MapWorld(m, seed=0, people=[])
    # at the junction, looking north up the side corridor
    assert w.along(14.0, 0.0, 1.0, 90.0) > 5.0
    assert w.along(14.0, 0.0, 1.0, 0.0) == pytest.approx(26.0 + 1.0 - 14.0, abs=0.01)  # east to the stairs' end wall
    assert w.along(14.0, 0.0, 1.0, 180.0) == pytest.approx(14.0 + 1.25, abs=0.01)  # west to the dock room's wall
    r = w.ranges(14.0, 0.0, 1.0, 90.0)
    assert r["back"] == pytest.approx(1.0, abs=0.01)  # the main corridor's south wall
    assert r["up"] == pytest.approx(m.ceiling - 1.0, abs=0.01)
    # Offices have doors on the corridor (3 cm out of the wall); junctions do not.
    beside = w.ranges(4.0, 0.0, 1.0, 0.0)  # room231's door
    assert sorted((beside["left"], beside["right"])) == pytest.approx([0.97, 1.0], abs=0.005)
    assert beside["right"] == pytest.approx(0.97, abs=0.005)  # on the south wall
    assert "a door" in w.collision(4.0, -0.97 + DRONE_RADIUS - 0.01, 1.0)


def test_ranges_are_exact_distances_to_the_geometry():
    w = MapWorld(corridor(), seed=0)
    r = w.ranges(3.0, 0.25, 1.0, 0.0)
    assert r["left"] == pytest.approx(0.75, abs=1e-3)  # square to a wall: the cone's nearest
    assert r["right"] == pytest.approx(1.25, abs=1e-3)
    assert w.along(3.0, 0.25, 1.0, 0.0) == pytest.approx(8.0, abs=1e-3)
    assert w.along(3.0, 0.25, 1.0, 180.0) == pytest.approx(4.0, abs=1e-3)
    # Along the corridor each cone's edge meets the nearer side wall first (the 2D caster).
    edge = math.radians(13.5)
    assert r["front"] == pytest.approx(ray_to_scene(3.0, 0.25, edge, []), abs=1e-3)
    assert r["back"] == pytest.approx(ray_to_scene(3.0, 0.25, math.pi - edge, []), abs=1e-3)


def test_a_multiranger_sensor_sees_a_corner_in_its_cone_off_the_axis():
    """A VL53L1x sees across 27°: a box corner 9° off the front sensor's axis is read,
    where one ray along the axis would pass it (seed 0 mission 42 slid into one)."""
    box = ((4.0, -1.0), (4.6, -0.3))
    w = MapWorld(corridor([{"min": list(box[0]), "max": list(box[1])}]), seed=0)

    def cone(heading):
        return min(ray_to_scene(3.0, 0.0, math.radians(heading + a), [box])
                   for a in np.linspace(-13.5, 13.5, 5))
    for heading, sees_the_box in ((10.0, False), (-8.0, True)):  # the corner at -16.7°
        front = w.ranges(3.0, 0.0, 1.0, heading)["front"]
        assert w.along(3.0, 0.0, 1.0, heading) > 5.0  # the axis passes the box
        assert front == pytest.approx(cone(heading), abs=1e-3)
        assert (front < 1.2) == sees_the_box, front


@pytest.mark.parametrize("pose", [(2.0, 0.0, 0.0), (4.5, 0.4, -10.0), (5.0, -0.5, 25.0),
                                  (8.0, 0.2, 180.0)])
def test_window_labels_agree_with_an_independent_ray_caster(pose):
    x, y, yaw = pose
    cam = CameraSpec()
    w = MapWorld(corridor([BOX]), seed=0, camera=cam)
    got = w.window_distances(x, y, 1.0, yaw)
    cx, cy = x + cam.forward * math.cos(math.radians(yaw)), y + cam.forward * math.sin(math.radians(yaw))
    boxes = [(tuple(BOX["min"]), tuple(BOX["max"]))]
    dist = np.array([ray_to_scene(cx, cy, math.radians(yaw) + a, boxes) for a in cam.column_angles()])
    n = len(dist)
    want = (dist[:n // 2].min(), dist[n // 4:3 * n // 4].min(), dist[n // 2:].min())
    assert got == pytest.approx(want, abs=0.005)
    columns = w.column_distances(x, y, 1.0, yaw)  # eighths of the picture, left to right
    assert columns == pytest.approx(dist.reshape(8, -1).min(axis=1), abs=0.005)


def test_box_in_view_shows_where_the_labels_say():
    """Rendered pixels and ray labels come from the same geometry: the columns where a box
    changes the picture are the columns where it changes the ray distances."""
    cam = CameraSpec()
    with_box, without = MapWorld(corridor([BOX]), seed=3), MapWorld(corridor(), seed=3)
    pose = (4.5, 0.0, 1.0, 0.0)
    diff = np.abs(with_box.render(*pose).astype(int) - without.render(*pose).astype(int)).sum(axis=(0, 2))
    changed_px = diff > 200
    angles = cam.column_angles(step=1)
    blocked = np.array([ray_to_scene(4.53, 0.0, a, [(tuple(BOX["min"]), tuple(BOX["max"]))])
                        < ray_to_scene(4.53, 0.0, a, []) - 1e-6 for a in angles])
    assert blocked.sum() > 10  # the box is in view, on the right
    assert blocked[:128].sum() == 0
    agree = (changed_px == blocked).mean()
    assert agree > 0.95
    centre = with_box.window_distances(*pose)[1]
    assert centre < without.window_distances(*pose)[1]
    assert centre == pytest.approx(1.5 / math.cos(math.radians(11.3)), abs=0.05)  # the box's face


def test_frames_are_well_formed_and_vary_with_the_seed():
    m = load_map("maps/lab.yaml")
    frames = [MapWorld(m, seed=s).render(2.0, 0.0, 1.0, 0.0) for s in range(4)]
    for f in frames:
        assert f.shape == (160, 256, 3) and f.dtype == np.uint8
        assert 25 < f.mean() < 235  # lit, not blank
    means = [f.reshape(-1, 3).mean(axis=0) for f in frames]
    assert min(np.abs(a - b).sum() for i, a in enumerate(means) for b in means[i + 1:]) > 3.0


def test_collisions_name_what_was_hit():
    w = MapWorld(corridor([BOX]), seed=0)
    assert w.collision(3.0, 0.0, 1.0) is None
    assert "obstacle" in w.collision(6.3, -0.6, 1.0)
    assert w.collision(6.3, -0.6, 1.6) is None  # above the 1.5 m box
    assert "wall" in w.collision(3.0, 1.0 - DRONE_RADIUS + 0.01, 1.0)
    assert w.collision(3.0, 1.0 - DRONE_RADIUS - 0.01, 1.0) is None
    assert "ceiling" in w.collision(3.0, 0.0, 2.59)


def test_people_walk_their_path_with_swinging_limbs_and_make_way():
    walker = Walker([[0, 0], [4, 0]], 1.0, Appearance.random(np.random.default_rng(0)))
    x, y, heading, phase = walker.at(1.0)
    assert (x, y, heading) == pytest.approx((1.0, 0.0, 0.0))
    x, y, heading, _ = walker.at(5.0)  # there and back: 1 m back from the far end
    assert (x, heading) == pytest.approx((3.0, math.pi))
    a, b = walker.joint_angles(math.pi / 2), walker.joint_angles(-math.pi / 2)
    assert a["hip_l"] == pytest.approx(-b["hip_l"]) and a["hip_l"] != 0
    assert a["shoulder_l"] == pytest.approx(-a["hip_l"] * 0.35 / 0.45)  # arms swing against legs

    w = MapWorld(corridor(people=[[[1, 0], [9, 0]]]), seed=0)
    w.walkers[0].travelled = 1.0  # at x = 2 walking east
    closest, widest = math.inf, 0.0
    for k in range(1, 400):  # a drone hovering in their way
        w.collision(4.2, 0.0, 1.0)
        w.advance_to(k * 0.02)
        px, py, _ = w.people_states()[0]
        closest, widest = min(closest, math.hypot(px - 4.2, py)), max(widest, abs(py))
    assert widest >= 0.5  # stepped aside...
    assert closest > DRONE_RADIUS + 0.32  # ...and kept clear of the drone (shoulders + arms)
    assert w.people_states()[0][0] > 4.2 or w.walkers[0].waited == 0  # and went on


# A walker's path that turns where the drone hovers, just past the turn.
ZIGZAG, PAST_THE_TURN = [[1, -0.6], [4, -0.6], [4, 0.6], [9, 0.6]], (4.1, 0.75)


def test_people_keep_clear_of_the_drone_where_their_path_turns():
    """A path that turns at the drone's spot has it behind the walker in the path's frame,
    so the rules that look ahead along it never apply; keeping clear still does (office
    follow walk 2005: a walker passed 0.35 m from the climbing drone, and their arm hit it)."""
    w = MapWorld(corridor(people=[ZIGZAG]), seed=0)
    closest = math.inf
    for k in range(1, 600):  # 12 s
        w.collision(*PAST_THE_TURN, 1.0)
        w.advance_to(k * 0.02)
        px, py, _ = w.people_states()[0]
        closest = min(closest, math.dist((px, py), PAST_THE_TURN))
    assert KEEP_CLEAR_M > DRONE_RADIUS + 0.32  # shoulders and arms miss the drone
    assert closest >= KEEP_CLEAR_M  # without the rule: 0.35 m
    w.close()


def test_people_step_back_from_a_drone_that_comes_at_them():
    """Someone who stopped for the drone steps back as it drifts at them (office follow
    walk 1103, missions 0 and 32 of seed 1: a drone backing or drifting into a person who
    stood)."""
    w = MapWorld(corridor(people=[ZIGZAG]), seed=0)
    walker, drone, t, gap = w.walkers[0], list(PAST_THE_TURN), 0.0, math.inf
    while not (walker.waited > 0.2 and gap < 0.5) and t < 10:  # held by the drone past the turn
        t += 0.02
        w.collision(*drone, 1.0)
        w.advance_to(t)
        px, py, _ = w.people_states()[0]
        gap = math.hypot(px - drone[0], py - drone[1])
    held = walker.travelled
    toward = np.array([px - drone[0], py - drone[1]]) / gap
    closest = math.inf
    for _ in range(75):  # 1.5 s at 0.25 m/s straight at them: 0.375 m
        t += 0.02
        drone = [drone[0] + 0.005 * toward[0], drone[1] + 0.005 * toward[1]]
        w.collision(*drone, 1.0)
        w.advance_to(t)
        px, py, _ = w.people_states()[0]
        closest = min(closest, math.hypot(px - drone[0], py - drone[1]))
    assert gap < 0.5 and walker.travelled < held - 0.2  # stepped back the way they came
    assert closest > KEEP_CLEAR_M - 0.02 > DRONE_RADIUS + 0.32  # and were never touched
    w.close()


def test_people_pass_each_other_side_by_side_not_through():
    face_to_face = [([1, 0], [9, 0]), ([9, 0], [1, 0])], (1.0, 1.0)
    overtaking = [([1, 0], [9, 0]), ([1, 0], [9, 0])], (1.2, 0.6)
    for paths, speeds in (face_to_face, overtaking):
        w = MapWorld(corridor(people=[list(p) for p in paths]), seed=0)
        for walker, v, start in zip(w.walkers, speeds, (0.0, 2.0)):
            walker.speed, walker.travelled = v, start
        least = math.inf
        for k in range(1, 250):  # 5 s: they meet (or catch up) and go on
            w.advance_to(k * 0.02)
            (ax, ay, _), (bx, by, _) = w.people_states()
            least = min(least, math.hypot(ax - bx, ay - by))
        assert least > 0.45, paths  # shoulders apart (they met on one line)
        assert w.people_states()[0][0] > 5.5  # and nobody stopped for it


def test_face_and_back_of_a_person_look_different():
    w = MapWorld(corridor(people=[[[4, 0], [4.001, 0]]]), seed=5)
    w.walkers[0].speed = 0.0
    w.advance_to(0.0)
    w.data.mocap_quat[w._walker_mocap[0]] = (1, 0, 0, 0)  # back to the camera
    facing_away = w.render(2.5, 0.0, 1.6, 0.0)
    w.data.mocap_quat[w._walker_mocap[0]] = (0, 0, 0, 1)  # turned to face it
    facing = w.render(2.5, 0.0, 1.6, 0.0)
    head = (slice(55, 82), slice(112, 144))  # the head, 1.5 m ahead at eye height
    assert np.abs(facing[head].astype(int) - facing_away[head].astype(int)).mean() > 8.0


def test_artefacts_are_seeded_and_off_when_asked():
    img = np.full((160, 256, 3), 128, np.uint8)
    a = Artefacts(dropout=1.0)
    one = a.apply(img, np.random.default_rng(1))
    again = a.apply(img, np.random.default_rng(1))
    assert np.array_equal(one, again)
    assert not np.array_equal(one, img)
    assert np.array_equal(Artefacts.none().apply(img, np.random.default_rng(1)), img)
    assert not Artefacts(black=1.0).apply(img, np.random.default_rng(1)).any()


def test_sim_camera_frames_carry_the_exact_labels_of_their_pose():
    m = corridor([BOX])
    world = MapWorld(m, seed=2)
    sim = SimCrazyflie(seed=2, start=(4.0, 0.1, 1.0, 5.0), world=world)
    cam = SimCamera(world, sim, artefacts=Artefacts.none())
    image, truth, took = cam.capture()
    assert image.shape == (160, 256, 3) and took > 0
    assert truth.as_tuple() == pytest.approx(world.window_distances(4.0, 0.1, 1.0, 5.0))
    noisy, _, _ = SimCamera(world, sim, artefacts=Artefacts(), seed=1).capture()
    assert 1.0 < np.abs(noisy.astype(int) - image.astype(int)).mean() < 30.0
    world.close()


def _write_video(path, frames, fps=30.0):
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (64, 48))
    assert out.isOpened()
    for f in frames:
        out.write(f)
    out.release()


def _read_all(source, **kw):
    async def main():
        cam = CaptureCamera(source, **kw)
        await cam.start()
        got, seen = [], 0
        try:
            while True:
                try:
                    frame = await asyncio.wait_for(cam.frames.next(seen), 1.0)
                except TimeoutError:
                    break
                seen = cam.frames.version
                got.append(frame)
        finally:
            health = cam.health(asyncio.get_running_loop().time())
            await cam.close()
        return got, health
    return asyncio.run(main())


def test_capture_reads_a_video_file_in_order_with_timestamps(tmp_path):
    path = tmp_path / "flight.avi"
    _write_video(path, [np.full((48, 64, 3), 10 * i, np.uint8) for i in range(20)], fps=60.0)
    frames, health = _read_all(str(path))
    assert len(frames) >= 15  # paced at the file's rate, a reader keeps up
    assert [f.seq for f in frames] == sorted(f.seq for f in frames)
    assert all(b.t > a.t for a, b in zip(frames, frames[1:]))
    brightness = [float(f.image.mean()) for f in frames]
    assert brightness == sorted(brightness) and brightness[-1] > 150
    assert frames[0].image.shape == (48, 64, 3) and frames[0].truth is None
    assert health.ended and health.frames == 20 and health.frozen_since is None


def test_capture_detects_a_frozen_picture(tmp_path):
    path = tmp_path / "frozen.avi"
    moving = [np.full((48, 64, 3), 10 * i, np.uint8) for i in range(5)]
    _write_video(path, moving + [moving[-1]] * 10, fps=60.0)
    frames, health = _read_all(str(path))
    assert health.frozen_since is not None
    assert health.frozen_since == pytest.approx(frames[4].t, abs=0.05)


def test_capture_that_does_not_open_says_so(tmp_path):
    with pytest.raises(CameraError, match="cannot open camera"):
        _read_all(str(tmp_path / "missing.avi"))
    assert parse_source("0") == 0 and parse_source(" /dev/video2 ") == "/dev/video2"


def test_a_wall_close_in_front_is_drawn_where_the_rays_find_it():
    """The clipping planes are metres from the camera, not fractions of the building's size:
    in a long building (extent ~30 m) a wall 0.17 m ahead still fills the view, at the depth
    the labels give (a 0.01 × extent near plane once let the camera see through it)."""
    import mujoco
    long = parse_map({
        "name": "long", "cruise_height": 1.0,
        "places": [{"id": "a", "xy": [0, 0]}, {"id": "b", "xy": [60, 0]}],
        "corridors": [{"between": ["a", "b"], "width": 2.0}]}, "long")
    world = MapWorld(long, seed=1)
    assert world.model.stat.extent > 20
    renderer = mujoco.Renderer(world.model, world.camera.height, world.camera.width)
    renderer.enable_depth_rendering()
    for x in (60.8, 59.0):  # 0.17 m and 1.97 m from the end wall at x = 61
        world._place_drone(x, 0.0, 1.0)
        mujoco.mj_camlight(world.model, world.data)
        renderer.update_scene(world.data, camera="fpv")
        depth = renderer.render()
        label = world.window_distances(x, 0.0, 1.0, 0.0)[1]
        centre = depth[75:85, 123:133]
        assert label == pytest.approx(61 - x - world.camera.forward, abs=0.01)
        assert np.abs(centre - label).max() < 0.02
    renderer.close()
    picture = world.render(60.8, 0.0, 1.0, 0.0).astype(float)
    assert picture.reshape(-1, 3).std(axis=0).max() < 25  # one wall, no corridor beyond


def test_textures_have_the_real_size_of_what_they_show():
    """A wall that fills the view gives its distance away only by the size of its texture, so
    each material repeats at the size of what it draws: a brick course is 75 mm (± 7 %)."""
    from groundstation.sim import looks
    for seed in range(20):
        img, metres = looks.brick(np.random.default_rng(seed))
        edges = np.abs(np.diff(img.mean(axis=(1, 2))))  # the mortar lines, row by row
        courses = int(np.argmax(np.abs(np.fft.rfft(edges - edges.mean()))[2:30])) + 2
        assert metres / courses == pytest.approx(0.075, rel=0.08)
        for maker, lo, hi in ((looks.tiles, 0.28, 5.1), (looks.wood, 0.47, 1.61),
                              (looks.paint, 0.9, 1.1), (looks.panels, 1.16, 1.24)):
            assert lo <= maker(np.random.default_rng(seed))[1] <= hi



@pytest.mark.parametrize("top, seen", [(0.99, True), (1.025, True), (0.95, False)])
def test_labels_see_a_box_the_drones_body_would_meet_below_the_cameras_row(top, seen):
    """A box whose top is under the camera (1.0 m + 1.5 cm) but above the body's underside
    (0.98 m) is flown into: the labels must read it; a box well under the body must not."""
    m = replace(corridor(), obstacles=[Obstacle((6.0, -0.4), (6.6, 0.4), top)])
    ahead = MapWorld(m, seed=0).window_distances(4.0, 0.0, 1.0, 0.0)[1]
    without = MapWorld(corridor(), seed=0).window_distances(4.0, 0.0, 1.0, 0.0)[1]
    face = 6.0 - 4.0 - CameraSpec().forward
    assert ahead == pytest.approx(face if seen else without, abs=0.01)
    assert without > face + 0.2


def test_a_person_off_their_path_turns_round_at_its_end_on_the_same_side():
    from groundstation.sim.people import Appearance, Walker

    w = Walker([(0.0, 0.0), (4.0, 0.0)], 1.0, Appearance.random(np.random.default_rng(0)))
    w.aside = 0.5  # stepped to their left (north, walking east)
    w.walk_on(3.9)
    x0, y0, _, _ = w.where()
    w.walk_on(0.2)  # past the end: now walking west, still north of the path
    x1, y1, _, _ = w.where()
    assert math.dist((x0, y0), (x1, y1)) < 0.25 and y1 == pytest.approx(0.5)


def test_a_person_off_their_path_walks_round_its_corners_without_a_jump():
    from groundstation.sim.people import Appearance, Walker

    # The office walker's path: east, then a right-angle turn north (eval missions 51, 99).
    w = Walker([(2.0, 0.0), (20.0, 0.0), (20.0, 6.0)], 1.0,
               Appearance.random(np.random.default_rng(0)))
    w.aside = -0.55  # stepped to their right (south, walking east)
    w.walk_on(15.0)
    assert w.where()[:2] == pytest.approx((17.0, -0.55))
    steps = []
    for _ in range(700):  # 7 m in 1 cm steps: round the corner, then back round it
        before = w.where()[:2]
        w.walk_on(0.01)
        steps.append(math.dist(before, w.where()[:2]))
    assert max(steps) < 0.03  # a walker's 1 cm, give or take the turn; not 0.8 m at once
    x, y, _, _ = w.where()
    assert (x, y) == pytest.approx((20.55, 4.0))  # now right of the northward leg: east


def test_held_people_stand_until_released_then_walk_their_path():
    w = MapWorld(corridor(people=[[[1, 0], [9, 0]]]), seed=2)
    w.walkers[0].travelled = w.walkers[0].offset = 0.0
    w.hold_people()
    for k in range(1, 31):
        w.advance_to(0.1 * k)
    assert w.people_states()[0][:2] == pytest.approx((1.0, 0.0), abs=0.05)  # 3 s: still there
    w.release_people(4.0)
    for k in range(31, 61):
        w.advance_to(0.1 * k)
    x, y, _ = w.people_states()[0]
    assert x == pytest.approx(1.0 + 2.0, abs=0.2) and abs(y) < 0.1  # walked from t = 4 s on
    w.release_people(100.0)  # released people are not held again by a later release
    w.advance_to(6.5)
    assert w.people_states()[0][0] > x


def test_sim_serve_holds_the_map_people_only_with_a_map(capsys):
    from groundstation import cli
    assert cli.main(["sim", "serve", "--people-wait", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--people-wait needs --map" in err[0]


def test_people_held_until_take_off_set_off_that_long_after_it():
    w = MapWorld(corridor(people=[[[1, 0], [9, 0]]]), seed=2)
    w.walkers[0].travelled = w.walkers[0].offset = 0.0
    w.drone_starts_at(-0.5, 0.0)
    w.hold_people(after_takeoff_s=1.0)
    x0 = w.people_states()[0][0]  # 2 m from the drone (drone_starts_at moved them on)
    for k in range(1, 21):  # 2 s on the floor: nobody moves
        w.advance_to(0.1 * k)
    assert w.people_states()[0][0] == pytest.approx(x0, abs=0.05)
    w.collision(-0.5, 0.0, 0.5)  # the drone is up at t = 2 s
    for k in range(21, 41):
        w.advance_to(0.1 * k)
    assert w.people_states()[0][0] == pytest.approx(x0 + 1.0, abs=0.2)  # walking since 3 s
