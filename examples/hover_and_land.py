"""Take off, fly 1.5 m forward on the Flow deck's estimate, land: the Drone API alone.

    groundstation sim serve &                          # or a real Crazyflie:
    python3 examples/hover_and_land.py udp://127.0.0.1:19850
    python3 examples/hover_and_land.py radio://0/80/2M/E7E7E7E7E7
"""
import asyncio
import sys

from groundstation.drone import Drone


async def main(uri: str) -> None:
    drone = Drone()  # mode="onboard": a dropped link leaves it hovering, not falling
    await drone.connect(uri, timeout=5)
    try:
        status = await drone.preflight(start=(0.0, 0.0, 0.0))  # Flow deck, battery, not locked
        print(f"battery {status.vbat:.2f} V; taking off")
        await drone.takeoff(1.0)
        drone.set_hover(vx=0.3)  # forward at 0.3 m/s, holding 1.0 m
        async for pose in drone.telemetry.pose():
            if pose.x > 1.5:
                break
        print(f"at x = {pose.x:.2f} m; landing")
        await drone.land()
    finally:
        await drone.disconnect()


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1] if len(sys.argv) > 1 else "udp://127.0.0.1:19850"))
