"""The simulated firmware on its own: packets in, packets out, no cflib."""
import random
import struct

import pytest

from groundstation.sim.crazyflie import DT, SimCrazyflie, Trajectory


def wire(sim):
    out = []
    sim.add_sink(lambda header, data: out.append((header, data)))
    return out


def test_link_source_and_protocol_version():
    sim = SimCrazyflie()
    out = wire(sim)
    sim.handle_packet(0xF1, b"\x00")
    sim.handle_packet(0xD1, b"\x00")
    assert (0xF1, b"Bitcraze Crazyflie") in out
    assert (0xD1, bytes([0, 12])) in out


def test_log_block_errors_match_firmware():
    sim = SimCrazyflie()
    out = wire(sim)
    toc = sim.log_toc
    x = toc.by_name("stateEstimate.x").ident
    floats = b"".join(bytes([7]) + struct.pack("<H", x) for _ in range(7))  # 28 bytes > 26
    sim.handle_packet(0x51, bytes([6, 1]) + floats)
    assert out[-1] == (0x51, bytes([6, 1, 7]))  # E2BIG
    sim.handle_packet(0x51, bytes([6, 2, 7]) + struct.pack("<H", 9999))
    assert out[-1] == (0x51, bytes([6, 2, 2]))  # ENOENT
    sim.handle_packet(0x51, bytes([6, 3, 7]) + struct.pack("<H", x))
    sim.handle_packet(0x51, bytes([6, 3, 7]) + struct.pack("<H", x))
    assert out[-1] == (0x51, bytes([6, 3, 17]))  # EEXIST
    sim.handle_packet(0x51, bytes([3, 3, 2]))  # start at 20 ms
    out.clear()
    sim.advance_to(1.0)
    data = [d for h, d in out if h == 0x52]
    assert len(data) == 50
    ts = [int.from_bytes(d[1:4], "little") for d in data]
    assert ts[1] - ts[0] == 20 and ts[-1] == pytest.approx(1000, abs=5)


def test_fuzzed_packets_never_raise_and_are_counted():
    sim = SimCrazyflie(seed=9)
    wire(sim)
    rng = random.Random(1234)
    for _ in range(20000):
        header = rng.randrange(256)
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 31)))
        sim.handle_packet(header, data)
        if rng.random() < 0.01:
            sim.advance_to(sim.t + 0.05)
    assert sim.stats["packets"] == 20000
    assert sim.stats["malformed"] + sim.stats["unknown"] > 1000
    # It still answers the connection handshake afterwards.
    out = wire(sim)
    sim.handle_packet(0xF1, b"\x00")
    assert (0xF1, b"Bitcraze Crazyflie") in out


def test_trajectory_reaches_goal_at_rest():
    traj = Trajectory.plan(0.0, (0, 0, 0.5), (0.3, 0, 0), (0, 0, 0), (2.0, 1.0, 1.0), 0, 90, 3.0,
                           "goto")
    pos, vel, yaw = traj.sample(3.0)
    assert pos == pytest.approx([2.0, 1.0, 1.0])
    assert vel == pytest.approx([0, 0, 0])
    assert yaw == pytest.approx(90)
    pos0, vel0, _ = traj.sample(0.0)
    assert pos0 == pytest.approx([0, 0, 0.5]) and vel0 == pytest.approx([0.3, 0, 0])


def hover(sim, vx=0.0, z=1.0):
    sim.handle_packet(0x70, struct.pack("<Bffff", 10, vx, 0.0, 0.0, z))


def test_zero_thrust_legacy_setpoint_stops_motors_and_drops_the_drone():
    sim = SimCrazyflie()
    for _ in range(300):  # 3 s of hover setpoints at 100 Hz
        hover(sim)
        sim.advance_to(sim.t + 0.01)
    assert sim.body.z == pytest.approx(1.0, abs=0.02) and sim.flying
    sim.handle_packet(0x30, struct.pack("<fffH", 0, 0, 0, 0))  # what cflib's close_link sends
    sim.advance_to(sim.t + 1.0)
    assert not sim.body.motors and sim.body.on_ground and sim.crashed


