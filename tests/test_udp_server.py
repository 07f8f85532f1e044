"""`groundstation sim serve` reached by unmodified cflib programs over UDP (as CrazySim)."""
import os
import random
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation.sim.crazyflie import SimCrazyflie
from groundstation.sim.udp import UdpServer

from conftest import free_port

SCRIPTS = Path(__file__).parent / "scripts"


@pytest.fixture
def served():
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "sim", "serve",
                             "--port", str(port)], stdout=subprocess.PIPE, text=True)
    banner = [proc.stdout.readline() for _ in range(2)]
    assert f"udp://127.0.0.1:{port}" in banner[1]
    yield f"udp://127.0.0.1:{port}", proc
    proc.terminate()
    proc.wait(timeout=10)


def run_script(name, uri, tmp_path):
    out = subprocess.run([sys.executable, str(SCRIPTS / name)], cwd=tmp_path, text=True,
                         capture_output=True, timeout=90, env={**os.environ, "CFLIB_URI": uri})
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_plain_cflib_scripts_one_after_another(served, tmp_path):
    uri, proc = served
    first = run_script("hl_commander_flight.py", uri, tmp_path)
    x, y, z = map(float, re.search(r"AT (\S+) (\S+) (\S+)", first).groups())
    assert (x, y, z) == pytest.approx((0.8, 0.4, 1.0), abs=0.08)  # where go_to sent it
    assert "estimator 2" in first
    assert "Is flying" not in re.search(r"STATE (.*)", first).group(1)  # landed

    second = run_script("motion_commander_flight.py", uri, tmp_path)
    assert float(re.search(r"TOP (\S+)", second).group(1)) == pytest.approx(0.5, abs=0.05)
    ex, ey, ez = map(float, re.search(r"END (\S+) (\S+) (\S+)", second).groups())
    # MotionCommander resets the estimator at its start: forward 0.5 then left 0.3.
    assert (ex, ey) == pytest.approx((0.5, 0.3), abs=0.08)
    assert ez < 0.05
    proc.terminate()
    rest = proc.communicate(timeout=10)[0]
    assert "crash" not in rest


def test_scan_finds_server_and_garbage_is_survived():
    sim = SimCrazyflie(seed=3)
    server = UdpServer([sim], port=0).start()
    try:
        port = server.ports[0]
        rng = random.Random(42)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(1.0)
            s.connect(("127.0.0.1", port))
            for i in range(2000):
                s.send(bytes(rng.randrange(256) for _ in range(rng.randrange(0, 40))))
                if i % 10 == 0:
                    time.sleep(0.002)  # stay inside the socket buffers: this is no flood test
            s.send(b"\xff")  # the UDP driver's scan probe: a null packet
            deadline = time.monotonic() + 2
            replies = []
            while time.monotonic() < deadline:
                try:
                    replies.append(s.recv(64))
                except socket.timeout:
                    break
                if replies[-1] == b"\xff":
                    break
        assert replies and replies[-1] == b"\xff"
        assert sim.stats["malformed"] + sim.stats["unknown"] > 100
        assert sim.stats["packets"] >= 1000  # (a loaded machine drops some datagrams)
    finally:
        server.close()


def test_serve_a_map_world_the_multiranger_sees_its_walls():
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "sim", "serve", "--port",
                             str(port), "--map", "lab", "--multiranger"],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert "in lab" in proc.stdout.readline()
        code = ("import asyncio\nfrom groundstation.drone import Drone\n"
                "async def main():\n"
                "    d = Drone()\n"
                f"    await d.connect('udp://127.0.0.1:{port}', timeout=5)\n"
                "    r = await asyncio.wait_for(d.telemetry.ranges_channel.next(), 3)\n"
                "    print(r.left, r.right, r.back, r.up)\n"
                "    await d.disconnect()\n"
                "asyncio.run(main())\n")
        out = subprocess.run([sys.executable, "-c", code], text=True, capture_output=True,
                             timeout=60)
        assert out.returncode == 0, out.stderr
        left, right, back, up = map(float, out.stdout.split())
        # At the dock, inside its 2.5 m room: walls 1.25 m away on three sides, ceiling 2.6 m.
        assert (left, right, back, up) == pytest.approx((1.25, 1.25, 1.25, 2.6), abs=0.01)
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_groundstation_scan_lists_a_served_drone_and_says_what_to_do_without_one(capsys):
    import json

    from groundstation.cli import main
    sim = SimCrazyflie(seed=3)
    for port in range(19850, 19860):  # where cflib's UDP driver looks
        try:
            server = UdpServer([sim], port=port).start()
            break
        except OSError:
            continue
    else:
        pytest.skip("no free UDP port in 19850-19859")
    try:
        assert main(["scan", "--json"]) == 0
        out = capsys.readouterr().out.strip().splitlines()
        assert f"udp://127.0.0.1:{port}" in [f["uri"] for f in json.loads(out[-1])["found"]]
        assert "--uri udp://127.0.0.1:" in out[-2]
    finally:
        server.close()
    assert main(["scan"]) == 3  # nothing there now: the exit code of "no connection"
    err = capsys.readouterr().err
    assert "no Crazyflie found" in err and "sim serve" in err and err.count("\n") == 1
    with pytest.raises(SystemExit) as bad:
        main(["scan", "--address", "E7E7"])
    assert bad.value.code == 2 and "10 hex digits" in capsys.readouterr().err
