"""What NSIDORA sees, without flying: the camera's frames (the FPV receiver, a file or a
stream) and the three window distances of each, with the zone the flight would act on.

    python3 examples/obstacle_distances.py 0                       # the FPV receiver
    python3 examples/obstacle_distances.py runs/flight1/video.avi  # a recorded flight
"""
import asyncio
import sys
from pathlib import Path

from groundstation.camera import CaptureCamera, parse_source
from groundstation.perception.discretization import Discretization
from groundstation.perception.nsidora import NSIDORA

MODELS = Path(__file__).resolve().parent.parent / "models"  # the shipped networks

ZONES = Discretization()  # the shipped model's: danger under 0.5 m, safe from 2 m


def zone(d: float) -> str:
    return "danger" if d < ZONES.d_low else "safe" if d >= ZONES.d_high else "decision"


async def frames_of(camera):
    """The camera's frames as they come (the newest, if inference falls behind), until its
    source ends."""
    version = 0
    while True:
        try:
            frame = await asyncio.wait_for(camera.frames.next(version), timeout=0.5)
        except TimeoutError:
            if camera.ended:
                return
            continue
        version = camera.frames.version
        yield frame


async def main(source: str, frames: int) -> None:
    model = NSIDORA(MODELS / "nsidora.pt")  # batch-1 on the fastest runtime here
    camera = CaptureCamera(parse_source(source))
    await camera.start()
    try:
        seen = 0
        async for frame in frames_of(camera):
            d = await asyncio.to_thread(model, frame)  # inference off the event loop
            print(f"frame {frame.seq:5d}  left {d.left:5.2f}  centre {d.centre:5.2f}  "
                  f"right {d.right:5.2f} m  ({zone(min(d.left, d.centre, d.right))})")
            seen += 1
            if seen >= frames:
                break
    finally:
        await camera.close()


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1] if len(sys.argv) > 1 else "0",
                     int(sys.argv[2]) if len(sys.argv) > 2 else 100))
