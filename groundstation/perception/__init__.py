"""What the drone sees: obstacle distances (NSIDORA, and the simulator's oracle) and, later,
people and their heading. A model here is a plain callable on a frame, run off the event loop
by :func:`run_obstacle_perception`."""
from __future__ import annotations

import abc
import asyncio
import concurrent.futures
from dataclasses import replace

from ..channels import Latest
from ..errors import PerceptionError
from ..types import Frame, WindowDistances


class ObstacleModel(abc.ABC):
    """Frame → WindowDistances. ``name`` is shown in progress lines; ``threaded`` models run
    on the inference thread, the others inline (too cheap to hand over); ``exact`` ones (the
    simulator's truth) need no second-guessing by the controller (control/closing.py)."""
    name = "model"
    threaded = True
    exact = False

    @abc.abstractmethod
    def __call__(self, frame: Frame) -> WindowDistances:
        """The three window distances seen in ``frame``, stamped with its capture time."""

    def watch_poses(self, poses) -> None:
        """Hand the model the drone's state-estimate channel (``Latest[Pose]``), for models
        that read the drone's own motion (NSIDORA's motion variant); a wrapper hands it on to
        the model it wraps."""
        watch = getattr(getattr(self, "model", None), "watch_poses", None)
        if watch is not None:  # a duck-typed model of a user's own may have none
            watch(poses)


class WithCue(ObstacleModel):
    """``model``'s distances, with one more field (``field``) stamped from the same frame by
    ``cue.update(t, image)``: a motion cue measured beside the network (looming.py,
    parallax.py), which the controller turns into a distance with its own motion."""
    field = ""

    def __init__(self, model: ObstacleModel, cue):
        self.model, self.cue = model, cue
        self.name, self.threaded, self.exact = model.name, model.threaded, model.exact

    def __call__(self, frame: Frame) -> WindowDistances:
        return replace(self.model(frame), **{self.field: self.cue.update(frame.t, frame.image)})


class OracleDistances(ObstacleModel):
    """The simulator's exact window distances: only simulated frames carry them. For tests and
    dry runs before a trained model exists; a real drone never flies on it."""
    name = "oracle"
    threaded = False
    exact = True

    def __call__(self, frame: Frame) -> WindowDistances:
        if frame.truth is None:
            raise PerceptionError("the oracle perception needs the simulator's frames; on a real "
                                  "drone use a trained model")
        return WindowDistances(frame.t, *frame.truth.as_tuple(), self.name)


async def run_obstacle_perception(frames: Latest[Frame], model: ObstacleModel,
                                  out: Latest[WindowDistances]) -> None:
    """Estimate on each newest frame (skipping any that arrive meanwhile) and publish the
    result stamped with the frame's capture time, so its age counts from the camera. Whether
    the numbers make sense is the safety supervisor's call; a model that raises ends this
    task with a PerceptionError."""
    await run_on_newest(frames, model, out, "inference" if model.threaded else None)


async def run_on_newest(frames: Latest[Frame], work, out: Latest, thread: str | None,
                        then: Latest[Frame] | None = None) -> None:
    """``out.publish(work(frame))`` for each newest frame, on a thread named ``thread`` (None:
    inline, for work too cheap to hand over), and the frame handed on to ``then`` after it. A
    GroundstationError from ``work`` ends the task as it is; anything else as a
    PerceptionError naming ``work.name`` and the frame."""
    from ..errors import GroundstationError
    loop = asyncio.get_running_loop()
    pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix=thread) if thread \
        else None
    seen = frames.version
    try:
        while True:
            frame = await frames.next(seen)
            seen = frames.version
            try:
                result = await loop.run_in_executor(pool, work, frame) if pool else work(frame)
            except GroundstationError:
                raise
            except Exception as exc:  # noqa: BLE001 - any model failure is a perception failure
                raise PerceptionError(f"{work.name} failed on frame {frame.seq}: "
                                      f"{exc.__class__.__name__}: {exc}") from exc
            out.publish(result)
            if then is not None:
                then.publish(frame)
    finally:
        if pool:
            pool.shutdown(wait=False, cancel_futures=True)
