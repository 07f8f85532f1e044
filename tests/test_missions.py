"""The mission evaluator: random missions flown end to end, and its report."""
import json

import pytest

from groundstation.evaluation import missions as em
from groundstation.evaluation.missions import (Mission, Outcome, evaluate, fly, make_missions,
                                               plot, summary)
from groundstation.maps import load_map
from groundstation.planner import plan

MAPS = ["maps/lab.yaml", "maps/ring.yaml", "maps/office.yaml"]


def test_missions_are_seeded_and_leave_a_gap_beside_every_box():
    a, b = make_missions(MAPS, 12, 5), make_missions(MAPS, 12, 5)
    assert a == b and a != make_missions(MAPS, 12, 6)
    assert [m.map for m in a[:3]] == MAPS  # the maps in turn
    for mission in a:
        m = load_map(mission.map)
        route = plan(m, mission.goal, mission.start)
        assert 3.0 <= route.length <= 60.0 and mission.limit_s > route.length / 0.6
        for x0, y0, x1, y1, _ in mission.obstacles:
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            assert m.is_free(cx, cy)
            assert all(((cx - p.xy[0]) ** 2 + (cy - p.xy[1]) ** 2) ** 0.5 > 1.2
                       for p in route.places)
            # free space 0.9 m wide beside the box, on one side or the other
            horizontal = any(c.contains(cx, cy) and abs(c.ends[0][1] - c.ends[1][1]) < 0.05
                             for c in m.corridors)
            if horizontal:
                beside = [(cx, y) for y in (y1 + 0.45, y0 - 0.45)]
            else:
                beside = [(x, cy) for x in (x1 + 0.45, x0 - 0.45)]
            assert any(m.is_free(x, y, margin=0.44) for x, y in beside)


def test_two_short_missions_fly_end_to_end(tmp_path):
    lines = []
    result = evaluate(["maps/lab.yaml"], 2, 3, "oracle", jobs=1, out=tmp_path,
                      progress=lines.append, max_route_m=7.0, record=tmp_path / "rec")
    assert result["missions"] == 2 and len(lines) == 2
    assert result["success_rate"] == 1.0 and result["collisions"] == 0, lines
    assert 0.9 < result["path_over_route"] < 1.5 and result["min_clearance_m"] > 0.1
    rows = [json.loads(line) for line in (tmp_path / "missions.jsonl").read_text().splitlines()]
    assert [r["success"] for r in rows] == [True, True] and len(rows[0]["trajectory"]) > 20
    assert "leg 1/" in (tmp_path / "mission-001.log").read_text()
    # --record: each mission's black box, with its mission and outcome
    for k, row in enumerate(rows, 1):
        info = json.loads((tmp_path / "rec" / f"mission-{k:03d}" / "info.json").read_text())
        assert info["outcome"] == "landed" and info["mission"]["goal"] == row["mission"]["goal"]
        assert (tmp_path / "rec" / f"mission-{k:03d}" / "video.avi").stat().st_size > 10_000


