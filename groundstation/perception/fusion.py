"""People, and a Multi-ranger deck's ranges, in the obstacle distances.

NSIDORA reads distances from the look of a scene, and its training frames hold few people
within a metre of the camera; a person who stops or steps aside in front of the drone is what
it most often misjudges (in the `eval missions` collisions we traced, a person 0.3–0.5 m
ahead read as 1.1 m). The person detector finds people well at that range, and
a person's size in the picture gives their distance (a pinhole camera; a standing adult).
:class:`WithPeople` runs both on each frame and takes, in every window a person's box
overlaps, the nearer of the two distances.

A Multi-ranger deck measures what the picture cannot: a face too close to show its edges, and
what stands beside the drone, out of the camera's view. :class:`WithRanges` bounds each
window by the deck's front, left and right time-of-flight ranges (:func:`bounded_by_ranges`).
"""
from __future__ import annotations

import math
from dataclasses import replace

from ..channels import Latest
from ..types import Ranges, WindowDistances
from . import ObstacleModel
from .heading import box_bearing
from .windows import WINDOWS
from .people import PersonDetector, range_from_box, range_from_width

# The network's windows as fractions of the picture's width (left, centre, right halves).
SPANS = tuple((c0 / WINDOWS[-1][1], c1 / WINDOWS[-1][1]) for c0, c1 in WINDOWS)


def person_range(box, focal_px: float, image_height: int) -> float:
    """Metres to a person from their box: its height, or its width when the picture cuts it
    (near people fill it from top to bottom)."""
    r = range_from_box(box, focal_px, image_height)
    return r if r is not None else range_from_width(box, focal_px)


def person_windows(box, width: int) -> tuple[bool, bool, bool]:
    """Which windows (left, centre, right) a person's box counts in. A person across the
    middle counts in the side window of the half their box's centre is in (and in the other
    only if the box reaches its outer half): the arbiter turns away from the nearer side, so
    the drone passes a person on the side they are not on — the side they step away from it
    to."""
    (l0, l1), (c0, c1), (r0, r1) = ((a * width, b * width) for a, b in SPANS)
    x0, _, x1, _ = box
    mid, half = (x0 + x1) / 2, width / 2
    return (x0 < (l0 + l1) / 2 or (x0 < l1 and mid < half),
            x0 < c1 and x1 > c0,
            x1 > (r0 + r1) / 2 or (x1 > r0 and mid >= half))


def nearer_with_people(d: tuple[float, float, float], boxes, width: int, height: int,
                       hfov_deg: float) -> tuple[float, float, float]:
    """``d`` (left, centre, right) with each window no farther than the nearest person
    whose box counts in it (:func:`person_windows`)."""
    return fuse_people(d, boxes, width, height, hfov_deg)[0]


def fuse_people(d: tuple[float, float, float], boxes, width: int, height: int, hfov_deg: float):
    """(:func:`nearer_with_people`, which windows hold a person, each person's (range m,
    bearing rad left of the axis))."""
    focal = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    out, people, at = list(d), [False] * 3, []
    for box in boxes:
        r = person_range(box, focal, height)
        hits = person_windows(box, width)
        out = [min(v, r) if hit else v for v, hit in zip(out, hits)]
        people = [p or hit for p, hit in zip(people, hits)]
        at.append((r, -box_bearing(box, width, focal)))
    return (out[0], out[1], out[2]), (people[0], people[1], people[2]), tuple(at)


class WithPeople(ObstacleModel):
    """An obstacle model whose windows also see the people a person detector finds. Runs
    on the inference thread, the detector after the network, on the same frame."""
    threaded = True

    def __init__(self, model: ObstacleModel, detector: PersonDetector, hfov_deg: float = 90.0):
        self.model, self.detector, self.hfov_deg = model, detector, hfov_deg
        self.name = f"{model.name}+{detector.name}"
        self.backend = getattr(model, "backend", "python")

    def __call__(self, frame) -> WindowDistances:
        d = self.model(frame)
        h, w = frame.image.shape[:2]
        boxes = [det.box for det in self.detector(frame.image)]
        (left, centre, right), people, at = fuse_people(d.as_tuple(), boxes, w, h,
                                                        self.hfov_deg)
        return WindowDistances(d.t, left, centre, right, d.source, people, at)


def with_people(model: ObstacleModel | None, detector: str, hfov_deg: float = 90.0):
    """``model`` with the people ``detector`` finds (what ``--detector`` names:
    ``perception.people.make_detector``); the model itself for "none", and None (the
    simulator's oracle, which sees people exactly) stays None."""
    if model is None or detector == "none":
        return model
    from .people import make_detector
    return WithPeople(model, make_detector(detector), hfov_deg)


def bounded_by_ranges(d: tuple[float, float, float], r: Ranges, hfov_deg: float = 90.0
                      ) -> tuple[float, float, float]:
    """``d`` (left, centre, right) with each window no farther than the Multi-ranger says.

    The front sensor looks along the camera's axis, inside the centre window, so the window's
    nearest surface is no farther than its range. The side sensors look square to the left
    and right, out of the picture; a wall at ``s`` beside the drone is, along the side
    window's outermost ray (``hfov_deg``/2 off the axis), s / sin(hfov/2) away, and that is
    the most the window may read. For something beside the drone that does not reach into
    the picture (a box being passed, a person at the drone's side) the bound is a stand-in,
    on the safe side: that side reads near, and the drone does not slide into it."""
    left, centre, right = d
    edge = math.sin(math.radians(hfov_deg) / 2)
    if r.front is not None:
        centre = min(centre, r.front)
    if r.left is not None:
        left = min(left, r.left / edge)
    if r.right is not None:
        right = min(right, r.right / edge)
    return left, centre, right


class WithRanges(ObstacleModel):
    """An obstacle model bounded by a Multi-ranger deck's newest ranges (``ranges``: the
    drone's telemetry channel), when they are no older than ``max_age_s`` before the frame
    (the log streams them at 20 Hz; a frame stamped at capture may be older than the newest
    range, never the reverse by much)."""

    def __init__(self, model: ObstacleModel, ranges: Latest[Ranges], hfov_deg: float = 90.0,
                 max_age_s: float = 0.25):
        self.model, self.ranges = model, ranges
        self.hfov_deg, self.max_age_s = hfov_deg, max_age_s
        self.name, self.threaded, self.exact = f"{model.name}+multiranger", model.threaded, model.exact
        self.backend = getattr(model, "backend", "python")

    def __call__(self, frame) -> WindowDistances:
        d = self.model(frame)
        r = self.ranges.value  # an attribute read: safe from the inference thread
        if r is None or r.t < d.t - self.max_age_s:
            return d
        left, centre, right = bounded_by_ranges(d.as_tuple(), r, self.hfov_deg)
        return replace(d, left=left, centre=centre, right=right)
