"""Walking people for the simulated world: an articulated figure (torso, head with a face in
front and hair behind, swinging arms and legs, feet pointing forward) that walks a polyline
path back and forth at a set speed.

The figure's root is a MuJoCo mocap body placed each step; the limbs hang from hinge joints
whose angles follow the gait. Nothing is integrated: the pose is a function of time, so a
person is where the same time says on every run.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

STRIDE = 1.4  # m per gait cycle (two steps) at walking speed
HIP_SWING = 0.45  # rad
ARM_SWING = 0.35  # rad
CORNER_BLEND = 0.6  # m of path either side of a corner over which "aside" turns with it


@dataclass(frozen=True)
class Appearance:
    height: float  # m
    shoulders: float  # m, half width
    skin: tuple[float, float, float]
    hair: tuple[float, float, float]
    shirt: tuple[float, float, float]
    trousers: tuple[float, float, float]
    shoes: tuple[float, float, float]
    front: tuple[float, float, float] | None = None  # a print or zip on the shirt's front
    backpack: tuple[float, float, float] | None = None

    @classmethod
    def random(cls, rng: np.random.Generator) -> "Appearance":
        tone = rng.uniform(0.25, 1.0)
        skin = (0.55 + 0.4 * tone, 0.35 + 0.4 * tone, 0.25 + 0.35 * tone)
        hair = tuple(float(v) for v in rng.choice(
            [(0.08, 0.05, 0.03), (0.3, 0.18, 0.08), (0.65, 0.5, 0.25), (0.5, 0.5, 0.5),
             (0.15, 0.1, 0.1)]) * rng.uniform(0.8, 1.2))
        height, shoulders = float(rng.uniform(1.55, 1.95)), float(rng.uniform(0.17, 0.23))
        shirt, trousers = tuple(rng.uniform(0.05, 0.95, 3)), tuple(rng.uniform(0.05, 0.6, 3))
        shoes = tuple(rng.uniform(0.02, 0.4, 3))
        # The extras come from their own stream, seeded by what was drawn: worlds made
        # before them keep their people.
        extra = np.random.default_rng(int(height * 1e6) ^ int(shoulders * 1e9))
        front = tuple(extra.uniform(0.05, 0.95, 3)) if extra.random() < 0.6 else None
        backpack = tuple(extra.uniform(0.05, 0.5, 3)) if extra.random() < 0.3 else None
        return cls(height, shoulders, skin, hair, shirt, trousers, shoes, front, backpack)


class Walker:
    """One person on a path, walked forward then back (a closed path just loops). The world
    advances ``travelled``; a person waits while something (the drone) hovers just ahead,
    as people do."""

    def __init__(self, path, speed: float, appearance: Appearance, phase: float = 0.0):
        self.path = np.asarray(path, dtype=float)
        self.speed = float(speed)
        self.look = appearance
        seg = np.diff(self.path, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.cum[-1])
        # Left normals of the segments, and per vertex how far either side the turn spreads.
        self._normals = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / np.maximum(
            self.seg_len, 1e-9)[:, None] if len(seg) else np.zeros((0, 2))
        half = np.concatenate([[np.inf], self.seg_len, [np.inf]]) / 2
        self._blend = np.maximum(np.minimum(CORNER_BLEND, np.minimum(half[:-1], half[1:])), 1e-6)
        self.offset = phase * 2 * self.length  # where on the (there and back) walk it starts
        self.travelled = self.offset
        self.aside = 0.0  # m to the left of the path (making way for the drone)
        self.wait_until = 0.0  # s: stands still before this time (a walk that starts later)
        self.waited = 0.0  # s spent waiting for the drone to make way

    def state(self, t: float) -> tuple[float, float, float, float]:
        """(x, y, heading rad, gait phase rad) at time ``t`` of an unhindered walk."""
        return self.at(self.offset + self.speed * t)

    def at(self, travelled: float) -> tuple[float, float, float, float]:
        """(x, y, heading rad, gait phase rad) after walking ``travelled`` metres."""
        if self.length <= 0 or self.speed <= 0:
            return float(self.path[0, 0]), float(self.path[0, 1]), 0.0, 0.0
        s = travelled % (2 * self.length)
        backwards = s > self.length
        if backwards:
            s = 2 * self.length - s
        i = int(np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg_len) - 1))
        u = (s - self.cum[i]) / max(self.seg_len[i], 1e-9)
        p = self.path[i] + u * (self.path[i + 1] - self.path[i])
        d = self.path[i + 1] - self.path[i]
        heading = math.atan2(d[1], d[0]) + (math.pi if backwards else 0.0)
        return float(p[0]), float(p[1]), heading, 2 * math.pi * travelled / STRIDE

    def where(self) -> tuple[float, float, float, float]:
        """(x, y, heading rad, gait phase rad) where the person stands now: on their path
        ``travelled`` metres on, ``aside`` metres to its left."""
        x, y, heading, phase = self.at(self.travelled)
        nx, ny = self.left_of_path(self.travelled)
        return x + nx * self.aside, y + ny * self.aside, heading, phase

    def left_of_path(self, travelled: float) -> tuple[float, float]:
        """The direction ``aside`` is measured in: left of the walking direction, turned
        gradually through a corner of the path (over ``CORNER_BLEND`` m either side). Turned
        at once, a person 0.55 m aside jumped 0.8 m in a step at a right-angle corner, into
        a drone that was passing them (eval missions seed 0, missions 51 and 99)."""
        if self.length <= 0 or self.speed <= 0:
            return 0.0, 1.0
        s = travelled % (2 * self.length)
        sign = 1.0
        if s > self.length:
            s, sign = 2 * self.length - s, -1.0  # walking back: left is the other way
        i = int(np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg_len) - 1))
        normal = self._normals[i]
        for j, w in ((i, 0.5 - (s - self.cum[i]) / (2 * self._blend[i])),  # corner behind
                     (i + 1, 0.5 - (self.cum[i + 1] - s) / (2 * self._blend[i + 1]))):
            if 0 < j < len(self.seg_len) and w > 0:  # within the blend of an inner corner
                other = self._normals[j - 1] if j == i else self._normals[j]
                normal = (1 - w) * normal + w * other
        return sign * float(normal[0]), sign * float(normal[1])

    def walking_back(self, travelled: float) -> bool:
        """Whether ``travelled`` metres on, the person is on the way back along the path."""
        return self.length > 0 and travelled % (2 * self.length) > self.length

    def walk_on(self, metres: float) -> None:
        """Walk ``metres`` further; at an end of the path they turn round where they stand,
        on the same side of it (``aside`` is to their left, so it changes sign)."""
        before = self.walking_back(self.travelled)
        self.travelled += metres
        if self.walking_back(self.travelled) != before:
            self.aside = -self.aside

    def where_after(self, metres: float) -> tuple[float, float]:
        """Where they would stand after ``walk_on(metres)``, without moving them."""
        travelled, aside = self.travelled, self.aside
        self.walk_on(metres)
        x, y = self.where()[:2]
        self.travelled, self.aside = travelled, aside
        return x, y

    def turn_around(self) -> None:
        """Walk back the way they came from where they stand."""
        if self.length > 0:
            s = self.travelled % (2 * self.length)
            self.travelled += 2 * self.length - 2 * s
            self.aside = -self.aside  # the same side of the corridor, seen the other way

    def joint_angles(self, phase: float) -> dict[str, float]:
        swing = math.sin(phase)
        return {"hip_l": HIP_SWING * swing, "hip_r": -HIP_SWING * swing,
                "shoulder_l": -ARM_SWING * swing, "shoulder_r": ARM_SWING * swing,
                "knee_l": 0.5 * max(0.0, -math.cos(phase)), "knee_r": 0.5 * max(0.0, math.cos(phase))}


def _rgba(c) -> str:
    return f"{c[0]:.3f} {c[1]:.3f} {c[2]:.3f} 1"


def figure_xml(parent: ET.Element, name: str, look: Appearance) -> None:
    """Append the person's body tree to ``parent`` (the worldbody). Body frame: x forward,
    y left, z up, origin on the floor between the feet."""
    s = look.height / 1.75
    hip_z, shoulder_z, head_z = 0.92 * s, 1.45 * s, 1.63 * s
    leg, shin, arm = 0.46 * s, 0.44 * s, 0.6 * s
    root = ET.SubElement(parent, "body", name=name, mocap="true")

    def geom(body, **kw):
        kw.setdefault("contype", "0")
        kw.setdefault("conaffinity", "1")
        kw.setdefault("group", "1")
        ET.SubElement(body, "geom", **kw)

    geom(root, type="box", size=f"0.11 {look.shoulders:.3f} {0.27 * s:.3f}",
         pos=f"0 0 {(hip_z + shoulder_z) / 2 + 0.02:.3f}", rgba=_rgba(look.shirt))
    geom(root, type="box", size=f"0.1 {look.shoulders * 0.8:.3f} 0.06",
         pos=f"0 0 {hip_z:.3f}", rgba=_rgba(look.trousers))
    geom(root, type="capsule", size="0.05", fromto=f"0 0 {shoulder_z:.3f} 0 0 {head_z - 0.08:.3f}",
         rgba=_rgba(look.skin))
    geom(root, type="sphere", size=f"{0.105 * s:.3f}", pos=f"0 0 {head_z:.3f}",
         rgba=_rgba(look.skin))
    # Hair covers the back and the top of the head, so front and back look different.
    geom(root, type="ellipsoid", size=f"{0.09 * s:.3f} {0.108 * s:.3f} {0.1 * s:.3f}",
         pos=f"{-0.03 * s:.3f} 0 {head_z + 0.02 * s:.3f}", rgba=_rgba(look.hair))
    for side, dy in (("l", 0.035), ("r", -0.035)):
        geom(root, type="sphere", size="0.018", pos=f"{0.09 * s:.3f} {dy * s:.3f} {head_z + 0.02:.3f}",
             rgba="0.05 0.05 0.08 1")
    geom(root, type="box", size="0.025 0.014 0.022", pos=f"{0.105 * s:.3f} 0 {head_z - 0.01:.3f}",
         rgba=_rgba(tuple(0.85 * c for c in look.skin)))
    geom(root, type="box", size="0.01 0.03 0.008", pos=f"{0.093 * s:.3f} 0 {head_z - 0.055 * s:.3f}",
         rgba="0.45 0.12 0.12 1")  # mouth
    # The front of a person differs from the back: a neckline, often a print or zip; some
    # carry a backpack.
    top = (hip_z + shoulder_z) / 2 + 0.02 + 0.27 * s
    geom(root, type="box", size="0.004 0.06 0.05", pos=f"0.11 0 {top - 0.05:.3f}",
         rgba=_rgba(look.skin))
    if look.front is not None:
        geom(root, type="box", size=f"0.004 {look.shoulders * 0.45:.3f} {0.09 * s:.3f}",
             pos=f"0.11 0 {top - 0.22 * s:.3f}", rgba=_rgba(look.front))
    if look.backpack is not None:
        geom(root, type="box", size=f"0.07 {look.shoulders * 0.75:.3f} {0.2 * s:.3f}",
             pos=f"-0.17 0 {top - 0.22 * s:.3f}", rgba=_rgba(look.backpack))
    for side, sign in (("l", 1), ("r", -1)):
        thigh = ET.SubElement(root, "body", name=f"{name}_thigh_{side}",
                              pos=f"0 {sign * 0.1 * s:.3f} {hip_z:.3f}")
        ET.SubElement(thigh, "joint", name=f"{name}_hip_{side}", type="hinge", axis="0 1 0")
        geom(thigh, type="capsule", size=f"{0.07 * s:.3f}", fromto=f"0 0 0 0 0 {-leg:.3f}",
             rgba=_rgba(look.trousers))
        lower = ET.SubElement(thigh, "body", name=f"{name}_shin_{side}", pos=f"0 0 {-leg:.3f}")
        ET.SubElement(lower, "joint", name=f"{name}_knee_{side}", type="hinge", axis="0 1 0")
        geom(lower, type="capsule", size=f"{0.055 * s:.3f}", fromto=f"0 0 0 0 0 {-shin:.3f}",
             rgba=_rgba(look.trousers))
        geom(lower, type="box", size=f"{0.13 * s:.3f} 0.045 0.035",
             pos=f"{0.06 * s:.3f} 0 {-shin - 0.005:.3f}", rgba=_rgba(look.shoes))
        upper = ET.SubElement(root, "body", name=f"{name}_arm_{side}",
                              pos=f"0 {sign * (look.shoulders + 0.04):.3f} {shoulder_z - 0.03:.3f}")
        ET.SubElement(upper, "joint", name=f"{name}_shoulder_{side}", type="hinge", axis="0 1 0")
        geom(upper, type="capsule", size=f"{0.045 * s:.3f}", fromto=f"0 0 0 0 0 {-arm:.3f}",
             rgba=_rgba(look.shirt))
        geom(upper, type="sphere", size=f"{0.045 * s:.3f}", pos=f"0 0 {-arm - 0.03:.3f}",
             rgba=_rgba(look.skin))
