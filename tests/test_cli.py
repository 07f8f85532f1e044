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


def test_bench_planner_and_render_print_their_figures(capsys):
    import json

    from groundstation import cli
    from groundstation.bench import planner, render
    r = planner.run(sizes=(10, 200), queries=3)
    assert [row["places"] for row in r["planner"]] == [10, 200]
    assert all(row["plan_ms_p50"] > 0 and row["legs_mean"] >= 1 for row in r["planner"])
    assert "plan ms p50" in planner.format_table(r)
    w = render.run(seconds=0.3)
    assert w["render_fps"] > 1 and w["render_size"] == "256x160"
    assert cli.main(["bench", "render", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["render_fps"] > 1


def test_bench_perception_times_both_networks_in_one_run():
    from groundstation.bench import perception
    r = perception.run(seconds=0.2)
    assert r["nsidora_fps"] > 0 and r["two_stream_fps"] > 0
    assert r["speedup"] == r["nsidora_fps"] / r["two_stream_fps"] and r["speedup"] > 1
    assert "NSIDORA / two-stream" in perception.format_table(r)
    assert r["heading_fps"] > 0 and r["hog_detector_fps"] > 0 and r["people_detector_fps"] > 0
    assert "heading" in perception.format_table(r)


def test_bench_parallax_reads_a_face_slid_across():
    from groundstation.bench import parallax
    r = parallax.run(gaps=(0.3, 1.2), slides=parallax.SLIDES[:1])
    near, far = r["slides"]
    assert near["read"] > near["frames"] / 3 and abs(near["median_error_m"]) < 0.05
    assert far["false_near"] == 0  # a face 1.2 m off is never read within 0.5 m
    assert "sideways parallax" in parallax.format_table(r)


def test_bench_looming_reads_a_face_approached_at_the_creep():
    from groundstation.bench import looming
    r = looming.run()
    creep = r["approaches"][0]
    assert creep["read"] >= 0.8 * creep["frames_within_0_6_m"]
    assert abs(creep["median_error_m"]) < 0.05 and creep["phantoms"] <= 3
    assert "time to contact" in looming.format_table(r)


def test_bench_pipeline_measures_frame_to_setpoint_latency():
    from groundstation.bench import pipeline
    r = pipeline.run(detector="oracle", walk_m=3.0)
    assert r["frames_used"] > 10 and r["setpoints"] > 100
    assert 0 < r["latency_p50_ms"] <= r["latency_p99_ms"] < 2000
    assert 10 < r["gap_p50_ms"] < 40  # a 50 Hz stream
    assert "frame → setpoint latency" in pipeline.format_table(r)
