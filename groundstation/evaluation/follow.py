"""``groundstation eval follow``: the follow dry run over many generated walks, with and
without the heading feed-forward (the ablation), each walk flown by the code of
``follow --dry-run`` (HOG, tracker, heading network, NSIDORA, cflib) on simulated time.

Per walk: the share of the walk the person was in the camera's view (truth), the mean
|true distance − set distance| while in view, collisions. Walks are seeded: the same seed
gives the same walk, walker and world to both arms of the ablation.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import fly_all, stop_if_interrupted


@dataclass
class Walk:
    map: str
    seed: int
    feed_forward: bool


@dataclass
class WalkOutcome:
    map: str
    seed: int
    feed_forward: bool
    in_view: float
    distance_error_m: float
    collisions: int
    walk_m: float
    error: str | None
    wall_s: float


_SETUP: dict = {}


def _init(detector: str, heading: str | None, perception: str, kit: dict | None = None) -> None:
    """``kit``: the simulated drone's, as dry_run_follow's keywords (camera_latency,
    multiranger, relocalise)."""
    _SETUP.update(detector=detector, heading=heading, perception=perception, kit=dict(kit or {}))


def follow_one(walk: Walk) -> WalkOutcome:
    from ..maps import load_map
    from ..perception.nsidora import NSIDORA
    from ..sim.dryrun import dry_run_follow
    s = _SETUP
    model = None if s["perception"] == "oracle" else NSIDORA(s["perception"])
    r = dry_run_follow(load_map(walk.map), seed=walk.seed, detector=s["detector"],
                       heading_model=s["heading"], model=model,
                       feed_forward=walk.feed_forward, progress=lambda line: None,
                       **s.get("kit", {}))
    stop_if_interrupted(r.error)
    return WalkOutcome(Path(walk.map).stem, walk.seed, walk.feed_forward, r.in_view,
                       r.distance_error_m, r.collisions, r.walk_m,
                       str(r.error) if r.error else None, r.wall_s)


def evaluate(maps: list[str], n: int, seed: int, detector: str, heading: str | None,
             perception: str, jobs: int = 2, ablation: bool = True, progress=print,
             out: str | None = None, camera_latency: float = 0.0,
             multiranger: bool = False, relocalise: bool = False) -> dict:
    walks = [Walk(m, seed + k, ff) for m in maps for k in range(n)
             for ff in ((True, False) if ablation and heading else (heading is not None,))]
    wall0 = time.monotonic()
    outcomes: list[WalkOutcome] = []

    def done(o: WalkOutcome):
        outcomes.append(o)
        progress(f"{len(outcomes):3d}/{len(walks)} {o.map} seed {o.seed} "
                 f"{'with' if o.feed_forward else 'without'} feed-forward: in view "
                 f"{100 * o.in_view:.0f} %, distance error {o.distance_error_m:.2f} m, "
                 f"collisions {o.collisions}" + (f" ({o.error})" if o.error else ""))

    kit = {"camera_latency": camera_latency, "multiranger": multiranger,
           "relocalise": relocalise}
    fly_all(follow_one, walks, jobs, _init, (detector, heading, perception, kit), done)
    result = {"walks": len(outcomes), "wall_s": time.monotonic() - wall0, "detector": detector,
              "heading": heading, "perception": perception, "camera_latency_s": camera_latency,
              "multiranger": multiranger, "relocalise": relocalise}
    for ff in (True, False):
        arm = [o for o in outcomes if o.feed_forward == ff]
        if not arm:
            continue
        key = "feed_forward" if ff else "no_feed_forward"
        errs = [o.distance_error_m for o in arm if np.isfinite(o.distance_error_m)]
        result[key] = {
            "walks": len(arm), "in_view": float(np.mean([o.in_view for o in arm])),
            "in_view_min": float(min(o.in_view for o in arm)),
            "walks_in_view_90": int(sum(o.in_view >= 0.9 for o in arm)),
            "distance_error_m": float(np.mean(errs)) if errs else None,
            "collisions": int(sum(o.collisions for o in arm)),
            "per_map": {m: float(np.mean([o.in_view for o in arm if o.map == m]))
                        for m in sorted({o.map for o in arm})}}
    main = result.get("feed_forward") or result.get("no_feed_forward")
    result.update(in_view=main["in_view"], distance_error_m=main["distance_error_m"],
                  collisions=main["collisions"])
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        with open(Path(out) / "walks.jsonl", "w") as fh:
            for o in outcomes:
                fh.write(json.dumps(asdict(o)) + "\n")
    return result
