"""End-to-end dry runs: the flight code, real cflib, the simulated Crazyflie in the MuJoCo
world, on simulated time."""
import math

import pytest
import yaml

from groundstation import cli
from groundstation.errors import FlightError
from groundstation.maps import Obstacle, load_map, parse_map
from groundstation.perception import ObstacleModel
from groundstation.planner import plan, split, tour
from groundstation.sim.camera import Artefacts
from groundstation.sim.dryrun import dry_run
from groundstation.sim.world import DRONE_RADIUS
from groundstation.types import WindowDistances


def box_clearance(trajectory, box):
    (x0, y0), (x1, y1) = box
    return min(math.hypot(max(x0 - x, 0, x - x1), max(y0 - y, 0, y - y1)) for _, x, y in trajectory)


def test_fly_to_room235_dry_run_lands_there(capsys):
    rc = cli.main(["fly", "--to", "room235", "--dry-run"])
    out = capsys.readouterr().out
    assert rc == 0, out[-2000:]
    assert "dock → room231 → room233 → junction → room235" in out
    # the default: NSIDORA, with the people the shipped detector finds
    assert "leg 1/4" in out and "leg 4/4" in out and "(nsidora:nsidora.pt+people:people.pt)" in out
    assert "landed" in out and "from room235" in out
    miss = float(out.split("the drone is ")[1].split(" m from room235")[0])
    assert miss < 0.5


STRAIGHT_WITH_BOX = {
    "name": "box-in-the-way", "cruise_height": 1.0,
    "places": [{"id": "start", "xy": [0, 0]}, {"id": "end", "xy": [9, 0]}],
    "corridors": [{"between": ["start", "end"], "width": 2.2}],
    "obstacles": [{"box": {"min": [4.0, -0.5], "max": [4.6, 0.2]}, "height": 1.5}],
}


def test_passes_an_obstacle_in_the_corridor_without_touching_it():
    m = parse_map(STRAIGHT_WITH_BOX, "box-in-the-way")
    result = dry_run(m, plan(m, "end"), seed=4, progress=lambda _: None)
    assert result.error is None, result.error
    assert not result.crashed
    assert result.truth_miss_m < 0.5
    clearance = box_clearance(result.trajectory, ((4.0, -0.5), (4.6, 0.2)))
    assert clearance > DRONE_RADIUS
    # It went round the box (the box blocks the centre line from y = -0.5 to 0.2).
    beside = [y for _, x, y in result.trajectory if 3.9 < x < 4.7]
    assert beside and all(y > 0.2 + DRONE_RADIUS or y < -0.5 - DRONE_RADIUS for y in beside)


@pytest.mark.parametrize("name", ["lab", "ring", "office"])
def test_every_place_of_a_shipped_map_is_reached(name):
    """Flights through every place (a depth-first tour, cut into flights of at most 100 m),
    at 5 frames/s to keep it short."""
    m = load_map(f"maps/{name}.yaml")
    trajectory = []
    for k, route in enumerate(split(tour(m), 100.0)):  # each flight fits a battery
        result = dry_run(m, route, seed=1 + k, fps=5.0, progress=lambda _: None)
        assert result.error is None, result.error
        trajectory += result.trajectory
    unreached = [p.id for p in m.places
                 if min(math.dist(p.xy, (x, y)) for _, x, y in trajectory) > 0.5]
    assert unreached == []


UNSEEN = """
name: workshop
cruise_height: 0.9
ceiling: 2.4
places:
  - {id: door, xy: [0, 0], aliases: [entrance]}
  - {id: bend, xy: [5, 0]}
  - {id: bench, xy: [9, 3], aliases: ["Soldering Bench"]}
  - {id: store, xy: [5, -4], aliases: ["store room"]}
corridors:
  - {between: [door, bend], width: 1.8}
  - {between: [bend, bench], width: 1.8}
  - {between: [bend, store], width: 1.6}
rooms:
  - {around: bench, size: [3, 3]}
"""


def test_a_map_no_one_has_seen_flies_by_alias_on_the_first_try(tmp_path, capsys):
    path = tmp_path / "workshop.yaml"
    path.write_text(UNSEEN)
    rc = cli.main(["fly", "--map", str(path), "--to", "soldering bench!", "--dry-run",
                   "--seed", "3"])
    out = capsys.readouterr().out
    assert rc == 0, out[-2000:]
    assert "door → bend → bench" in out  # the diagonal corridor, 5 m at 37°


