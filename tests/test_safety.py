"""Failsafes: each fault injected into the room235 dry run ends in the documented safe state,
with a one-line reason and the documented exit code (docs/safety.md, one test per row)."""
import logging
import math
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from groundstation import cli
from groundstation.control.safety import (CONTINUE, HOVER, Observed, SafetyConfig, Supervisor,
                                          Trip)
from groundstation.errors import UsageError
from groundstation.maps import load_map
from groundstation.planner import plan
from groundstation.sim import faults
from groundstation.sim.dryrun import dry_run
from groundstation.types import Pose, Status, WindowDistances

logging.getLogger("cflib").setLevel(logging.ERROR)  # "Got link error callback" is expected here
LAB = load_map("maps/lab.yaml")
ROUTE = plan(LAB, "room235")


def fly(*specs, mode="onboard", safety=SafetyConfig(), route=ROUTE):
    lines = []
    result = dry_run(LAB, route, seed=1, faults=[faults.parse(s) for s in specs], mode=mode,
                     safety=safety, progress=lines.append)
    return result, lines


def landed(result):
    f = result.final
    return f["on_ground"] and not f["motors"] and not f["crashed"]


def hovering(result):
    f = result.final
    return f["motors"] and not f["on_ground"] and abs(f["z"] - LAB.cruise_height) < 0.1


def no_threads_left():
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        left = [t.name for t in threading.enumerate()
                if t.name.startswith(("render", "inference", "camera", "sim-"))]
        if not left:
            return True
        time.sleep(0.1)
    return False


# ---------------------------------------------------------------------- one test per row
@pytest.mark.parametrize("spec,code,message,end", [
    ("link-loss@8s+2s", 3, "reconnected after", landed),
    ("packet-loss=85%", 3, "link quality", landed),
    ("camera-freeze@8s", 6, "camera picture frozen", landed),
    ("camera-black@8s", 6, "camera picture black", landed),
    ("camera-disconnect@8s", 6, "camera stopped", landed),
    ("battery-sag@8s=0.5V", 8, "battery low", landed),
    ("battery-sag@8s", 8, "battery critical", landed),
    ("perception-nan@8s", 7, "returned (nan, nan, nan)", landed),
    # The side walls' correction keeps the corrected estimate in the map; its jumps tell.
    ("flow-drift=x50", 9, "position estimate", lambda r: not r.final["motors"]),
])
def test_fault_ends_in_the_documented_safe_state(spec, code, message, end):
    result, lines = fly(spec)
    assert result.error is not None, f"{spec}: the flight went on"
    assert result.error.exit_code == code, result.error
    text = str(result.error)
    assert message in text and "\n" not in text
    assert any(w in text for w in ("landed", "reconnected", "down", "crash")), text
    assert end(result), result.final
    assert any(line.startswith("safety: ") for line in lines)  # said as it happened
    assert no_threads_left()


def test_a_link_that_stays_down_leaves_the_drone_hovering_on_its_own():
    result, lines = fly("link-loss@8s", safety=SafetyConfig(reconnect_s=3.0))
    assert result.error.exit_code == 3
    assert "hovering on its own" in str(result.error)
    assert hovering(result), result.final  # on-board segments: the firmware holds position
    assert not [w for _, w in result.events if "watchdog" in w]


def test_streamed_setpoints_fall_when_the_link_drops_which_is_why_onboard_is_the_default():
    result, _ = fly("link-loss@8s+3s", mode="stream")
    assert result.error.exit_code == 3
    kinds = [w for _, w in result.events]
    assert any("levelled" in w for w in kinds) and any("locked" in w for w in kinds)
    assert result.crashed and "down" in str(result.error)


@pytest.mark.parametrize("spec", ["packet-loss=20%", "latency=40ms"])
def test_a_degraded_but_usable_link_still_reaches_the_goal(spec):
    result, _ = fly(spec, route=plan(LAB, "room233"))
    assert result.error is None, result.error
    assert result.truth_miss_m < 0.5 and landed(result)


def test_a_crash_reported_by_the_firmware_says_the_drone_is_down(capsys):
    from tests.test_fly import STRAIGHT_WITH_BOX, Blind
    from groundstation.maps import parse_map
    from groundstation.maps import Obstacle
    m = parse_map({**STRAIGHT_WITH_BOX, "obstacles": []}, "box")  # a box the map does not show
    result = dry_run(m, plan(m, "end"), seed=4, model=Blind(), progress=lambda _: None,
                     obstacles=[Obstacle((4.0, -0.6), (4.6, 0.6), 1.5)])
    assert result.error.exit_code == 5 and "the drone is down" in str(result.error)


