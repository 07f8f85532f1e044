"""The simulated building, built in MuJoCo from a corridor map.

Walls are thin boxes along the boundary of the free space (the union of the map's corridor
and room rectangles): each rectangle edge is cut where other rectangles cross it, and a piece
becomes wall where the space just outside it is not free. Floor, ceiling, the map's obstacles
(plus any the caller adds) and the walking people complete the scene; textures and lights come
from :class:`~groundstation.sim.looks.Look` and vary with the seed.

MuJoCo does three jobs here, each the way its makers intend: ``mj_collision`` finds the drone
touching anything (a crash), ``mj_multiRay`` casts the exact ranges (Multi-ranger and the
camera windows' labels), and the offscreen renderer draws the FPV camera's view. The physics of
the drone is the Crazyflie simulator's; MuJoCo's model only holds where things are.
"""
from __future__ import annotations

import math
import os
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen, no display needed; must precede the import
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from ..maps import CorridorMap, Obstacle, clip_segment, free_rectangles  # noqa: E402
from ..perception.windows import COLUMNS, windows_of  # noqa: E402
from .looks import Look  # noqa: E402
from .people import Appearance, Walker, figure_xml  # noqa: E402

WALL_THICKNESS = 0.1  # m
DRONE_RADIUS = 0.07  # m: a Crazyflie 2.1 with propellers spans about 13 cm
DRONE_HALF_HEIGHT = 0.02
BODY_BAND_M = 0.03  # m above and below the drone's centre the labels look (its body: ±0.02)
AIRBORNE_Z = 0.3  # m: above this the drone counts as flying (for people held until take-off)
PEOPLE_UPDATE_S = 0.02  # people move in 20 ms steps (a 1.1 m/s walker moves 2 cm)
NO_HIT = math.inf
RANGER_RAYS = np.radians(np.linspace(-13.5, 13.5, 5))  # across a Multi-ranger sensor's cone
# How people make way for a drone ahead of them (m, m/s): within YIELD_* they step up to
# STEP_ASIDE off their path at SIDESTEP_SPEED; within WAIT_* they stop walking.
YIELD_AHEAD, YIELD_ASIDE, STEP_ASIDE, SIDESTEP_SPEED = 3.0, 0.9, 0.55, 0.5
WAIT_AHEAD, WAIT_ASIDE = 1.2, 0.55
KEEP_ASIDE_NEAR = 1.5  # m: a person stays off their path while the drone is this close
# Nobody walks or steps nearer the drone than this (centres, across the floor), whatever
# their path does: the rules above look ahead along the path's present heading, and a path
# that turns at the drone's spot has it behind them there (office follow walk 2005: a walker
# passed 0.35 m from the climbing drone and their arm hit it).
KEEP_CLEAR_M = 0.45  # shoulders and a swinging arm (0.32) and the drone (0.07), and a little
# People pass each other as people do: someone within PASS_AHEAD ahead and PASS_ASIDE across
# makes a walker step up to PASS_STEP off their path, away from them (keeping right when
# face to face). Without it two walkers met in one spot and one box hid both.
PASS_AHEAD, PASS_ASIDE, PASS_STEP = 2.0, 0.6, 0.5
PATIENCE_S = 4.0  # s a person waits for the drone before turning back
NEAR_CLIP_M, FAR_CLIP_M = 0.01, 60.0  # the camera's clipping planes, metres from it
MAX_LIGHTS = 6  # lamps lit per rendered frame, the nearest to the camera
GROUP_STATIC, GROUP_PEOPLE, GROUP_DRONE = 0, 1, 3
SEEN_BY_RAYS = np.array([1, 1, 0, 0, 0, 0], dtype=np.uint8)


@dataclass(frozen=True)
class PersonView:
    """A person as the camera sees them (the simulator's truth)."""
    index: int
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 pixels
    distance: float  # m, camera to the person's axis, on the ground
    heading: float  # rad, world frame, the way they walk
    visible: bool  # line of sight to the chest is clear
    xy: tuple[float, float]


