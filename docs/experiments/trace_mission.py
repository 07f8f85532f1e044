"""Re-fly one mission of `eval missions` with a line per new frame reading: the simulator's
truth beside what the controller was given and did. A developer's aid, not part of the
application (it patches the controller and the simulated Crazyflie to look inside).

    MUJOCO_GL=egl python docs/experiments/trace_mission.py SEED MISSION [--no-walkers]
        [--set looming=1 --set closing.forget_s=2 …] [--multiranger] [--last 8]
        [--perception FILE]

MISSION is 1-based, as `eval missions --only` counts; the missions are the shipped maps'
(lab, ring, office), as `eval missions` makes them. `--set` takes what `eval missions --set`
does (FlightConfig's fields, closing.FIELD for ClosingConfig's).
Columns: t, true and estimated position (and yaw), NSIDORA's three readings, the exact
window distances, what the closing memory holds ahead, the zone, the chosen side, the
command, people flagged, the avoidance offset, the cross-track error, time cornered, leg;
with --multiranger (the deck fitted, its ranges bounding the readings) also its front, left
and right ranges.
"""
import argparse

import numpy as np

from groundstation import cli
from groundstation.control import flight as F
from groundstation.control.flight import FlightConfig
from groundstation.evaluation import missions as M
from groundstation.sim import crazyflie as C


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("seed", type=int)
    p.add_argument("mission", type=int)
    p.add_argument("--no-walkers", action="store_true")
    p.add_argument("--set", action="append", default=[], type=cli._config_setting,
                   metavar="FIELD=VALUE")
    p.add_argument("--multiranger", action="store_true")
    p.add_argument("--perception", default="models/nsidora.pt", metavar="FILE",
                   help="the NSIDORA checkpoint to fly on (default: the shipped one)")
    p.add_argument("--last", type=float, default=8.0, help="seconds before the end to print")
    a = p.parse_args()
    config = cli.with_settings(FlightConfig(), a.set)

    box, rows, last = {}, [], [None]
    init = C.SimCrazyflie.__init__

    def spy_init(self, *args, **kw):
        init(self, *args, **kw)
        box["sim"], box["world"] = self, kw.get("world")

    step = F.FlightController.step

    def spy_step(self, pose, d, now):
        cmd = step(self, pose, d, now)
        if d is not None and d.t != last[0]:
            last[0] = d.t
            b, cl = box["sim"].body, self.closing
            tl, tc, tr = box["world"].window_distances(b.x, b.y, b.z, b.yaw)
            ahead = cl.ahead - cl.flown if cl else float("inf")
            tof = ""
            if a.multiranger:
                r = box["world"].ranges(b.x, b.y, b.z, b.yaw)
                tof = f"tof F{r['front']:4.2f} L{r['left']:4.2f} R{r['right']:4.2f} "
            if self.grid:
                gl, gc, gr = self.grid.ranges(self.map_pose(pose))
                tof += f"grid L{gl:4.2f} C{gc:4.2f} R{gr:4.2f} " + \
                    ("" if self.grid.acting else "aside ")
                box["grid"] = self.grid
            rows.append((now, f"{now:6.2f} true ({b.x:6.2f},{b.y:6.2f}) est ({pose.x:6.2f},"
                         f"{pose.y:6.2f},{pose.yaw:6.1f}) read L{d.left:4.2f} C{d.centre:4.2f} "
                         f"R{d.right:4.2f} truth L{tl:4.2f} C{tc:4.2f} R{tr:4.2f} "
                         f"{tof}ahead {ahead:5.2f} "
                         f"{cmd.decision.zone:8s} side {self.arbiter.side:+.0f} vx {cmd.vx:+.2f} "
                         f"vy {cmd.vy:+.2f} yr {cmd.yaw_rate:+5.1f} ppl {int(any(d.people))} "
                         f"off {self.offset:+.2f} cross {cmd.progress.cross:+.2f} "
                         f"corn {self._cornered_s:.2f} leg {cmd.progress.leg}"))
        return cmd

    C.SimCrazyflie.__init__, F.FlightController.step = spy_init, spy_step
    missions = M.make_missions(["maps/lab.yaml", "maps/ring.yaml", "maps/office.yaml"],
                               max(a.mission, 100), a.seed, walkers=not a.no_walkers)
    M._init_worker(a.perception, "people", config, {"multiranger": a.multiranger})
    outcome = M.fly(missions[a.mission - 1])
    end = rows[-1][0] if rows else 0.0
    for t, line in rows:
        if t >= end - a.last:
            print(line)
    print(outcome.cause or "ok", outcome.flight_s)
    if "grid" in box:  # what the grid held at the end, against the world's own clearance
        g = box["grid"]
        flat = np.flatnonzero(g._value(np.arange(g.nx * g.ny), g._now) > g.cfg.occupied)
        xs = g.x0 + g.cfg.cell_m * (flat % g.nx + 0.5)
        ys = g.y0 + g.cfg.cell_m * (flat // g.nx + 0.5)
        z = box["sim"].body.z
        clear = np.array([box["world"].clearance(x, y, z) for x, y in zip(xs, ys)])
        print(f"grid at the end: {len(flat)} cells held; clearance there (m) "
              f"≤0.1: {(clear <= 0.1).sum()}, 0.1–0.3: {((clear > 0.1) & (clear <= 0.3)).sum()}, "
              f">0.3 (phantoms): {(clear > 0.3).sum()}")


if __name__ == "__main__":
    main()
