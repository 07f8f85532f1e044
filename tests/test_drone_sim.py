"""The Drone API through real cflib against the simulated Crazyflie (sim://, lockstep)."""
import asyncio
import math

import pytest

from groundstation.drone import Drone
from groundstation.errors import ConnectError, PreflightError
from groundstation.sim import OpenSpace


async def connected(uri, **kw):
    drone = Drone(**kw)
    await drone.connect(uri, timeout=5.0)
    return drone


async def streaming_at_1m(uri):
    """A drone in stream mode (50 Hz), checked and hovering at 1 m."""
    drone = await connected(uri, mode="stream", rate_hz=50.0)
    try:
        await drone.preflight()
        await drone.takeoff(1.0)
    except BaseException:
        await drone.disconnect()
        raise
    return drone


def test_connect_reads_tocs_and_params(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            return dict(drone.params), drone.cf.log.toc.toc
        finally:
            await drone.disconnect()

    (params, log_toc), sim = lockstep(flight)
    assert params["deck.bcFlow2"] == "1"
    assert params["stabilizer.estimator"] == "2"
    assert params["commander.enHighLevel"] == "1"
    for group in ("stabilizer", "stateEstimate", "kalman", "pm", "range", "supervisor"):
        assert group in log_toc, group
    assert {"x", "y", "z", "vx", "yaw"} <= set(log_toc["stateEstimate"])
    assert {"varPX", "varPY", "varPZ"} <= set(log_toc["kalman"])
    assert log_toc["pm"]["vbat"].ctype == "float"
    assert log_toc["range"]["zrange"].ctype == "uint16_t"
    assert sim.stats["malformed"] == 0


def test_param_write_echo_and_read_only_refused(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            echoed = await drone.set_param("pid_attitude.roll_kp", 7.25)
            with pytest.raises(AttributeError):
                drone.cf.param.set_value("deck.bcFlow2", 0)  # cflib refuses on its side
            # A raw write to the read-only id must be refused by the firmware side too.
            from cflib.crtp.crtpstack import CRTPPacket
            ident = drone.cf.param.toc.get_element_by_complete_name("deck.bcFlow2").ident
            pk = CRTPPacket()
            pk.set_header(2, 2)
            pk.data = bytes([ident & 0xFF, ident >> 8, 0])
            drone.cf.send_packet(pk)
            await asyncio.sleep(0.1)
            return echoed
        finally:
            await drone.disconnect()

    echoed, sim = lockstep(flight)
    assert float(echoed) == pytest.approx(7.25)
    assert sim._params["pid_attitude.roll_kp"].value == pytest.approx(7.25)
    assert sim._params["deck.bcFlow2"].value == 1
    assert sim.stats["refused_read_only"] == 1


def test_connect_times_out_when_nothing_answers():
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # a port that swallows datagrams and never answers
    port = s.getsockname()[1]

    async def main():
        drone = Drone()
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        with pytest.raises(ConnectError, match="no answer"):
            await drone.connect(f"udp://127.0.0.1:{port}", timeout=0.5)
        return loop.time() - t0

    try:
        elapsed = asyncio.run(main())
    finally:
        s.close()
    assert 0.5 <= elapsed < 3.0


@pytest.mark.parametrize("uri, hint", [
    ("bogus://nowhere", "No driver found"),
    ("radio://0/80/2M/E7E7E7E7E7", "Crazyradio"),  # no Crazyradio on this machine
])
def test_unusable_uri_is_a_quick_one_line_error(uri, hint):
    async def main():
        with pytest.raises(ConnectError) as info:
            await Drone().connect(uri, timeout=3.0)
        return str(info.value)

    message = asyncio.run(main())
    assert uri in message and hint in message and "\n" not in message


def test_telemetry_rates(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri, telemetry_hz=50)
        try:
            counts = {"pose": 0, "status": 0}

            async def count(name, stream):
                async for _ in stream:
                    counts[name] += 1
            tasks = [asyncio.create_task(count("pose", drone.telemetry.pose())),
                     asyncio.create_task(count("status", drone.telemetry.status()))]
            await asyncio.sleep(0.2)
            counts.update(pose=0, status=0)
            await asyncio.sleep(2.0)
            for t in tasks:
                t.cancel()
            return counts, drone.telemetry.pose_channel.value
        finally:
            await drone.disconnect()

    (counts, pose), _ = lockstep(flight)
    assert 95 <= counts["pose"] <= 105  # 50 Hz for 2 s
    assert 19 <= counts["status"] <= 21  # 10 Hz
    assert pose.fw_ms > 0 and pose.t > 0


def test_takeoff_hover_move_and_land(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            await drone.preflight(start=(1.0, 2.0, 90.0))
            top = await drone.takeoff(1.0)
            at_top = sim.truth()
            drone.set_hover(vx=0.5)  # forward = +y at yaw 90°
            await asyncio.sleep(4.0)
            drone.set_hover(0.0)
            await asyncio.sleep(1.5)
            moved = sim.truth()
            pose = drone.telemetry.pose_channel.value
            await drone.land()
            return top, at_top, moved, pose, sim.truth()
        finally:
            await drone.disconnect()

    (top, at_top, moved, pose, end), sim = lockstep(flight, start=(1.0, 2.0, 0.0, 90.0))
    assert top.z == pytest.approx(1.0, abs=0.1)
    assert at_top["z"] == pytest.approx(1.0, abs=0.1) and at_top["motors"]
    assert moved["y"] - at_top["y"] == pytest.approx(2.1, abs=0.25)  # 4 s at 0.5 m/s + lag
    assert abs(moved["x"] - at_top["x"]) < 0.1
    assert pose.y == pytest.approx(moved["y"], abs=0.15)  # the estimate follows the truth
    assert pose.yaw == pytest.approx(90.0, abs=3.0)
    assert end["on_ground"] and not end["motors"] and not end["crashed"] and not end["locked"]
    assert not [e for e in sim.events if "crash" in e[1]]


def test_stream_sends_a_changed_setpoint_at_once_and_keeps_its_rate(lockstep):
    async def flight(uri, sim):
        drone = await streaming_at_1m(uri)
        loop = asyncio.get_running_loop()
        try:
            await asyncio.sleep(0.5)
            changes = []
            for k in range(10):
                await asyncio.sleep(0.0137)  # off the stream's 20 ms grid
                changes.append(loop.time())
                drone.set_hover(vx=0.02 * (k + 1))
            await asyncio.sleep(0.3)
            drone.set_hover(vx=0.2)  # the same again: nothing extra to send
            same = loop.time()
            await asyncio.sleep(0.3)
            return changes, same, list(drone.send_times)
        finally:
            await drone.land()
            await drone.disconnect()

    (changes, same, sends), _ = lockstep(flight)
    import bisect
    for t in changes:  # each change went out within a millisecond
        assert sends[bisect.bisect_left(sends, t)] - t < 0.001
    steady = [b - a for a, b in zip(sends, sends[1:]) if a > changes[-1] + 0.01]
    assert max(steady) == pytest.approx(0.02, abs=0.003)  # then back to 50 Hz
    assert min(b - a for a, b in zip(sends, sends[1:]) if a >= same - 0.001) > 0.015


def test_landing_right_after_a_new_setpoint_stops_the_stream(lockstep):
    # A new setpoint wakes the stream in the same loop iteration as the landing cancels it.
    # With asyncio.wait_for (Python 3.11) the cancel was swallowed: the stream sent on and
    # land() waited for it for ever, the drone hovering until its battery was flat.
    async def flight(uri, sim):
        drone = await streaming_at_1m(uri)
        loop = asyncio.get_running_loop()
        try:
            await asyncio.sleep(0.2137)  # off the stream's 20 ms grid
            drone.set_hover(yaw_rate=30.0)
            started = loop.time()
            await asyncio.wait_for(drone.land(), 10.0)
            return loop.time() - started, sim.truth()
        finally:
            await drone.disconnect()

    (took, end), _ = lockstep(flight)
    assert took < 5.0 and end["on_ground"] and not end["motors"]


def test_watchdog_levels_then_locks_when_stream_stops(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri, mode="stream")
        try:
            await drone.preflight()
            await drone.takeoff(1.0)
            drone.set_hover(vx=0.4)
            await asyncio.sleep(1.0)
            await drone._stop_stream()  # the ground station "hangs": no more setpoints
            stopped = asyncio.get_running_loop().time()
            await asyncio.sleep(1.0)
            mid = sim.truth()
            await asyncio.sleep(2.0)
            return stopped, mid, sim.truth()
        finally:
            await drone.emergency_stop()
            await drone.disconnect()

    (stopped, mid, end), sim = lockstep(flight)
    kinds = [(t, what) for t, what in sim.events]
    level = [t for t, w in kinds if "levelled" in w]
    lock = [t for t, w in kinds if w.startswith("locked: commander watchdog")]
    assert level and level[0] - stopped == pytest.approx(0.5, abs=0.05)
    assert mid["motors"] and mid["z"] == pytest.approx(1.0, abs=0.1)  # levelled, still up
    assert lock and lock[0] - stopped == pytest.approx(2.0, abs=0.05)
    assert end["locked"] and not end["motors"] and end["on_ground"]
    assert end["crashed"]  # a motor stop at 1 m: the drone falls


def test_onboard_mode_hovers_when_the_ground_station_goes_silent(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri)  # onboard segments, the default
        try:
            await drone.preflight()
            await drone.takeoff(1.0)
            drone.set_hover(vx=0.4)
            await asyncio.sleep(2.0)
            moving = sim.truth()
            await drone._stop_stream()  # the ground station "hangs": no more segments
            await asyncio.sleep(0.5)
            stopped = sim.truth()
            await asyncio.sleep(3.0)
            return moving, stopped, sim.truth()
        finally:
            await drone.land()
            await drone.disconnect()

    (moving, stopped, later), sim = lockstep(flight)
    assert moving["vx"] == pytest.approx(0.4, abs=0.05)  # segments fly the commanded speed
    assert later["motors"] and not later["locked"] and not later["crashed"]
    assert later["z"] == pytest.approx(1.0, abs=0.05)
    assert math.dist((later["x"], later["y"]), (stopped["x"], stopped["y"])) < 0.05  # hovering
    assert stopped["x"] - moving["x"] < 0.4 * 0.3 + 0.15  # coasted at most one segment
    assert not [w for _, w in sim.events if "watchdog" in w]


def test_emergency_stop_locks_and_preflight_refuses(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            await drone.preflight()
            await drone.takeoff(0.5)
            await drone.emergency_stop()
            await asyncio.sleep(1.0)
            with pytest.raises(PreflightError, match="locked"):
                await drone.preflight()
            return sim.truth()
        finally:
            await drone.disconnect()

    end, sim = lockstep(flight)
    assert end["locked"] and not end["motors"] and end["on_ground"]
    assert any("emergency stop" in w for _, w in sim.events)


@pytest.mark.parametrize("options, reason", [
    ({"flow_deck": False}, "no Flow deck detected"),
    ({"battery_soc": 0.03}, "battery at 3"),
])
def test_preflight_refuses_unfit_drone(lockstep, options, reason):
    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            with pytest.raises(PreflightError, match=reason):
                await drone.preflight()
        finally:
            await drone.disconnect()
        return True

    ok, sim = lockstep(flight, **options)
    assert ok and not sim.body.motors


def test_multiranger_ranges_reach_telemetry(lockstep):
    class Wall(OpenSpace):
        def ranges(self, x, y, z, yaw):
            return {"front": 1.25, "left": 0.5}

    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            return await asyncio.wait_for(drone.telemetry.ranges_channel.next(), 1.0)
        finally:
            await drone.disconnect()

    ranges, _ = lockstep(flight, multiranger=True, world=Wall())
    assert ranges.front == pytest.approx(1.25, abs=0.002)
    assert ranges.left == pytest.approx(0.5, abs=0.002)
    assert ranges.back is None  # nothing within reach


def test_collision_reported_by_world_ends_flight_as_crash(lockstep):
    class WallAtX(OpenSpace):
        def collision(self, x, y, z):
            return "hit the wall at x = 1.5 m" if x > 1.5 else None

    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            await drone.preflight()
            await drone.takeoff(0.8)
            drone.set_hover(vx=0.8)
            await asyncio.sleep(4.0)
            return sim.truth()
        finally:
            await drone.emergency_stop()
            await drone.disconnect()

    end, sim = lockstep(flight, world=WallAtX())
    assert end["crashed"] and not end["motors"] and end["on_ground"]
    assert sim.crash_reason == "hit the wall at x = 1.5 m"
    assert end["x"] < 1.6


def test_same_seed_same_flight(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            await drone.preflight()
            await drone.takeoff(1.0)
            for vx, vy in ((0.5, 0.0), (0.0, 0.5), (-0.3, 0.2)):
                drone.set_hover(vx, vy)
                await asyncio.sleep(2.0)
            return sim.truth(), drone.telemetry.pose_channel.value
        finally:
            await drone.disconnect()

    (a, pa), _ = lockstep(flight, seed=5)
    (b, pb), _ = lockstep(flight, seed=5)
    (c, pc), _ = lockstep(flight, seed=6)
    assert math.hypot(a["x"] - b["x"], a["y"] - b["y"]) < 0.02
    drift = lambda truth, pose: (pose.x - truth["x"], pose.y - truth["y"])
    da, db, dc = drift(a, pa), drift(b, pb), drift(c, pc)
    assert math.dist(da, db) < 0.01  # same seed: the same drift
    assert math.dist(da, dc) > 1e-4  # another seed: another drift


def test_link_quality_and_latency_reach_telemetry(lockstep):
    async def flight(uri, sim):
        drone = await connected(uri)
        try:
            seen = []
            async for link in drone.telemetry.link():
                seen.append(link)
                if any(s.quality is not None for s in seen) and any(
                        s.latency_ms is not None for s in seen):
                    break
            return seen
        finally:
            await drone.disconnect()

    seen, _ = lockstep(flight)
    assert all(s.connected for s in seen)
    assert max(s.quality or 0 for s in seen) == 100.0
    assert min(s.latency_ms for s in seen if s.latency_ms is not None) >= 0


def test_a_caller_cancelled_while_stopping_the_stream_is_cancelled(lockstep):
    async def flight(uri, sim):
        drone = await streaming_at_1m(uri)
        try:
            stopping = asyncio.create_task(drone._stop_stream())
            await asyncio.sleep(0)
            stopping.cancel()
            try:
                await stopping
                return "finished"
            except asyncio.CancelledError:
                return "cancelled"
        finally:
            await drone.land()
            await drone.disconnect()

    outcome, _ = lockstep(flight)
    assert outcome == "cancelled"