# ---------------------------------------------------------------------- the supervisor's rules
def observed(now=10.0, **kw):
    pose = Pose(now - 0.02, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0)
    status = Status(now - 0.05, 3.9, 0, 80, 0b10010, 1.0, 0)
    base = dict(now=now, connected=True, lost_reason="", link_quality=100.0, pose=pose,
                status=status, camera=None, distances=WindowDistances(now - 0.05, 2, 2, 2),
                goal_m=10.0, limit_s=100.0, flight_s=5.0)
    base.update(kw)
    return Observed(**base)


def test_supervisor_lets_a_healthy_flight_go_on():
    assert Supervisor(SafetyConfig(), LAB).check(observed()) == CONTINUE


def test_stale_telemetry_holds_then_lands():
    sup = Supervisor(SafetyConfig(), LAB)
    stale = Pose(9.5, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0)
    assert sup.check(observed(pose=stale)) == HOVER
    with pytest.raises(Trip, match="no position telemetry"):
        sup.check(observed(pose=Pose(8.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0)))


def test_link_quality_must_stay_low_for_a_while_before_landing():
    sup = Supervisor(SafetyConfig(link_degraded_s=1.0), LAB)
    assert sup.check(observed(now=10.0, link_quality=20.0)) == CONTINUE
    assert sup.check(observed(now=10.5, link_quality=90.0)) == CONTINUE  # recovered: reset
    sup.check(observed(now=11.0, link_quality=20.0))
    with pytest.raises(Trip, match="link quality"):
        sup.check(observed(now=12.1, link_quality=20.0))


def test_low_battery_near_the_goal_finishes_the_flight():
    sup = Supervisor(SafetyConfig(), LAB)
    low = Status(9.95, 3.40, 3, 10, 0b10010, 1.0, 0)
    assert sup.check(observed(status=low, goal_m=2.0)) == CONTINUE
    assert sup.low_battery


def test_bad_estimates_are_a_perception_failure():
    sup = Supervisor(SafetyConfig(), LAB)
    sup.check_estimate((1.0, math.inf, 2.0), "model")  # inf: nothing seen, fine
    for bad in ((math.nan, 1, 1), (-0.5, 1, 1), (1, 1e6, 1)):
        with pytest.raises(Trip, match="not a distance"):
            sup.check_estimate(bad, "model")


