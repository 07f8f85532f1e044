"""Bad input everywhere gets one line, a non-zero exit, and nothing half-done: checkpoints,
cameras, command lines, and garbage telemetry into the Drone API."""
import asyncio
import random

import cv2
import numpy as np
import pytest
import torch

from groundstation import cli
from groundstation.control.closing import ClosingConfig
from groundstation.perception import checkpoint
from groundstation.perception.checkpoint import CheckpointError


class Tiny(torch.nn.Module):
    def __init__(self, width=4):
        super().__init__()
        self.fc = torch.nn.Linear(3, width)


@pytest.fixture(autouse=True)
def tiny_arch():
    checkpoint.register("tiny-test", lambda cfg: Tiny(**cfg))
    yield
    checkpoint._ARCHS.pop("tiny-test", None)


@pytest.fixture
def good(tmp_path):
    path = tmp_path / "tiny.pt"
    checkpoint.save(path, "tiny-test", Tiny(4), {"width": 4}, {"seed": 3})
    return path


class Evil:  # pickling this needs code execution on load: weights_only must refuse it
    def __reduce__(self):
        return (print, ("this must never run",))


def test_a_good_checkpoint_round_trips(good):
    model, ck = checkpoint.load(good, expect="tiny-test")
    assert isinstance(model, Tiny) and not model.training and ck["meta"] == {"seed": 3}
    assert not list(good.parent.glob("*.partial"))  # written atomically


@pytest.mark.parametrize("make,problem", [
    (lambda p, g: p.write_text("just text"), "not a torch checkpoint"),
    (lambda p, g: p.write_bytes(g.read_bytes()[: len(g.read_bytes()) // 2]), "not a"),
    (lambda p, g: torch.save({"x": Evil()}, p), "refused"),
    (lambda p, g: torch.save(Tiny().state_dict(), p), "not a groundstation checkpoint"),
    (lambda p, g: torch.save({**torch.load(g, weights_only=True), "arch": "resnet-9000"}, p),
     "unknown architecture 'resnet-9000'"),
    (lambda p, g: torch.save({**torch.load(g, weights_only=True), "config": {"width": 8}}, p),
     "has shape (4, 3), the tiny-test model needs (8, 3)"),
    (lambda p, g: torch.save({**torch.load(g, weights_only=True),
                              "state_dict": {"fc.weight": torch.full((4, 3), float("nan")),
                                             "fc.bias": torch.zeros(4)}}, p), "NaN"),
    (lambda p, g: torch.save({**torch.load(g, weights_only=True),
                              "state_dict": {"fc.weight": torch.zeros(4, 3)}}, p), "missing"),
])
def test_bad_checkpoints_are_refused_with_the_reason(make, problem, good, tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    make(bad, good)
    with pytest.raises(CheckpointError, match=problem.replace("(", r"\(").replace(")", r"\)")):
        checkpoint.load(bad)
    assert cli.main(["model", "check", str(bad)]) == 2
    captured = capsys.readouterr()
    assert len(captured.err.strip().splitlines()) == 1 and "this must never run" not in captured.out


def test_a_checkpoint_of_the_wrong_kind_is_refused(good):
    with pytest.raises(CheckpointError, match="where a 'nsidora' model is needed"):
        checkpoint.load(good, expect="nsidora")


def test_model_check_describes_a_good_file(good, capsys):
    assert cli.main(["model", "check", str(good)]) == 0
    assert "tiny-test model, 16 parameters" in capsys.readouterr().out


def test_camera_check_reports_a_file_and_refuses_a_missing_device(tmp_path, capsys):
    path = tmp_path / "clip.avi"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    for i in range(30):
        out.write(np.full((48, 64, 3), 5 * i + 20, np.uint8))
    out.release()
    assert cli.main(["camera", "check", "--camera", str(path), "--seconds", "0.5"]) == 0
    assert "64×48" in capsys.readouterr().out
    assert cli.main(["camera", "check", "--camera", "7"]) == 6
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot open camera video device 7" in err[0]


@pytest.mark.parametrize("argv", [["fly", "--to", "room235", "--dry-run", "--warp-speed"],
                                  ["route", "--to", "room235", "--map"],
                                  ["sim", "serve", "--port", "70000"],
                                  ["sim", "serve", "--map", "maps/lab.yaml", "--video-port",
                                   "0", "--fps", "0"],
                                  ["bench", "--seconds", "-3"],
                                  ["eval", "missions", "--set", "warp=1"],
                                  ["eval", "missions", "--set", "relocalise=maybe"],
                                  ["eval", "missions", "--set", "cruise=fast"],
                                  ["eval", "missions", "--set", "closing.support=2.5"],
                                  ["eval", "missions", "--set", "closing_config=1"],
                                  ["eval", "missions", "--set", "closing.creep_m_s=1"]])
def test_bad_command_lines_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(argv)
    assert stop.value.code == 2
    assert "error:" in capsys.readouterr().err


@pytest.mark.parametrize("flag,value", [("0", False), ("yes", True)])
def test_eval_missions_sets_flight_config_fields_by_name(flag, value):
    args = cli.build_parser().parse_args(
        ["eval", "missions", "--set", f"relocalise={flag}", "--set", "cruise=0.4", "--parallax",
         "--set", "closing.forget_s=2", "--set", "closing.support=3"])
    config = cli._flight_config(args)
    assert config.relocalise is value and config.cruise == 0.4 and config.parallax
    assert config.closing_config == ClosingConfig(forget_s=2.0, support=3)


def test_an_unreadable_map_path_is_one_line(tmp_path, capsys):
    assert cli.main(["route", "--to", "x", "--map", str(tmp_path)]) == 2  # a directory
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot read the map file" in err[0]


def test_garbage_telemetry_never_reaches_or_stops_the_drone_api(lockstep):
    """The simulator sprays random packets at cflib for two seconds of a hover: the Drone API
    keeps flying on the good telemetry and lands."""
    async def flight(uri, sim):
        from groundstation.drone import Drone
        drone = Drone()
        await drone.connect(uri, timeout=5.0)
        try:
            await drone.preflight()
            await drone.takeoff(1.0)
            rng = random.Random(5)
            # Telemetry-carrying packets with random contents: log data (port 5, channel 2),
            # console text, link echo, platform replies; and log data for the real blocks.
            headers = [0x52, 0x00, 0xF0, 0xD1, 0xD0]
            for _ in range(400):
                header = rng.choice(headers)
                data = bytes(rng.randrange(256) for _ in range(rng.randrange(31)))
                sim._to_sinks(header, data)
                if rng.random() < 0.3:  # log packets that look right but hold junk
                    sim._to_sinks(0x52, bytes([rng.choice(list(sim.blocks) or [0])]) +
                                  bytes(rng.randrange(256) for _ in range(27)))
                await asyncio.sleep(0.005)
            pose = await asyncio.wait_for(drone.telemetry.pose_channel.next(), 1.0)
            await drone.land()
            return pose, drone.bad_telemetry
        finally:
            await drone.disconnect()

    (pose, bad), sim = lockstep(flight)
    assert bad > 0  # junk that decoded to NaN or infinity was dropped, not passed on
    assert pose.z == pytest.approx(1.0, abs=0.1)
    assert np.isfinite([pose.x, pose.y, pose.z, pose.yaw]).all()
    assert sim.body.on_ground and not sim.crashed
