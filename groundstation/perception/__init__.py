"""What the drone sees: obstacle distances (NSIDORA, and the simulator's oracle) and, later,
people and their heading. A model here is a plain callable on a frame, run off the event loop
by :func:`run_obstacle_perception`."""
from __future__ import annotations

import asyncio
import concurrent.futures
import math

from ..channels import Latest
from ..errors import GroundstationError
from ..types import Frame, WindowDistances


class PerceptionError(GroundstationError):
    exit_code = 7


class ObstacleModel:
    """Frame → WindowDistances. ``name`` is shown in progress lines; ``threaded`` models run
    on the inference thread, the others inline (too cheap to hand over)."""
    name = "model"
    threaded = True

    def __call__(self, frame: Frame) -> WindowDistances:
        raise NotImplementedError


class OracleDistances(ObstacleModel):
    """The simulator's exact window distances: only simulated frames carry them. For tests and
    dry runs before a trained model exists; a real drone never flies on it."""
    name = "oracle"
    threaded = False

    def __call__(self, frame: Frame) -> WindowDistances:
        if frame.truth is None:
            raise PerceptionError("the oracle perception needs the simulator's frames; on a real "
                                  "drone use a trained model")
        return WindowDistances(frame.t, *frame.truth.as_tuple(), self.name)


async def run_obstacle_perception(frames: Latest[Frame], model: ObstacleModel,
                                  out: Latest[WindowDistances]) -> None:
    """Estimate on each newest frame (skipping any that arrive meanwhile) and publish the
    result stamped with the frame's capture time, so its age counts from the camera."""
    loop = asyncio.get_running_loop()
    pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="inference") \
        if model.threaded else None
    seen = frames.version
    try:
        while True:
            frame = await frames.next(seen)
            seen = frames.version
            result = await loop.run_in_executor(pool, model, frame) if pool else model(frame)
            if not all(math.isfinite(v) or v == math.inf for v in result.as_tuple()):
                raise PerceptionError(f"{model.name} returned {result.as_tuple()} for frame "
                                      f"{frame.seq}: not finite")
            out.publish(result)
    finally:
        if pool:
            pool.shutdown(wait=False, cancel_futures=True)