def test_battery_sags_under_thrust_and_drains():
    sim = SimCrazyflie()
    idle = sim.battery.voltage()
    for _ in range(200):
        hover(sim)
        sim.advance_to(sim.t + 0.01)
    loaded = sim.battery.voltage()
    soc = sim.battery.soc
    for _ in range(6000):  # one minute of hover
        hover(sim)
        sim.advance_to(sim.t + 0.01)
    assert idle - loaded > 0.15
    assert sim.battery.soc < soc - 0.1
    assert sim.battery.voltage() < loaded


def test_supervisor_bitfield_and_hl_priority():
    sim = SimCrazyflie()
    out = wire(sim)
    sim.handle_packet(0x90, bytes([0x0C]))
    bits = int.from_bytes(out[-1][1][1:3], "little")
    assert bits & 0b1111 == 0b1111 and not bits & (1 << 4)  # armed, can fly, not flying
    sim.handle_packet(0x80, struct.pack("<BBff?f", 7, 0, 1.0, 0.0, True, 2.0))  # takeoff
    sim.advance_to(sim.t + 2.5)
    assert sim.body.z == pytest.approx(1.0, abs=0.03)
    hover(sim, vx=0.5, z=1.0)  # a low-level setpoint pre-empts the planner
    sim.handle_packet(0x80, struct.pack("<BBBBfffff", 12, 0, 0, 0, 3.0, 0, 1.0, 0, 2.0))
    assert sim.hl is None  # go_to ignored until notify-setpoint-stop
    sim.handle_packet(0x71, struct.pack("<BI", 0, 0))
    sim.handle_packet(0x80, struct.pack("<BBBBfffff", 12, 0, 0, 0, 3.0, 0, 1.0, 0, 2.0))
    sim.advance_to(sim.t + 2.5)
    ex, _, ez, _ = sim.estimate.position(sim.body)
    assert (ex, ez) == pytest.approx((3.0, 1.0), abs=0.03)  # the planner flies the estimate
    assert sim.body.x == pytest.approx(3.0, abs=0.15)  # the truth, up to Flow-deck drift
    assert sim.flying and not sim.locked  # the planner holds the goal: no watchdog
    sim.advance_to(sim.t + 5.0)
    assert sim.flying and not sim.locked


def test_dt_grid():
    sim = SimCrazyflie()
    sim.advance_to(0.0123)
    assert sim.t == pytest.approx(2 * DT)


def test_position_and_velocity_world_setpoints():
    sim = SimCrazyflie(seed=2)
    for _ in range(400):
        sim.handle_packet(0x70, struct.pack("<Bffff", 7, 1.0, -0.5, 0.8, 45.0))  # position
        sim.advance_to(sim.t + 0.01)
    ex, ey, ez, eyaw = sim.estimate.position(sim.body)
    assert (ex, ey, ez) == pytest.approx((1.0, -0.5, 0.8), abs=0.03)
    assert eyaw == pytest.approx(45.0, abs=2.0)
    for _ in range(200):
        sim.handle_packet(0x70, struct.pack("<Bffff", 8, 0.0, 0.4, 0.0, 0.0))  # velocity world
        sim.advance_to(sim.t + 0.01)
    assert sim.body.vy == pytest.approx(0.4, abs=0.02) and abs(sim.body.vx) < 0.02


def test_param_default_value_survives_a_write():
    sim = SimCrazyflie()
    out = wire(sim)
    p = sim.param_toc.by_name("pid_attitude.roll_kp")
    sim.handle_packet(0x22, struct.pack("<Hf", p.ident, 9.5))  # write
    assert out[-1] == (0x22, struct.pack("<Hf", p.ident, 9.5))  # echoed
    sim.handle_packet(0x23, struct.pack("<BH", 6, p.ident))  # default value
    assert out[-1] == (0x23, struct.pack("<BHBf", 6, p.ident, 0, 6.0))