class Blind(ObstacleModel):
    """Sees nothing: everything far away."""
    name = "blind"
    threaded = False

    def __call__(self, frame):
        return WindowDistances(frame.t, 10.0, 10.0, 10.0, self.name)


def test_a_crash_ends_the_flight_with_the_reason():
    m = parse_map({**STRAIGHT_WITH_BOX, "obstacles": []}, "box-in-the-way")
    # Right in the way, and not on the map (the controller puts the map's boxes into what
    # the blind model reads).
    box = Obstacle((4.0, -0.6), (4.6, 0.6), 1.5)
    result = dry_run(m, plan(m, "end"), seed=4, model=Blind(), progress=lambda _: None,
                     artefacts=Artefacts.none(), obstacles=[box])
    assert isinstance(result.error, FlightError) and result.error.exit_code == 5
    assert "crash" in str(result.error) and "obstacle" in str(result.error)
    assert result.crashed


def test_a_flight_that_runs_out_of_time_lands_and_says_so():
    m = load_map("maps/lab.yaml")
    lines = []
    result = dry_run(m, plan(m, "room235"), seed=2, limit_s=8.0, progress=lines.append)
    assert isinstance(result.error, FlightError) and result.error.exit_code == 10
    assert "not at the goal after 8 s" in str(result.error) and "landed at" in str(result.error)
    assert any(line.startswith("safety: not at the goal") for line in lines)
    assert not result.crashed and result.final["on_ground"]


@pytest.mark.parametrize("argv,message", [
    (["--to", "room999"], "no place called 'room999'"),
    (["--to", "room235", "--map", "nowhere.yaml"], "no such map file"),
    (["--to", "island", "--map", "{tmp}/island.yaml"], "no corridor connects"),
])
def test_fly_refuses_bad_input_in_one_line(argv, message, tmp_path, capsys):
    island = dict(yaml.safe_load(UNSEEN))
    island["places"] = island["places"] + [{"id": "island", "xy": [20, 20]}]
    island["rooms"] = island["rooms"] + [{"around": "island", "size": [2, 2]}]
    (tmp_path / "island.yaml").write_text(yaml.safe_dump(island))
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert cli.main(["fly", *argv, "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv", [
    ["--to", "room235", "--speed", "-1", "--dry-run"],  # negative speed
    ["--dry-run"],  # no destination
    ["--to", "room235"],  # neither a drone nor a dry run
])
def test_fly_usage_errors_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["fly", *argv])
    assert stop.value.code == 2
    assert "groundstation fly: error:" in capsys.readouterr().err


def test_a_real_flight_flies_on_nsidora_and_never_on_the_oracle(capsys):
    argv = ["fly", "--to", "room235", "--uri", "radio://0/80/2M/E7E7E7E7E7"]
    assert cli.main([*argv, "--perception", "oracle"]) == 2
    assert "oracle exists only in the simulator" in capsys.readouterr().err
    assert cli.main(argv) == 3  # the default model loads; no Crazyradio here: one line, exit 3
    captured = capsys.readouterr()
    assert "on nsidora:nsidora.pt" in captured.out
    assert captured.err.count("\n") == 1 and "cannot connect to radio://" in captured.err


def test_the_shipped_nsidora_model_flies_to_room235_and_round_the_box():
    """The learned perception in the loop (issue 4's model): the quick start's flight and the
    corridor obstacle, on the seeds the model card reports."""
    from groundstation.perception.nsidora import NSIDORA
    model = NSIDORA("models/nsidora.pt")
    lab = load_map("maps/lab.yaml")
    for seed in (0, 1):
        result = dry_run(lab, plan(lab, "room235"), seed=seed, model=model,
                         progress=lambda _: None)
        assert result.error is None, result.error
        assert result.truth_miss_m < 0.5
    m = parse_map(STRAIGHT_WITH_BOX, "box-in-the-way")
    result = dry_run(m, plan(m, "end"), seed=4, model=model, progress=lambda _: None)
    assert result.error is None and not result.crashed, result.error
    assert box_clearance(result.trajectory, ((4.0, -0.5), (4.6, 0.2))) > DRONE_RADIUS
