"""Re-fly one walk of `eval follow` and print, every 0.1 s of the walk, where the followed
person was and whether the camera saw them (the simulator's truth), with the other people
within 2 m; then each control step of the follower from --from seconds on, and the flight's
progress lines. A developer's aid, not part of the application (it wraps the simulated
world's and the follower's methods to look inside).

    MUJOCO_GL=egl python docs/experiments/trace_follow.py MAP SEED [--from S] [--multiranger]
        [--tracks T0 T1] [--near M]

MAP and SEED as `eval follow` names a walk (`--maps MAP --seed SEED --n 1`, with the
heading feed-forward). Columns of the truth: row, range (m), bearing (deg, left of the
camera's axis), seen / hidden (the line of sight is blocked) / outside (the picture), the
drone's x y, the person's x y, and (index, range, bearing, seen) of the others near.
Columns of a step: time, state, pose, the three obstacle readings, the follower's range,
the followed track's box (pixels; None: no track), command.

--tracks T0 T1: the tracker's tracks at each frame between T0 and T1 s ("TRK" lines: id,
``*`` for the target, hits, box, seen this frame, colour distance to the followed person,
the last colour jump). --near M: every 0.1 s from the start (the drone still on the floor),
the walkers within M m of the drone ("NEAR" lines: index, distance, bearing of the drone
from their walking direction, metres aside of their path, seconds waited for the drone).
"""
import argparse
import math

from groundstation.control import follow as CF
from groundstation.maps import load_map
from groundstation.perception import people as P
from groundstation.perception.nsidora import NSIDORA
from groundstation.sim import dryrun
from groundstation.sim import world as W


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("map")
    p.add_argument("seed", type=int)
    p.add_argument("--from", dest="from_s", type=float, default=None,
                   help="print the follower's steps from this time on (s)")
    p.add_argument("--multiranger", action="store_true", help="fit the simulated deck")
    p.add_argument("--tracks", nargs=2, type=float, metavar=("T0", "T1"),
                   help="print the tracker's tracks at each frame between these times (s)")
    p.add_argument("--near", type=float, metavar="M",
                   help="print the walkers within M metres of the drone every 0.1 s")
    a = p.parse_args()
    truth, steps = [], []

    views = W.MapWorld.person_views

    def person_views(self, x, y, z, yaw, *args, **kw):
        vs = views(self, x, y, z, yaw, *args, **kw)
        states = self.people_states()

        def seen(j):
            v = [v for v in vs if v.index == j]
            return "seen" if v and v[0].visible else ("hidden" if v else "outside")

        def bearing(qx, qy):
            return round((math.degrees(math.atan2(qy - y, qx - x)) - yaw + 180) % 360 - 180)

        px, py, _ = states[0]
        near = [(j, round(math.dist((x, y), (qx, qy)), 2), bearing(qx, qy), seen(j))
                for j, (qx, qy, _) in enumerate(states[1:], 1) if math.dist((x, y), (qx, qy)) < 2]
        truth.append((round(math.dist((x, y), (px, py)), 2), bearing(px, py), seen(0),
                      round(x, 2), round(y, 2), round(px, 2), round(py, 2), near))
        return vs

    step = CF.PersonFollower.step

    def follower_step(self, pose, track, distances, now):
        c = step(self, pose, track, distances, now)
        if a.from_s is not None and now >= a.from_s:
            box = track and [round(v) for v in track.box]
            steps.append((round(now, 2), c.state, round(pose.x, 2), round(pose.y, 2),
                          round(pose.yaw), distances and [round(v, 2) for v in distances.as_tuple()],
                          self.range and round(self.range, 2), box,
                          round(c.vx, 2), round(c.vy, 2), round(c.yaw_rate)))
        return c

    update = P.PersonTracker.update

    def tracker_update(self, t, dets, image=None):
        out = update(self, t, dets, image)
        if a.tracks and a.tracks[0] <= t <= a.tracks[1]:
            rows = []
            for tr in self.tracks:
                d = P.look_distance(self.target_look, tr.seen_look) \
                    if self.target_look is not None and tr.seen_look is not None and \
                    tr.t_seen == t else None
                rows.append(f"#{tr.id}{'*' if tr.id == self.target_id else ''} h{tr.hits} "
                            f"{[int(v) for v in tr.box]} seen={tr.t_seen == t} "
                            f"d={None if d is None else round(d, 2)} jump={round(tr.jump, 2)}")
            print(f"TRK {t:.2f} dets={len(dets)} | " + " | ".join(rows))
        return out

    advance, last_near = W.MapWorld.advance_to, [-1.0]

    def advance_to(self, t):
        advance(self, t)
        if a.near and self.drone_xyz and t - last_near[0] >= 0.1:
            last_near[0] = t
            dx, dy, dz = self.drone_xyz
            near = []
            for k, w in enumerate(self.walkers):
                x, y, heading, _ = w.where()
                d = math.dist((x, y), (dx, dy))
                if d < a.near:
                    b = math.degrees(math.atan2(*self._drone_relative(x, y, heading)[::-1]))
                    near.append(f"{k}: {d:.2f} m at {b:+.0f}°, aside {w.aside:+.2f} m, "
                                f"waited {w.waited:.1f} s")
            if near:
                print(f"NEAR {t:.1f} z={dz:.2f} |", " | ".join(near))

    W.MapWorld.person_views = person_views
    CF.PersonFollower.step = follower_step
    P.PersonTracker.update = tracker_update
    W.MapWorld.advance_to = advance_to
    lines = []
    r = dryrun.dry_run_follow(load_map(a.map), seed=a.seed, heading_model="models/heading.pt",
                              model=NSIDORA("models/nsidora.pt"), progress=lines.append,
                              multiranger=a.multiranger)
    for i, row in enumerate(truth):
        print(i, *row)
    for row in steps:
        print("step", *row)
    print("\n".join(lines))
    print(f"in view {r.in_view:.3f}, collisions {r.collisions} {r.crash_reason}")


if __name__ == "__main__":
    main()
