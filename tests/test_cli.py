import json
import socket
import subprocess
import sys

from groundstation.bench import link as link_bench
from groundstation.cli import main


def test_help_lists_commands(capsys):
    try:
        main(["--help"])
    except SystemExit as e:
        assert e.code == 0
    out = capsys.readouterr().out
    assert "sim" in out and "bench" in out and "Exit codes" in out


def test_bad_port_is_a_usage_error(capsys):
    try:
        main(["sim", "serve", "--port", "70000"])
    except SystemExit as e:
        assert e.code == 2
    assert "not a UDP port" in capsys.readouterr().err


def test_port_in_use_is_one_line_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        out = subprocess.run([sys.executable, "-m", "groundstation", "sim", "serve", "--port",
                              str(port)], capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "pick another --port" in lines[0]


def test_bench_link_smoke():
    result = link_bench.run(seconds=1.0, connects=1)
    for name in ("sim", "udp"):
        assert 0 < result[f"{name}_connect_s"]["median"] < 5
        stream = result[f"{name}_stream"]
        assert 40 < stream["rate_hz"] < 60
        assert stream["gap_ms"]["p50"] > 0
        assert stream["telemetry_latency_ms"]["p50"] >= 0
    assert "setpoint gap p99" in link_bench.format_table(result)
    json.dumps(result)
