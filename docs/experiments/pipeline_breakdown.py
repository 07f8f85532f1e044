"""Where a frame's time goes in `bench pipeline`'s follow flight: the people pipeline's call
(wall and CPU), the hand-off from its thread to the control step, the control step, and the
step's command to its setpoint on the wire. A developer's aid, not part of the application
(it wraps the people pipeline and the follower to time them).

    MUJOCO_GL=egl python docs/experiments/pipeline_breakdown.py [--apart] [--detector people]

--apart: the simulator in its own process (`bench.pipeline.run_apart`), else in-process.
Prints the bench's own latency figures, then p50 / p90 / p99 of each part in ms.
"""
import argparse
import time

import numpy as np

from groundstation import following as F
from groundstation.control import follow as CF


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--apart", action="store_true")
    p.add_argument("--detector", default="people")
    a = p.parse_args()

    ends, work, steps = {}, [], []
    run_people = F.run_person_perception

    async def timed_people(frames, perception, out, then=None):
        class Timed:
            name = perception.name

            def __call__(self, frame):
                t0, c0 = time.monotonic(), time.thread_time()
                result = perception(frame)
                ends[frame.t] = time.monotonic()
                work.append((ends[frame.t] - t0, time.thread_time() - c0))
                return result
        await run_people(frames, Timed(), out, then)

    step = CF.PersonFollower.step

    def timed_step(self, pose, track, d, now):
        t0 = time.monotonic()
        cmd = step(self, pose, track, d, now)
        steps.append((t0, time.monotonic(), track.t if track is not None and track.seen
                      else None))
        return cmd

    F.run_person_perception, CF.PersonFollower.step = timed_people, timed_step
    from groundstation.bench import pipeline
    r = (pipeline.run_apart if a.apart else pipeline.run_in_process)(detector=a.detector)
    print({k: round(v, 1) if isinstance(v, float) else v for k, v in r.items()
           if k.startswith(("latency", "gap")) or k == "error"})

    first = {}  # each sighting's frame time → the first control step that acted on it
    for t0, t1, frame_t in steps:
        if frame_t is not None and frame_t not in first:
            first[frame_t] = t0
    parts = {
        "people pipeline, wall": [w for w, _ in work],
        "people pipeline, CPU": [c for _, c in work],
        "its end → the control step": [first[t] - ends[t] for t in first if t in ends],
        "the control step": [t1 - t0 for t0, t1, _ in steps],
    }
    for name, values in parts.items():
        if values:
            q = np.percentile(np.asarray(values) * 1000, [50, 90, 99])
            print(f"  {name:<30} {q[0]:6.2f} {q[1]:6.2f} {q[2]:6.2f} ms  ({len(values)})")


if __name__ == "__main__":
    main()
