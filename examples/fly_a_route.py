"""`groundstation fly` from your own code: plan a route on a map and fly it with the whole
stack (camera, NSIDORA, the arbitration controller, the safety supervisor, cflib).

    groundstation sim serve --map maps/lab.yaml --video-port 19860 &
    python3 examples/fly_a_route.py udp://127.0.0.1:19850 http://127.0.0.1:19860/fpv.mjpg room231
"""
import asyncio
import sys
from pathlib import Path

from groundstation.camera import CaptureCamera, parse_source
from groundstation.drone import Drone
from groundstation.maps import load_map
from groundstation.mission import fly_to
from groundstation.perception.fusion import with_people
from groundstation.perception.nsidora import NSIDORA
from groundstation.planner import plan

MODELS = Path(__file__).resolve().parent.parent / "models"  # the shipped networks


async def main(uri: str, camera: str, goal: str) -> None:
    m = load_map("lab")  # a shipped map by name, or your own file
    route = plan(m, goal)  # from the map's first place, where the drone stands
    print(" -> ".join(p.id for p in route.places), f"({route.length:.1f} m)")
    # As `fly` sees: NSIDORA's windows, made nearer where the person detector finds someone.
    model = with_people(NSIDORA(MODELS / "nsidora.pt"), "people", 90.0)
    report = await fly_to(Drone(), uri, CaptureCamera(parse_source(camera)), model, m, route)
    print(f"landed {report.miss_m:.2f} m from {goal} after {report.flight_s:.1f} s")


if __name__ == "__main__":
    asyncio.run(main(*sys.argv[1:4]))