def test_safety_config_file_is_validated(tmp_path):
    good = tmp_path / "ok.yaml"
    good.write_text("battery_low_v: 3.5\nreconnect_s: 4\n")
    assert SafetyConfig.load(good).battery_low_v == 3.5
    for text, problem in (("colour: 3\n", "unknown threshold 'colour'"),
                          ("battery_low_v: -1\n", "must be a number"),
                          ("battery_low_v: [1]\n", "must be a number"),
                          ("- 1\n", "expected a mapping"),
                          ("battery_critical_v: 3.6\n", "below battery_low_v"),
                          ("a: [\n", "cannot read")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(UsageError, match=problem.replace("[", r"\[")):
            SafetyConfig.load(bad)


def test_invalid_fault_specs_are_refused_with_the_valid_ones(capsys):
    for spec in ("link-loss@xs", "packet-loss=120%", "gremlins"):
        with pytest.raises(UsageError, match="valid: link-loss@Ts"):
            faults.parse(spec)
    with pytest.raises(SystemExit) as stop:
        cli.main(["fly", "--to", "room235", "--dry-run", "--inject", "gremlins"])
    assert stop.value.code == 2
    assert "flow-drift=xK" in capsys.readouterr().err
    f = faults.parse("link-loss@12.5s+3s")
    assert (f.kind, f.at, f.value) == ("link-loss", 12.5, 3.0)


# ---------------------------------------------------------------------- signals
def _fly_and_signal(signals, wait_s=5.0):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "fly", "--to", "room235",
                             "--dry-run"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    # Wait until it is flying (the first progress line), then signal.
    for line in proc.stdout:
        if " leg 1/4 " in line:
            break
    time.sleep(wait_s - 4.0)
    for sig in signals:
        proc.send_signal(sig)
        time.sleep(0.2)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err


@pytest.mark.parametrize("signals,code,message", [
    ([signal.SIGINT], 130, "interrupted (Ctrl-C): landed at"),
    ([signal.SIGTERM], 143, "terminated (SIGTERM): landed at"),
    ([signal.SIGINT, signal.SIGINT], 131, "emergency stop"),
])
def test_signals_land_the_flying_dry_run(signals, code, message):
    rc, out, err = _fly_and_signal(signals)
    assert rc == code, (out[-1500:], err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]  # one line, no traceback
    assert "Traceback" not in out + err


@pytest.mark.parametrize("spec,code,message", [
    ("camera-disconnect@3s", 6, "camera stopped (camera disconnected): landed at"),
    ("perception-nan@3s", 7, "returned (nan, nan, nan): not a distance: landed at"),
])
def test_the_fly_command_reports_an_injected_fault_in_one_line(spec, code, message, capsys):
    rc = cli.main(["fly", "--to", "room231", "--dry-run", "--inject", spec])
    captured = capsys.readouterr()
    assert rc == code
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("groundstation: ") and message in err[0]
    assert f"[fault injected: {spec}]" in captured.out and "safety: " in captured.out
    assert "Traceback" not in captured.out + captured.err


@pytest.mark.parametrize("signal_name,code", [("terminate", 143), ("interrupt", 130)])
def test_a_signal_during_the_final_landing_still_ends_the_run(lockstep, signal_name, code):
    """The flight has arrived and is landing when SIGTERM (or Ctrl-C) comes: it lands, and
    the caller hears of the signal (an evaluation must stop, not fly the next mission)."""
    import asyncio

    from groundstation.drone import Drone
    from groundstation.errors import InterruptedFlight
    from groundstation.mission import airborne
    from groundstation.perception import OracleDistances
    from groundstation.sim.camera import SimCamera
    from groundstation.sim.world import MapWorld

    m = load_map("maps/lab.yaml")
    world = MapWorld(m, seed=1)
    world.drone_starts_at(*m.start.xy)
    landed_calls = []

    async def body(distances, tasks, sup, t_takeoff):
        await asyncio.sleep(1.0)
        getattr(sup, signal_name)()  # as the signal handler does, just as the flight ends
        return "arrived"

    async def landed(result, flight_s):
        landed_calls.append(result)
        return result

    async def flight(uri, sim):
        drone = Drone()
        with pytest.raises(InterruptedFlight) as stop:
            await airborne(drone, uri, SimCamera(world, sim), OracleDistances(), m,
                           (*m.start.xy, 0.0), "start", body, landed, progress=lambda s: None)
        return stop.value, drone.airborne

    (error, airborne_after), sim = lockstep(flight, world=world, start=(*m.start.xy, 0.0, 0.0))
    assert error.exit_code == code and "during the final landing: landed at" in str(error)
    assert landed_calls == ["arrived"] and not airborne_after and sim.body.z < 0.05


def test_a_sigterm_held_between_flights_keeps_the_next_flight_on_the_ground(lockstep,
                                                                           monkeypatch):
    """An evaluation's worker holds a SIGTERM that comes between flights (killed there, it
    left a recording half-written); the next flight takes it before takeoff, and the one
    after it flies (the hold is put back, not the default that kills)."""
    from groundstation import mission
    from groundstation.drone import Drone
    from groundstation.errors import InterruptedFlight
    from groundstation.perception import OracleDistances
    from groundstation.sim.camera import SimCamera
    from groundstation.sim.world import MapWorld

    m = load_map("maps/lab.yaml")
    world = MapWorld(m, seed=1)
    world.drone_starts_at(*m.start.xy)
    bodies = []

    async def body(distances, tasks, sup, t_takeoff):
        bodies.append(t_takeoff)
        return "arrived"

    async def landed(result, flight_s):
        return result

    async def flight(uri, sim):
        drone = Drone()
        try:
            return await mission.airborne(drone, uri, SimCamera(world, sim), OracleDistances(),
                                          m, (*m.start.xy, 0.0), "start", body, landed,
                                          progress=lambda s: None)
        except InterruptedFlight as exc:
            return exc

    previous = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(mission, "_held", [])
    try:
        mission.hold_sigterm_between_flights()
        assert signal.getsignal(signal.SIGTERM) == mission._hold
        # The handler, as the signal calls it. A real SIGTERM to the test process itself can
        # land on a signal stack that OpenVINO freed (docs/NOTES.md, forty-ninth session);
        # the workers' real ones are test_sigterm_to_a_run_with_workers…'s.
        mission._hold(signal.SIGTERM, None)
        first, sim1 = lockstep(flight, world=world, start=(*m.start.xy, 0.0, 0.0))
        assert signal.getsignal(signal.SIGTERM) == mission._hold  # held again, not SIG_DFL
        second, _ = lockstep(flight, world=world, start=(*m.start.xy, 0.0, 0.0))
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert isinstance(first, InterruptedFlight) and first.exit_code == 143
    assert str(first) == "terminated (SIGTERM) before takeoff: the drone stayed on the ground"
    assert sim1.body.z < 0.01
    assert second == "arrived" and len(bodies) == 1


def test_a_second_sigterm_ends_a_process_that_holds_them_at_once():
    """Held for the next flight, a SIGTERM cannot make a worker stuck between flights
    unkillable: the second one ends it."""
    code = ("import os, signal, time\n"
            "from groundstation.mission import hold_sigterm_between_flights\n"
            "hold_sigterm_between_flights()\n"
            "os.kill(os.getpid(), signal.SIGTERM)\n"
            "print('held', flush=True)\n"
            "os.kill(os.getpid(), signal.SIGTERM)\n"
            "time.sleep(30)\n"
            "print('still alive', flush=True)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == -signal.SIGTERM, out
    assert out.stdout == "held\n", out