def test_failures_are_counted_by_cause_and_drawn(tmp_path):
    m = Mission(0, "maps/lab.yaml", "dock", "room235", 20.0, 1, [[6.2, -0.9, 6.8, -0.3, 1]])

    def outcome(ok, cause, collision=False):
        return Outcome(m, ok, cause, collision, 40.0, 21.0, 0.1, 0.3, 41.0, 9.0,
                       [[0, 0, 0], [1, 3, 0.1], [2, 6, 0.5]], [])
    s = summary([outcome(True, ""), outcome(False, "collision: hit a wall", True),
                 outcome(False, "timeout"), outcome(False, "landed 0.70 m from the goal")], 1.0)
    assert s["success_rate"] == 0.25 and s["collisions"] == 1
    assert s["failures"] == {"collision": 1, "timeout": 1, "missed the goal": 1}
    assert s["path_over_route"] == 21.0 / 20.0
    plot(outcome(False, "timeout"), tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 1000


def test_a_mission_flown_twice_flies_the_same_path():
    # The lockstep clock holds still through the connection and parameter round trips and
    # lets every packet of an instant be handled before its timers: repeatable to the bit.
    mission = next(m for m in make_missions(["maps/lab.yaml"], 8, 0, max_route_m=12.0)
                   if m.obstacles and m.people)
    a, b = fly(mission), fly(mission)
    assert a.trajectory == b.trajectory and a.people == b.people and len(a.trajectory) > 50


def test_a_flight_stopped_by_the_user_ends_the_evaluation(monkeypatch):
    # Each flight lands on Ctrl-C or SIGTERM; the evaluation then ended that mission only and
    # flew the next (`kill` on `eval missions` did not stop it).
    from groundstation.errors import InterruptedFlight
    from groundstation.sim import dryrun
    flown = []

    def stopped(*args, **kwargs):
        flown.append(1)
        return dryrun.DryRunResult(None, InterruptedFlight("terminated (SIGTERM)", 143), 0.0,
                                   False, "")
    monkeypatch.setattr(dryrun, "dry_run", stopped)
    missions = em.make_missions(["maps/lab.yaml"], 3, seed=0)
    with pytest.raises(InterruptedFlight):
        em.run(missions, "oracle", jobs=1)
    assert flown == [1]



def test_missions_without_walkers_are_the_same_missions_with_nobody_walking(monkeypatch):
    # For comparing two versions of the flight: walkers keep their own clock, so any change
    # moves every later meeting with them; without them only the change moves a flight.
    from groundstation.errors import InterruptedFlight
    from groundstation.sim import dryrun
    walked, empty = make_missions(MAPS, 9, 0), make_missions(MAPS, 9, 0, walkers=False)
    assert any(m.people for m in walked) and not any(m.people for m in empty)
    for a, b in zip(walked, empty):
        assert (a.map, a.start, a.goal, a.world_seed, a.obstacles, a.limit_s) == \
            (b.map, b.start, b.goal, b.world_seed, b.obstacles, b.limit_s)
    seen = []

    def record(*args, people, **kwargs):
        seen.append(people)
        return dryrun.DryRunResult(None, InterruptedFlight("interrupted (SIGINT)", 130), 0.0,
                                   False, "")
    monkeypatch.setattr(dryrun, "dry_run", record)
    lab = [m for m in empty if m.map == "maps/lab.yaml"][0]
    assert load_map(lab.map).people  # the lab has walkers of its own ...
    with pytest.raises(InterruptedFlight):
        fly(lab)
    assert seen == [[]]  # ... and they stay home too


def test_only_flies_the_named_missions_as_they_are_in_the_whole_run(tmp_path, monkeypatch):
    # To fly a failed mission again: `--only 2,3` of 5 flies missions 2 and 3 (1-based) as
    # the whole run of 5 flies them, and logs them under their own numbers.
    from groundstation.sim import dryrun
    seeds = []

    def record(m, route, *, seed, **kwargs):
        seeds.append(seed)
        return dryrun.DryRunResult(None, None, 0.2, False, "", [(0, 0, 0), (1, 1, 0)])
    monkeypatch.setattr(dryrun, "dry_run", record)
    whole = make_missions(MAPS, 5, 7)
    lines = []
    result = evaluate(MAPS, 5, 7, "oracle", jobs=1, out=tmp_path, progress=lines.append,
                      only=[3, 2])
    assert result["missions"] == 2
    assert [line[:19] for line in lines] == ["[  1/2] mission 2, ", "[  2/2] mission 3, "]
    assert seeds == [whole[1].world_seed, whole[2].world_seed]
    assert sorted(p.name for p in tmp_path.glob("mission-*.log")) == \
        ["mission-002.log", "mission-003.log"]


def test_eval_missions_refuses_a_mission_number_past_the_run(capsys):
    from groundstation.cli import main
    assert main(["eval", "missions", "--n", "5", "--only", "2,9", "--perception", "oracle"]) == 2
    err = capsys.readouterr().err
    assert "--only 9" in err and "1 to 5" in err
    with pytest.raises(SystemExit):
        main(["eval", "missions", "--only", "0"])


def test_a_stopped_run_keeps_the_missions_it_flew(tmp_path, monkeypatch):
    from groundstation.errors import InterruptedFlight
    from groundstation.sim import dryrun
    results = iter([dryrun.DryRunResult(None, None, 0.2, False, "", [(0, 0, 0), (1, 1, 0)]),
                    dryrun.DryRunResult(None, InterruptedFlight("terminated (SIGTERM)", 143),
                                        0.0, False, "")])
    monkeypatch.setattr(dryrun, "dry_run", lambda *a, **k: next(results))
    with pytest.raises(InterruptedFlight):
        evaluate(["maps/lab.yaml"], 3, 0, "oracle", jobs=1, out=tmp_path, progress=print)
    rows = (tmp_path / "missions.jsonl").read_text().splitlines()
    assert len(rows) == 1 and json.loads(rows[0])["success"]


def _run(tmp_path, name, results, missions=None):
    """A run's missions.jsonl: ``results`` (success, cause, flight s) per mission."""
    missions = missions or make_missions(MAPS, len(results), 0, walkers=False)
    out = tmp_path / name
    em.start_logs(out)
    for mission, (ok, cause, flight) in zip(missions, results):
        em.write_log(out, Outcome(mission, ok, cause, cause.startswith("collision"), flight,
                                  10.0, 0.1, 0.3, flight, 1.0, [[0, 0, 0], [1, 1, 1]], []))
    return out


def test_two_runs_are_compared_mission_by_mission(tmp_path, capsys):
    from groundstation.evaluation.compare import compare, load_run, report, sign_test
    base = [(True, "", 30.0)] * 10
    a = _run(tmp_path, "a", [(False, "collision: hit an obstacle", 12.0), (False, "timeout", 90.0),
                             *base[2:]])
    b = _run(tmp_path, "b", [(True, "", 33.0), (False, "timeout", 90.0), (True, "", 31.0),
                             (False, "collision: hit a wall", 9.0), *base[4:]])
    with (b / "missions.jsonl").open("a") as fh:
        fh.write('{"mission": {"ind')  # the line a stopped run was writing
    r = compare(load_run(a), load_run(b))
    assert r["missions"] == 10 and r["same_flight"] == 7 and r["changed"] == [1, 3, 4]
    assert r["fixed"] == [1] and r["broken"] == [4] and r["both_failed"] == [2]
    assert (r["a"]["collisions"], r["b"]["collisions"]) == (1, 1)
    assert r["p_value"] == 1.0
    assert sign_test(6, 0) == pytest.approx(2 / 64) and sign_test(0, 0) == 1.0
    report(r, "a", "b")
    assert "fixed by B (1): 1: collision: hit an obstacle" in capsys.readouterr().out


def test_runs_of_other_missions_are_not_compared(tmp_path):
    from groundstation.errors import UsageError
    from groundstation.evaluation.compare import compare, load_run
    a = _run(tmp_path, "a", [(True, "", 30.0)] * 3)
    b = _run(tmp_path, "b", [(True, "", 30.0)] * 3, make_missions(MAPS, 3, 0))  # walkers
    with pytest.raises(UsageError, match="mission 1 is not the same mission"):
        compare(load_run(a), load_run(b))
    with pytest.raises(UsageError, match="no missions.jsonl"):
        load_run(tmp_path / "nowhere")


def test_eval_compare_prints_the_verdict_and_refuses_a_missing_run(tmp_path, capsys):
    from groundstation import cli
    a = _run(tmp_path, "a", [(True, "", 30.0)] * 2)
    b = _run(tmp_path, "b", [(True, "", 30.0), (False, "timeout", 90.0)])
    assert cli.main(["eval", "compare", str(a), str(b), "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert "broken by B (1): 2: timeout" in "\n".join(out)
    assert json.loads(out[-1])["broken"] == [2]
    assert cli.main(["eval", "compare", str(a), str(tmp_path / "nowhere")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no missions.jsonl" in err[0]


def test_sigterm_to_a_run_with_workers_lands_them_and_leaves_no_orphans(tmp_path):
    # `kill PID` reaches the evaluator alone, not its worker processes: it passes the signal
    # on, their flights land, the queued missions are skipped, and the run ends with 143.
    import contextlib
    import os
    import signal
    import subprocess
    import sys
    import time
    from datetime import datetime, timedelta, timezone
    from pathlib import Path

    def children(pid):
        kids = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(stat.parent.name))
        return kids

    def alive(pid):
        try:
            return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] != "Z"
        except OSError:
            return False

    rec = tmp_path / "rec"  # each mission's flight makes its folder here as it begins
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "eval", "missions", "--n",
                             "6", "--jobs", "2", "--record", str(rec)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parent.parent)
    workers = []
    try:
        for line in proc.stdout:
            if line.startswith("[  1/6]"):
                break
        workers = children(proc.pid)
        assert len(workers) >= 2
        signalled = datetime.now(timezone.utc)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        time.sleep(1)
        orphans = [pid for pid in workers if alive(pid)]
    finally:
        proc.kill()
        for pid in filter(alive, workers):  # a failed run must not leave them flying either
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    assert proc.returncode == 143, err
    assert "terminated (SIGTERM)" in err or "stopped by SIGTERM" in err, err
    assert not orphans, f"workers {orphans} outlived the run"
    # The flights in progress landed on the signal ("interrupted"); no mission already
    # handed to a worker's queue was flown to its end after it; and every recording says how
    # its flight ended (a worker killed by the signal between two flights, or while one was
    # being set up, left one with no outcome, or no info.json at all).
    outcomes = {}
    for folder in rec.iterdir():
        info = json.loads((folder / "info.json").read_text())
        outcomes[folder.name] = info.get("outcome")
        if info.get("outcome") == "landed":
            ended = datetime.fromisoformat(info["ended"])
            assert ended <= signalled + timedelta(seconds=1), (folder.name, info)
    assert "interrupted" in outcomes.values(), outcomes
    assert None not in outcomes.values(), outcomes