@dataclass(frozen=True)
class CameraSpec:
    """The FPV camera: image size, horizontal field of view, mount (tilt up, metres forward)."""
    width: int = 256
    height: int = 160
    hfov_deg: float = 90.0
    tilt_deg: float = 0.0
    forward: float = 0.03
    up: float = 0.015

    @property
    def fovy_deg(self) -> float:
        half = math.radians(self.hfov_deg) / 2
        return math.degrees(2 * math.atan(math.tan(half) * self.height / self.width))

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (square pixels: the same both ways)."""
        return (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    def column_angles(self, step: int = 2) -> np.ndarray:
        """Horizontal angle (rad, left positive) of the ray through every ``step``-th pixel
        column's centre, left to right."""
        f = (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)
        u = np.arange(step / 2, self.width, step)
        return -np.arctan((u - self.width / 2) / f)


# ---------------------------------------------------------------------- free-space geometry
def wall_segments(m: CorridorMap, probe: float = 0.02) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Boundary pieces of the free space as (start, end, outward unit normal)."""
    rects = free_rectangles(m)
    walls = []
    for k, rect in enumerate(rects):
        for i in range(4):
            a, b = rect[i], rect[(i + 1) % 4]
            d = b - a
            length = float(np.hypot(*d))
            if length < 1e-9:
                continue
            out = np.array([d[1], -d[0]]) / length
            cuts = {0.0, 1.0}
            for j, other in enumerate(rects):
                if j != k and (span := clip_segment(a, b, other)) is not None:
                    cuts.update(min(max(t, 0.0), 1.0) for t in span)
            cuts = sorted(cuts)
            run = None
            for t0, t1 in zip(cuts, cuts[1:]):
                if t1 - t0 < 1e-9:
                    continue
                mid = a + d * (t0 + t1) / 2 + out * probe
                is_wall = not m.is_free(float(mid[0]), float(mid[1]))
                if is_wall:
                    run = (run[0], t1) if run else (t0, t1)
                elif run:
                    walls.append((a + d * run[0], a + d * run[1], out))
                    run = None
            if run:
                walls.append((a + d * run[0], a + d * run[1], out))
    return walls


# ---------------------------------------------------------------------- the MuJoCo scene
def _quat_from_euler(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """(w, x, y, z) of a z-y-x rotation, radians (pitch positive = nose up)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(-pitch / 2), math.sin(-pitch / 2)  # MuJoCo's y axis points left
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


class MapWorld:
    """The building of map ``m`` as seed ``seed`` dresses it.

    ``obstacles``: extra boxes beside the map's own (the evaluator places random ones);
    ``people``: override the map's walkers (a list of (path, speed)); ``camera``: the FPV
    camera's :class:`CameraSpec`. Implements the simulator's ``World`` protocol
    (``advance_to``, ``collision``, ``ranges``) and renders the camera.
    """

    def __init__(self, m: CorridorMap, seed: int = 0, *, obstacles: list[Obstacle] = (),
                 people: list[tuple] | None = None, camera: CameraSpec = CameraSpec()):
        self.map = m
        self.seed = seed
        self.camera = camera
        self.obstacles = list(m.obstacles) + list(obstacles)
        self.look = Look.random(seed, m.bounds(), m.ceiling, len(self.obstacles))
        rng = np.random.default_rng([seed, 11])
        specs = people if people is not None else [(p.path, p.speed) for p in m.people]
        self.walkers = [Walker(path, speed, Appearance.random(rng), float(rng.random()))
                        for path, speed in specs]
        self.walls = wall_segments(m)
        self.model = mujoco.MjModel.from_xml_string(self._mjcf(), assets=self.look.textures)
        # MuJoCo reads znear/zfar as fractions of the model's extent (tens of metres for a
        # building): written as 0.01 in the MJCF, walls nearer than ~0.4 m were clipped away
        # and the camera saw through them. Set them in metres, after the extent is known.
        self.model.vis.map.znear = NEAR_CLIP_M / self.model.stat.extent
        self.model.vis.map.zfar = FAR_CLIP_M / self.model.stat.extent
        self.data = mujoco.MjData(self.model)
        self._drone_body = self.model.body("drone").id
        self._drone_qpos = self.model.jnt_qposadr[self.model.joint("drone").id]
        self._drone_geom = self.model.geom("drone").id
        self._walker_mocap = [self.model.body_mocapid[self.model.body(f"person{i}").id]
                              for i in range(len(self.walkers))]
        self._walker_joints = [{j: self.model.jnt_qposadr[self.model.joint(f"person{i}_{j}").id]
                                for j in ("hip_l", "hip_r", "knee_l", "knee_r", "shoulder_l",
                                          "shoulder_r")} for i in range(len(self.walkers))]
        self._lock = threading.RLock()
        self._local = threading.local()
        self._people_t = -math.inf
        self.t = 0.0
        self.drone_xyz: tuple[float, float, float] | None = None  # where the drone last was
        self._release_after_takeoff_s: float | None = None  # see hold_people
        self._angles = camera.column_angles()
        self._person_geoms = [self._geoms_of(f"person{i}") for i in range(len(self.walkers))]
        self.advance_to(0.0)

    # -------------------------------------------------------------- building
    def _mjcf(self) -> str:
        m, look, cam = self.map, self.look, self.camera
        root = ET.Element("mujoco", model=m.name)
        ET.SubElement(root, "compiler", angle="radian")
        ET.SubElement(root, "option", timestep="0.005", gravity="0 0 0")
        visual = ET.SubElement(root, "visual")
        ET.SubElement(visual, "global", offwidth=str(max(640, cam.width)),
                      offheight=str(max(480, cam.height)))
        ET.SubElement(visual, "headlight", ambient=" ".join([f"{look.ambient:.3f}"] * 3),
                      diffuse="0 0 0", specular="0 0 0")
        ET.SubElement(visual, "quality", shadowsize="0", offsamples="0")  # no MSAA: ~2x faster
        asset = ET.SubElement(root, "asset")
        for file in look.textures:
            name = file[:-4]
            ET.SubElement(asset, "texture", name=name, type="2d", file=file)
            metres = look.repeat[name][0]
            ET.SubElement(asset, "material", name=name, texture=name, texuniform="true",
                          texrepeat=f"{1 / metres:.3f} {1 / metres:.3f}", specular="0.1",
                          shininess="0.2")
        world = ET.SubElement(root, "worldbody")
        x0, y0, x1, y1 = m.bounds()
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        hx, hy = (x1 - x0) / 2 + 1, (y1 - y0) / 2 + 1
        # The floor and ceiling: seen by the camera and rays, never a "collision" (the drone
        # simulator judges floor contact itself, by impact speed).
        ET.SubElement(world, "geom", name="floor", type="plane", size=f"{hx:.2f} {hy:.2f} 0.1",
                      pos=f"{cx:.3f} {cy:.3f} 0", material="floor", contype="0", conaffinity="0")
        ET.SubElement(world, "geom", name="ceiling", type="box",
                      size=f"{hx:.2f} {hy:.2f} 0.05", pos=f"{cx:.3f} {cy:.3f} {m.ceiling + 0.05:.3f}",
                      material="ceiling", contype="0", conaffinity="1")
        finish = np.random.default_rng([self.seed, 13])
        for i, (a, b, out) in enumerate(self.walls):
            d = b - a
            length = float(np.hypot(*d))
            u = d / length
            ext = []
            for end, sign in ((a, -1), (b, 1)):  # close outer corners, never poke into rooms
                probe = end + sign * u * WALL_THICKNESS / 2 + out * WALL_THICKNESS / 2
                ext.append(0.0 if m.is_free(float(probe[0]), float(probe[1])) else WALL_THICKNESS)
            a2, b2 = a - u * ext[0], b + u * ext[1]
            c = (a2 + b2) / 2 + out * WALL_THICKNESS / 2
            half = float(np.hypot(*(b2 - a2))) / 2
            ET.SubElement(world, "geom", name=f"wall{i}", type="box",
                          size=f"{half:.4f} {WALL_THICKNESS / 2:.4f} {m.ceiling / 2:.4f}",
                          pos=f"{c[0]:.4f} {c[1]:.4f} {m.ceiling / 2:.4f}",
                          euler=f"0 0 {math.atan2(u[1], u[0]):.6f}",
                          material=f"wall{int(finish.integers(look.wall_finishes))}",
                          contype="0", conaffinity="1")
        for i, (centre, u, out) in enumerate(self._doors()):
            # A door leaf standing 3 cm out of the wall, so rays and the camera both see it.
            c = centre - out * 0.01
            height = min(2.05, m.ceiling - 0.15)
            ET.SubElement(world, "geom", name=f"door{i}", type="box",
                          size=f"0.45 0.02 {height / 2:.3f}",
                          pos=f"{c[0]:.4f} {c[1]:.4f} {height / 2:.3f}",
                          euler=f"0 0 {math.atan2(u[1], u[0]):.6f}", material="door",
                          contype="0", conaffinity="1")
        for i, ob in enumerate(self.obstacles):
            (ox0, oy0), (ox1, oy1) = ob.min, ob.max
            ET.SubElement(world, "geom", name=f"obstacle{i}", type="box",
                          size=f"{(ox1 - ox0) / 2:.4f} {(oy1 - oy0) / 2:.4f} {ob.height / 2:.4f}",
                          pos=f"{(ox0 + ox1) / 2:.4f} {(oy0 + oy1) / 2:.4f} {ob.height / 2:.4f}",
                          material=f"obstacle{i}", contype="0", conaffinity="1")
        for light in look.lights:
            kw = dict(pos=" ".join(f"{v:.3f}" for v in light.pos),
                      diffuse=" ".join(f"{v:.3f}" for v in light.diffuse), castshadow="false",
                      specular="0.05 0.05 0.05")
            if light.directional:
                kw.update(directional="true", dir=" ".join(f"{-v:.3f}" for v in light.pos))
            else:
                kw.update(dir="0 0 -1", attenuation="1 0.05 0.02", cutoff="80", exponent="1")
            ET.SubElement(world, "light", **kw)
        for i, w in enumerate(self.walkers):
            figure_xml(world, f"person{i}", w.look)
        # A free joint, not a mocap body: MuJoCo never collides bodies welded to the world.
        drone = ET.SubElement(world, "body", name="drone")
        ET.SubElement(drone, "freejoint", name="drone")
        ET.SubElement(drone, "geom", name="drone", type="cylinder",
                      size=f"{DRONE_RADIUS} {DRONE_HALF_HEIGHT}", contype="1", conaffinity="0",
                      group=str(GROUP_DRONE), rgba="0.2 0.2 0.2 1")
        # MuJoCo cameras look along their -z with +y up: image right = drone -y, up = drone +z.
        t = math.radians(cam.tilt_deg)
        ET.SubElement(drone, "camera", name="fpv", pos=f"{cam.forward} 0 {cam.up}",
                      xyaxes=f"0 -1 0 {-math.sin(t):.5f} 0 {math.cos(t):.5f}",
                      fovy=f"{cam.fovy_deg:.4f}")
        return ET.tostring(root, encoding="unicode")

    def _doors(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """A door on the nearest wall beside each place along a corridor (offices off the
        corridor, as in the thesis's lab; not at junctions or rooms): (centre on the wall,
        direction along it, outward normal)."""
        doors = []
        for p in self.map.places:
            degree = sum(p.id in (c.a, c.b) for c in self.map.corridors)
            if degree > 2 or any(r.around == p.id for r in self.map.rooms):
                continue  # junctions and rooms have no door
            q = np.array(p.xy)
            best = None
            for a, b, out in self.walls:
                d = b - a
                length = float(np.hypot(*d))
                if length < 1.2:
                    continue
                u = d / length
                s = float((q - a) @ u)
                if not 0.6 <= s <= length - 0.6:
                    continue
                gap = float((a - q) @ out)
                if 0 < gap < 1.6 and (best is None or gap < best[0]):
                    best = (gap, a + u * s, u, out)
            if best:
                doors.append(best[1:])
        return doors

    # -------------------------------------------------------------- the World protocol
    def advance_to(self, t: float) -> None:
        """Move the people on to time ``t``. People treat the drone as people do: one that
        hovers (or sits on the floor) ahead of them makes them step aside (off their path, away from it, as far as
        the corridor allows) and wait while it is right in front. Without a drone (datasets)
        they simply walk."""
        with self._lock:
            dt = t - self._people_t
            self.t = t
            if self._release_after_takeoff_s is not None and self.drone_xyz is not None \
                    and self.drone_xyz[2] > AIRBORNE_Z:
                self.release_people(t + self._release_after_takeoff_s)
            if 0 <= dt < PEOPLE_UPDATE_S:
                return
            self._people_t = t
            dt = max(dt, 0.0) if math.isfinite(dt) else 0.0
            d = self.data
            stood = [w.where()[:2] for w in self.walkers]  # before anyone moves this step
            for k, (w, mocap, joints) in enumerate(zip(self.walkers, self._walker_mocap,
                                                       self._walker_joints)):
                x, y, heading, _ = w.at(w.travelled)
                along, aside = self._drone_relative(x, y, heading)
                rel = aside - w.aside
                target = w.aside if math.hypot(along, rel) < KEEP_ASIDE_NEAR else 0.0
                if 0.0 < along < YIELD_AHEAD and abs(rel) < YIELD_ASIDE:
                    target = STEP_ASIDE if rel < 0 else -STEP_ASIDE  # away from the drone
                else:
                    target = self._passing(k, stood, x, y, heading, w.aside, target)
                nx, ny = w.left_of_path(w.travelled)  # where where() will put them
                step = max(-SIDESTEP_SPEED * dt, min(SIDESTEP_SPEED * dt, target - w.aside))
                new = w.aside + step
                if (abs(new) < abs(w.aside) or self.map.is_free(x + nx * new, y + ny * new,
                                                                margin=0.3)) and \
                        self._keeps_clear(w, x + nx * new, y + ny * new):
                    w.aside = new
                if t < w.wait_until:
                    pass
                elif not (0.0 < along < WAIT_AHEAD and abs(rel) < WAIT_ASIDE) and \
                        self._walk_on_clear(w, w.speed * dt):
                    w.waited = 0.0
                else:
                    w.waited += dt
                    self._step_back_from_drone(w, SIDESTEP_SPEED * dt)
                    if w.waited > PATIENCE_S:  # blocked for long: turn back, as people do
                        w.turn_around()
                        w.waited = 0.0
                x, y, heading, phase = w.where()
                d.mocap_pos[mocap] = (x, y, 0.0)
                d.mocap_quat[mocap] = _quat_from_euler(heading)
                for name, angle in w.joint_angles(phase).items():
                    d.qpos[joints[name]] = angle

    def _keeps_clear(self, w, x: float, y: float) -> bool:
        """Whether walker ``w`` may move to ``x``, ``y``: not nearer the drone than
        ``KEEP_CLEAR_M``, unless that still takes them further from it."""
        if self.drone_xyz is None:
            return True
        gap = math.dist((x, y), self.drone_xyz[:2])
        return gap >= KEEP_CLEAR_M or gap >= math.dist(w.where()[:2], self.drone_xyz[:2])

    def _walk_on_clear(self, w, metres: float) -> bool:
        """Walk ``w`` on ``metres`` if that keeps them clear of the drone (``_keeps_clear``);
        else they stay where they are (False)."""
        if not self._keeps_clear(w, *w.where_after(metres)):
            return False
        w.walk_on(metres)
        return True

    def _step_back_from_drone(self, w, metres: float) -> None:
        """A walker the drone comes nearer than ``KEEP_CLEAR_M`` to steps back ``metres``
        along their path, if that takes them further from it (a follower backing into
        someone who had stopped for it: office follow walk 1103; missions seed 1, 0 and 32)."""
        if self.drone_xyz is None:
            return
        gap = math.dist(w.where()[:2], self.drone_xyz[:2])
        if gap >= KEEP_CLEAR_M:
            return
        x, y = w.where_after(-metres)
        if math.dist((x, y), self.drone_xyz[:2]) > gap and self.map.is_free(x, y, margin=0.3):
            w.walk_on(-metres)

    def _passing(self, k: int, stood, x: float, y: float, heading: float, aside: float,
                 target: float) -> float:
        """Where off their path walker ``k`` (on it at ``x``, ``y``, ``aside`` off it) steps
        to pass the nearest other person ahead of them (``stood``: where everyone is);
        ``target`` if nobody is in the way."""
        cos, sin = math.cos(heading), math.sin(heading)
        nearest = PASS_AHEAD
        for j, (ox, oy) in enumerate(stood):
            if j == k:
                continue
            dx, dy = ox - x, oy - y
            along, rel = dx * cos + dy * sin, -dx * sin + dy * cos - aside
            if 0.0 < along < nearest and abs(rel) < PASS_ASIDE:
                nearest = along
                target = PASS_STEP if rel < 0 else -PASS_STEP
        return target

    def drone_starts_at(self, x: float, y: float, z: float = 0.0, clear_m: float = 2.0) -> None:
        """The drone is here from the start: people yield to it from the first instant, and
        any walker who would begin within ``clear_m`` of it begins further along their walk
        (nobody can step aside from a drone that appears at their feet)."""
        with self._lock:
            self.drone_xyz = (x, y, z)
            for w in self.walkers:
                for _ in range(400):
                    px, py, _, _ = w.at(w.travelled)
                    if math.dist((px, py), (x, y)) >= clear_m:
                        break
                    w.travelled += 0.1

    def hold_people(self, after_takeoff_s: float | None = None) -> None:
        """Everyone stands at the start of their path (or, near the drone, as far along as
        ``drone_starts_at`` put them) until :meth:`release_people`, or with
        ``after_takeoff_s`` until the drone has been in the air that long."""
        self._release_after_takeoff_s = after_takeoff_s
        for w in self.walkers:
            w.wait_until = math.inf

    def release_people(self, t: float) -> None:
        """Held people set off at simulated time ``t``."""
        self._release_after_takeoff_s = None
        for w in self.walkers:
            if w.wait_until == math.inf:
                w.wait_until = t

    def _drone_relative(self, x: float, y: float, heading: float) -> tuple[float, float]:
        """The drone's position in a walker's frame: (ahead, to the left); far away if none.
        A drone on the floor counts too: people step round it, not on it."""
        if self.drone_xyz is None:
            return math.inf, math.inf
        dx, dy = self.drone_xyz[0] - x, self.drone_xyz[1] - y
        return (dx * math.cos(heading) + dy * math.sin(heading),
                -dx * math.sin(heading) + dy * math.cos(heading))

    def people_states(self) -> list[tuple[float, float, float]]:
        """(x, y, heading rad) of every person now."""
        return [w.where()[:3] for w in self.walkers]

    def _place_drone(self, x, y, z, yaw_rad=0.0, pitch=0.0, roll=0.0) -> None:
        d = self.data
        q = self._drone_qpos
        d.qpos[q:q + 3] = (x, y, z)
        d.qpos[q + 3:q + 7] = _quat_from_euler(yaw_rad, pitch, roll)
        mujoco.mj_kinematics(self.model, d)

    def collision(self, x: float, y: float, z: float) -> str | None:
        with self._lock:
            if z > self.map.ceiling - DRONE_HALF_HEIGHT:
                return "hit the ceiling"
            self.drone_xyz = (x, y, z)
            self._place_drone(x, y, z)
            mujoco.mj_collision(self.model, self.data)
            d = self.data
            if d.ncon == 0:  # only the drone's geom can make contacts (contype/conaffinity)
                return None
            geoms, dist = d.contact.geom[:d.ncon], d.contact.dist[:d.ncon]
            for (g1, g2), gap in zip(geoms, dist):
                if gap <= 0 and self._drone_geom in (g1, g2):
                    other = int(g2 if g1 == self._drone_geom else g1)
                    return f"hit {self._describe(other)} at ({x:.2f}, {y:.2f}, {z:.2f})"
        return None

    def _describe(self, geom: int) -> str:
        name = self.model.geom(geom).name
        body = self.model.body(self.model.geom_bodyid[geom]).name
        if body.startswith("person"):
            return "a person"
        if name.startswith("wall"):
            return "a wall"
        if name.startswith("door"):
            return "a door"
        if name.startswith("obstacle"):
            return "an obstacle"
        return name or "something"

    def _cast(self, x, y, z, angles: np.ndarray, up: bool = False) -> np.ndarray:
        vec = np.zeros((len(angles) + up, 3))
        vec[:len(angles), 0], vec[:len(angles), 1] = np.cos(angles), np.sin(angles)
        if up:
            vec[-1, 2] = 1.0
        n = len(vec)
        geomid, dist = np.zeros(n, np.int32), np.zeros(n)
        mujoco.mj_multiRay(self.model, self.data, np.array([x, y, z], float), vec.ravel(),
                           SEEN_BY_RAYS, 1, self._drone_body, geomid, dist, None, n, 100.0)
        dist[dist < 0] = NO_HIT
        return dist

    def ranges(self, x: float, y: float, z: float, yaw_deg: float) -> dict[str, float]:
        """The Multi-ranger's five distances (front, back, left, right, up), metres. Each
        horizontal sensor (a VL53L1x, 27° field of view) reads the nearest surface across its
        cone: ``RANGER_RAYS`` rays over ±13.5° at the drone's height. One ray along the axis
        missed a box corner the real sensor sees (seed 0 mission 42 slid into one while its
        beam read 4 m past it)."""
        yaw = math.radians(yaw_deg)
        axes = yaw + np.array([0, math.pi, math.pi / 2, -math.pi / 2])
        with self._lock:
            self._place_drone(x, y, z, yaw)
            d = self._cast(x, y, z, (axes[:, None] + RANGER_RAYS[None, :]).ravel(), up=True)
        horizontal = d[:-1].reshape(len(axes), len(RANGER_RAYS)).min(axis=1)
        return dict(zip(("front", "back", "left", "right", "up"),
                        map(float, [*horizontal, d[-1]])))

    def along(self, x: float, y: float, z: float, yaw_deg: float) -> float:
        """Metres to the nearest surface along one horizontal ray at heading ``yaw_deg``."""
        with self._lock:
            self._place_drone(x, y, z, math.radians(yaw_deg))
            return float(self._cast(x, y, z, np.array([math.radians(yaw_deg)]))[0])

    def clearance(self, x: float, y: float, z: float, rays: int = 36) -> float:
        """Distance from the drone's centre to the nearest wall, door, obstacle or person,
        along ``rays`` horizontal rays (every 10° by default), metres."""
        with self._lock:
            self._place_drone(x, y, z)
            return float(self._cast(x, y, z, np.linspace(0, 2 * math.pi, rays, endpoint=False)).min())

    def window_distances(self, x: float, y: float, z: float, yaw_deg: float) -> tuple[float, float, float]:
        """The three labels of NSIDORA: nearest surface along horizontal rays through the
        left, centre and right windows' pixel columns, at the camera's height and at the
        drone's centre ± ``BODY_BAND_M`` (what its body would meet, not only what the camera's
        own row passes: a box 0.99 m tall, under a camera at 1.015 m, was read clear and flown
        into; eval missions seed 0, mission 88). The windows overlap as the network's feature
        windows do: columns [0, W/2), [W/4, 3W/4), [W/2, W)."""
        return windows_of(self.column_distances(x, y, z, yaw_deg))

    def column_distances(self, x: float, y: float, z: float, yaw_deg: float,
                         columns: int = COLUMNS) -> np.ndarray:
        """The nearest surface, as ``window_distances`` measures it, through each of
        ``columns`` equal vertical strips of the picture, left to right (8: the strips of
        NSIDOR-Net's 128×5×8 feature map; the windows are their minima over 4)."""
        yaw = math.radians(yaw_deg)
        cx = x + self.camera.forward * math.cos(yaw)
        cy = y + self.camera.forward * math.sin(yaw)
        with self._lock:
            self._place_drone(x, y, z, yaw)
            dist = np.min([self._cast(cx, cy, h, yaw + self._angles)
                           for h in (z + self.camera.up, z - BODY_BAND_M, z + BODY_BAND_M)], axis=0)
        return dist.reshape(columns, -1).min(axis=1)

    # -------------------------------------------------------------- the camera
    def _geoms_of(self, prefix: str) -> np.ndarray:
        m = self.model
        bodies = [b for b in range(m.nbody) if m.body(b).name == prefix
                  or m.body(b).name.startswith(prefix + "_")]
        return np.flatnonzero(np.isin(m.geom_bodyid, bodies))

    def person_views(self, x: float, y: float, z: float, yaw_deg: float, pitch_deg: float = 0.0,
                     roll_deg: float = 0.0) -> list["PersonView"]:
        """Every person in the FPV camera's view from that pose: the exact bounding box of
        their body in pixels (the corners of each body part's box, projected; clipped to the
        image), their distance, walking direction, and whether the line of sight to their
        chest is clear. The truth behind the dataset's labels and the oracle detector."""
        cam = self.camera
        f, W, H = cam.focal_px, cam.width, cam.height
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        out = []
        with self._lock:
            self._place_drone(x, y, z, math.radians(yaw_deg), math.radians(pitch_deg),
                              math.radians(roll_deg))
            mujoco.mj_camlight(self.model, self.data)
            cid = self.model.camera("fpv").id
            cpos = self.data.cam_xpos[cid].copy()
            R = self.data.cam_xmat[cid].reshape(3, 3)  # columns: camera x (right), y (up), z (back)
            states = self.people_states()
            for i, geoms in enumerate(self._person_geoms):
                aabb = self.model.geom_aabb[geoms]  # local centre (3) and half sizes (3)
                local = aabb[:, None, :3] + signs[None] * aabb[:, None, 3:]
                rot = self.data.geom_xmat[geoms].reshape(-1, 3, 3)
                world = np.einsum("gij,gkj->gki", rot, local) + self.data.geom_xpos[geoms][:, None]
                cam_pts = (world.reshape(-1, 3) - cpos) @ R
                depth = -cam_pts[:, 2]
                if (depth > 0.05).sum() < len(depth) * 0.5:
                    continue  # behind the camera
                cam_pts, depth = cam_pts[depth > 0.05], depth[depth > 0.05]
                u = W / 2 + f * cam_pts[:, 0] / depth
                v = H / 2 - f * cam_pts[:, 1] / depth
                box = (max(0.0, u.min()), max(0.0, v.min()), min(float(W), u.max()),
                       min(float(H), v.max()))
                if box[2] - box[0] < 2 or box[3] - box[1] < 2:
                    continue  # outside the picture
                px, py, heading = states[i]
                chest = np.array([px, py, 0.75 * self.walkers[i].look.height])
                ray = chest - cpos
                dist = float(np.linalg.norm(ray))
                geomid = np.zeros(1, np.int32)
                hit = mujoco.mj_ray(self.model, self.data, cpos, ray / dist, None, 1,
                                    self._drone_body, geomid)
                visible = hit < 0 or int(geomid[0]) in geoms or hit >= dist - 0.3
                out.append(PersonView(i, box, math.hypot(px - cpos[0], py - cpos[1]), heading,
                                      bool(visible), (px, py)))
        return out

    def render(self, x: float, y: float, z: float, yaw_deg: float, pitch_deg: float = 0.0,
               roll_deg: float = 0.0) -> np.ndarray:
        """The FPV camera's view from that pose: H×W×3 uint8 RGB. Each thread gets its own
        renderer (an OpenGL context is current on one thread at a time)."""
        renderer = getattr(self._local, "renderer", None)
        if renderer is None:
            renderer = self._local.renderer = mujoco.Renderer(
                self.model, self.camera.height, self.camera.width)
            opt = self._local.option = mujoco.MjvOption()
            opt.geomgroup[GROUP_DRONE] = 0
        with self._lock:
            self._place_drone(x, y, z, math.radians(yaw_deg), math.radians(pitch_deg),
                              math.radians(roll_deg))
            self._light_nearest(x, y)
            mujoco.mj_camlight(self.model, self.data)  # camera and light poses
            renderer.update_scene(self.data, camera="fpv", scene_option=self._local.option)
        return renderer.render()

    def _light_nearest(self, x: float, y: float) -> None:
        """Switch on only the lamps nearest the camera (each light costs render time; far
        lamps add little through their attenuation). Directional light stays on."""
        m = self.model
        if m.nlight <= MAX_LIGHTS:
            return
        d2 = (m.light_pos[:, 0] - x) ** 2 + (m.light_pos[:, 1] - y) ** 2
        d2[m.light_type == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL] = -1.0
        m.light_active[:] = 0
        m.light_active[np.argsort(d2)[:MAX_LIGHTS]] = 1

    def close(self) -> None:
        renderer = getattr(self._local, "renderer", None)
        if renderer is not None:
            renderer.close()
            self._local.renderer = None
