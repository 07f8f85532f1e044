"""The one entry point: ``groundstation COMMAND …``.

Exit codes: 0 success; 1 unexpected error; 2 bad usage or input; 3 no connection / link lost;
4 pre-flight check refused; 5 flight failed; 6 camera failed; 7 perception failed;
130 interrupted.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import signal
import sys
import threading

from . import __version__
from .errors import CameraError, GroundstationError, UsageError


def _multiple_of_16(text: str) -> int:
    v = _positive_int(text)
    if v % 16:
        raise argparse.ArgumentTypeError(f"{text}: give a multiple of 16")
    return v


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be 1 or more")
    return value


def _mission_numbers(text: str) -> list[int]:
    """``--only 42,58``: mission numbers, 1 or more, comma-separated."""
    return [_positive_int(part) for part in text.split(",")]


def _config_setting(text: str) -> tuple[str, str, float | int | bool]:
    """``--set flip_after_s=2`` or ``--set closing.forget_s=2``: a number or yes/no field of
    the flight's FlightConfig, or of its closing memory's ClosingConfig, for an experiment;
    as (``""`` or ``"closing"``, field, value). ``with_settings`` applies it."""
    import dataclasses

    from .control.closing import ClosingConfig
    from .control.flight import FlightConfig
    from .control.obstacle_grid import GridConfig
    name, sep, value = text.partition("=")
    group, _, field = name.rpartition(".")
    config = {"": FlightConfig, "closing": ClosingConfig, "grid": GridConfig}.get(group)
    default = {f.name: f.default for f in dataclasses.fields(config)}.get(field) if config \
        else None
    if not sep or not isinstance(default, (bool, int, float)):
        raise argparse.ArgumentTypeError(
            f"{text!r}: give FIELD=VALUE with FIELD a number or yes/no field of FlightConfig "
            f"(groundstation/control/flight.py), closing.FIELD of ClosingConfig (closing.py) "
            f"or grid.FIELD of GridConfig (obstacle_grid.py)")
    if isinstance(default, bool):
        if value.lower() not in ("1", "0", "true", "false", "yes", "no"):
            raise argparse.ArgumentTypeError(f"{text!r}: {field} is yes or no (1 or 0)")
        return group, field, value.lower() in ("1", "true", "yes")
    try:
        return group, field, type(default)(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: {field} is a {'whole ' if type(default) is int else ''}number") from None


def with_settings(config, settings):
    """FlightConfig ``config`` with ``eval missions --set``'s settings (``_config_setting``)."""
    import dataclasses
    for group, field, value in settings:
        if group:  # "closing" or "grid"
            name = f"{group}_config"
            field, value = name, dataclasses.replace(getattr(config, name), **{field: value})
        config = dataclasses.replace(config, **{field: value})
    return config


def _port(text: str) -> int:
    value = _positive_int(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a UDP port (1-65535)")
    return value


def _radio_address(text: str) -> int:
    """An argparse type: a Crazyflie radio address, 10 hex digits (0x optional)."""
    digits = text[2:] if text.lower().startswith("0x") else text
    if len(digits) != 10 or any(c not in "0123456789abcdefABCDEF" for c in digits):
        raise argparse.ArgumentTypeError(f"{text!r} is not a radio address: 10 hex digits, "
                                         f"e.g. E7E7E7E7E7")
    return int(digits, 16)


def _number(low: float, high: float, *, above_low: bool = False):
    """An argparse type: a number in [low, high], or (low, high] with ``above_low``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not low <= value <= high or (above_low and value == low):
            side = "more than" if above_low else "from"
            raise argparse.ArgumentTypeError(f"{value:g} is out of range: {side} {low:g} to {high:g}")
        return value
    return parse


def _fault(text: str):
    from .sim.faults import parse
    try:
        return parse(text)
    except UsageError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


_fraction = _number(0.0, 1.0)
_seconds = _number(0.0, 3600.0, above_low=True)
_frame_rate = _number(0.0, 120.0, above_low=True)


def _port_or_zero(text: str) -> int:
    return 0 if text.strip() == "0" else _port(text)


# ---------------------------------------------------------------------- sim serve
def cmd_sim_serve(args) -> int:
    from .sim.crazyflie import SimCrazyflie
    from .sim.udp import UdpServer

    if args.video_port is not None and not args.map:
        raise UsageError("--video-port needs --map: the camera shows the map's world")
    if args.people_wait is not None and not args.map:
        raise UsageError("--people-wait needs --map: the people are the map's")
    worlds, start = [None] * args.count, (0.0, 0.0, 0.0, 0.0)
    if args.map:
        from .maps import load_map
        from .sim.world import MapWorld
        m = load_map(args.map)
        worlds = [MapWorld(m, seed=args.seed + i) for i in range(args.count)]
        for w in worlds:
            if args.people_wait is not None:
                for walker in w.walkers:  # from the start of their path, as a scene is set
                    walker.travelled = walker.offset = 0.0
            w.drone_starts_at(*m.start.xy)
            if args.people_wait is not None:
                w.hold_people(after_takeoff_s=args.people_wait)
        start = (*m.start.xy, 0.0, 0.0)
    sims = [SimCrazyflie(seed=args.seed + i, flow_deck=not args.no_flow_deck,
                         multiranger=args.multiranger, battery_soc=args.battery,
                         auto_reboot=True, name=f"cf{i}", world=worlds[i], start=start)
            for i in range(args.count)]
    videos = []
    try:
        if args.video_port is not None:
            from .sim.camera import SimCamera
            from .sim.video import VideoServer
            for i, sim in enumerate(sims):
                videos.append(VideoServer(
                    SimCamera(worlds[i], sim, fps=args.fps, seed=args.seed + i,
                              latency=args.camera_latency),
                    host=args.host, port=args.video_port + i if args.video_port else 0))
        server = UdpServer(sims, host=args.host, port=args.port).start()
    except OSError as e:
        for v in videos:
            v.close()
        what = f" (camera on {args.video_port})" if videos else ""
        fix = "pick another --port and --video-port" if videos else "pick another --port"
        raise UsageError(f"cannot serve on {args.host}:{args.port}{what}: {e.strerror or e}; "
                         f"{fix} or stop the program using it") from None
    for v in videos:
        v.start()
    decks = "Flow deck v2" if not args.no_flow_deck else "no Flow deck"
    decks += " + Multi-ranger" if args.multiranger else ""
    decks += f", in {args.map}" if args.map else ""
    print(f"groundstation {__version__}: serving {args.count} simulated Crazyflie 2.1 "
          f"({decks}, seed {args.seed}) over UDP:", flush=True)
    for i, uri in enumerate(server.uris):
        print(f"  {uri}" + (f"   camera: {videos[i].url} ({args.fps:g} fps)" if videos else ""),
              flush=True)
    print(f"connect with cflib or cfclient, e.g.  CFLIB_URI={server.uris[0]} python3 script.py",
          flush=True)
    print("Ctrl-C stops the server.", flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    seen, reported = [0] * len(sims), [False] * len(sims)
    try:
        while not stop.wait(0.2):
            for i, sim in enumerate(sims):
                if videos and videos[i].error and not reported[i]:
                    reported[i] = True
                    print(f"[{server.uris[i]}] camera stream ended: {videos[i].error}",
                          flush=True)
                for t, what in sim.events[seen[i]:]:
                    print(f"[{server.uris[i]} t={t:.2f}s] {what}", flush=True)
                seen[i] = len(sim.events)
    except KeyboardInterrupt:
        pass
    finally:
        for v in videos:
            v.close()
        server.close()
    print("server stopped", flush=True)
    return 0


# ---------------------------------------------------------------------- route
DEFAULT_MAP = "maps/lab.yaml"
VIEW_HELP = ("watch the flight in a browser: the camera with the obstacle readings, the "
             "person track, the estimate, the setpoint and the messages drawn on it, at "
             "http://127.0.0.1:PORT/view.mjpg (HOST 0.0.0.0: from other machines too)")
RECORD_HELP = ("keep the flight in DIR (a new folder): the camera's video, the position "
               "estimate, the obstacle readings, the setpoints sent and the messages, each "
               "with its time, and the outcome; `groundstation recording show DIR` sums it up")
NO_CLOSING_HELP = ("trust each frame's obstacle reading as it is: no closing memory (by default "
                   "a reading that does not get nearer as the drone flies toward it is "
                   "checked against the earlier ones; docs/flight.md)")
LOOMING_HELP = ("also measure the distance ahead by how fast it grows in the picture as the "
                "drone creeps toward it (experimental, off by default: in eval missions it was "
                "no safer; docs/flight.md)")
GRID_HELP = ("keep what the obstacle windows read on a map-frame occupancy grid and act on it "
             "too: a face read from afar stays where it was when it fills the picture, and a "
             "box passed stays beside the drone (experimental, off by default; docs/flight.md)")
PARALLAX_HELP = ("also measure the distance ahead by how fast it sweeps across the picture as "
                 "the drone slides sideways (experimental, off by default; docs/flight.md)")
SIDE_PARALLAX_HELP = ("also measure the side windows' distances by how fast they sweep "
                      "across the picture as the drone slides (experimental, off by default; "
                      "docs/flight.md)")
MULTIRANGER_HELP = ("dry runs: the simulated drone carries a Multi-ranger deck: its front, "
                    "left and right ranges bound the obstacle distances (as on a real drone "
                    "that reports one), and --record keeps all five (the centre window's "
                    "label for `dataset depth --from-recording`)")
SIMULATED_MULTIRANGER_HELP = ("every simulated drone carries a Multi-ranger deck, whose "
                              "ranges bound the obstacle distances")
IGNORE_MULTIRANGER_HELP = ("fly on the camera alone where the drone has a Multi-ranger deck "
                           "(its ranges are still logged and recorded): to rehearse or "
                           "compare the camera's obstacle distances")
NO_RELOCALISE_HELP = ("fly on the Flow deck's position estimate as it is (by default it is "
                      "corrected across each corridor from where the side windows see its "
                      "walls; docs/flight.md)")
FOLLOW_RELOCALISE_HELP = ("with a Multi-ranger deck, correct the Flow deck's position estimate "
                          "on the corridor walls its side ranges read, as fly does (off by "
                          "default: in the simulated walks it fixed a collision the drift "
                          "caused and lost three walks elsewhere; docs/results-heading.md)")


def cmd_scan(args) -> int:
    from .drone import scan, usb_problem
    from .errors import ConnectError

    print("scanning for Crazyflies: Crazyradio, USB, UDP on 127.0.0.1:19850 onwards…",
          flush=True)
    found, radio = scan(args.address)
    for uri, info in found:
        print(f"  {uri}" + (f"  ({info})" if info else ""))
    if found:
        print(f"fly it: groundstation fly --to PLACE --uri {found[0][0]}")
    if args.json:
        print(json.dumps({"found": [{"uri": u, "info": i} for u, i in found],
                          "crazyradio": radio}))
    if not found:
        hint = "switch the Crazyflie on" + ("" if radio else
                                            " and plug in the Crazyradio PA (none was found)")
        if not radio and (usb := usb_problem()):
            hint = f"no Crazyradio can be seen: {usb}"
        raise ConnectError(f"no Crazyflie found: {hint}, or give --address if yours is not "
                           f"E7E7E7E7E7; a simulated one: `groundstation sim serve`")
    return 0


def cmd_route(args) -> int:
    from .maps import load_map
    from .planner import plan

    m = load_map(args.map)
    route = plan(m, args.to, args.start)
    if not route.legs:
        print(f"{m.name}: already at {m.place(args.to).id}")
        return 0
    print(f"{m.name}: {route.places[0].id} -> {route.places[-1].id}, "
          f"{len(route.legs)} legs, {route.length:.1f} m")
    for k, leg in enumerate(route.legs, 1):
        print(f"  leg {k}: {leg.start.id} -> {leg.end.id}  {leg.length:5.1f} m  "
              f"(corridor {leg.width:g} m wide)")
    return 0


def _write_whole(out, data: bytes, what: str) -> None:
    """Write ``data`` to ``out`` through a temporary file: nothing half-written stays."""
    import os
    from pathlib import Path

    out = Path(out)
    tmp = out.with_name(out.name + ".tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, out)
    except OSError as e:
        if tmp.parent.exists():
            tmp.unlink(missing_ok=True)
        raise UsageError(f"{out}: cannot write the {what} ({e.strerror}); pick a writable "
                         f"path") from None


def cmd_map_generate(args) -> int:
    import yaml

    from .mapgen import generate
    from .maps import parse_map

    if args.widths and not 0.8 <= args.widths[0] <= args.widths[1] <= 20:
        raise UsageError(f"--widths {args.widths[0]:g} {args.widths[1]:g}: give LO HI in metres "
                         "with 0.8 ≤ LO ≤ HI ≤ 20")
    doc = generate(args.seed, args.places, widths=tuple(args.widths) if args.widths else None)
    m = parse_map(doc, args.out)
    text = yaml.safe_dump(doc, sort_keys=False, width=100, default_flow_style=None)
    _write_whole(args.out, text.encode(), "map")
    length = sum(c.length for c in m.corridors)
    print(f"{args.out}: {m.name}, {len(m.places)} places, {len(m.corridors)} corridors "
          f"({length:.0f} m), ceiling {m.ceiling} m, {len(m.people)} walkers")
    return 0


def cmd_map_check(args) -> int:
    from .mapcheck import check, summary
    from .maps import load_map

    m = load_map(args.map)
    if args.png and not args.png.lower().endswith(".png"):
        raise UsageError(f"--png {args.png}: give a file name ending in .png")
    found = check(m)
    problems = [f for f in found if f.problem]
    print(summary(m))
    for f in found:
        print(f"  {'problem' if f.problem else 'note'}: {f.text}")
    if args.png:
        import cv2

        from .mapdraw import draw_plan

        ok, png = cv2.imencode(".png", draw_plan(m, args.scale, [f.at for f in found if f.at]))
        _write_whole(args.png, png.tobytes(), "picture")
        print(f"  picture: {args.png}")
    print(f"{m.source}: {len(problems)} problems, {len(found) - len(problems)} notes" +
          ("" if problems else "; ready to fly"))
    if args.json:
        print(json.dumps({"map": m.source, "name": m.name, "places": len(m.places),
                          "corridors": len(m.corridors),
                          "problems": [f.text for f in problems],
                          "notes": [f.text for f in found if not f.problem]}))
    return 2 if problems else 0


def _mention_map_problems(m, path: str) -> None:
    """One line before a flight on a map with problems `map check` would name (none on the
    shipped maps); the flight goes on: the planner copes, or says why it cannot."""
    from .mapcheck import check
    problems = [f for f in check(m) if f.problem]
    if problems:
        print(f"note: {path} has {len(problems)} problem{'s' * (len(problems) > 1)} "
              f"(first: {problems[0].text}); `groundstation map check {path}` lists them",
              flush=True)


# ---------------------------------------------------------------------- fly
def cmd_fly(args) -> int:
    from .control.safety import SafetyConfig
    from .maps import load_map
    from .planner import plan

    m = load_map(args.map)
    _mention_map_problems(m, args.map)
    route = plan(m, args.to, args.start)
    goal = m.place(args.to)
    args.safety = SafetyConfig.load(args.safety) if args.safety else SafetyConfig()
    if not route.legs:
        print(f"{m.name}: already at {goal.id}; nothing to fly")
        return 0
    names = " → ".join(p.id for p in route.places)
    alias = f" ({goal.aliases[0]})" if goal.aliases else ""
    print(f"{m.name}: {names}{alias}, {route.length:.1f} m in {len(route.legs)} legs")
    if args.inject and not args.dry_run:
        raise UsageError("--inject needs --dry-run: faults are injected into the simulator")
    _check_multiranger(args)
    model = _with_people(_obstacle_model(args), args.detector, args.fov)
    info = {"kind": "fly", "map": str(m.source), "route": [p.id for p in route.places],
            "obstacles": model.name if model else "oracle", "dry_run": args.dry_run,
            "uri": args.uri, "seed": args.seed if args.dry_run else None,
            "camera_latency_ms": 1000 * args.camera_latency}
    with _recording(args, info) as (rec, say):
        if not args.dry_run:
            return _fly_real(args, m, route, goal, model, rec, say)
        return _fly_dry_run(args, m, route, goal, model, rec, say)


def _say(line: str) -> None:
    print(line, flush=True)


@contextlib.contextmanager
def _recording(args, info: dict):
    """``--record DIR`` and ``--view PORT``: (what watches the flight's streams — the
    FlightRecorder and the LiveView as one ``Both``, empty without either — and a progress
    that also records and shows each line). The outcome goes into the recording as the
    flight ends."""
    from .liveview import Both, LiveView, parse_address
    from .recorder import maybe_recording

    address = parse_address(args.view) if getattr(args, "view", None) else None
    with maybe_recording(args.record, info) as rec, \
            (LiveView(*address) if address else contextlib.nullcontext()) as view:
        say = rec.tee(_say) if rec is not None else _say
        if rec is not None:
            _say(f"recording the flight into {rec.folder}/")
        if view is not None:
            _say(f"live view: open {view.url} in a browser")
            say = view.tee(say)
        yield Both(rec, view), say


SHIPPED_MODEL = "models/nsidora.pt"
SHIPPED_HEADING = "models/heading.pt"


def _model_path(perception: str) -> str:
    """What ``--perception`` names as a file: the shipped model for "nsidora", the file
    itself otherwise; "oracle" stays "oracle"."""
    from pathlib import Path

    if perception != "nsidora":
        return perception
    path = Path(__file__).resolve().parent.parent / SHIPPED_MODEL
    if not path.exists():
        raise UsageError(f"no trained model at {SHIPPED_MODEL}: train one with "
                         f"`groundstation train depth`, or fly a dry run with "
                         f"--perception oracle")
    return str(path)


def _obstacle_model(args):
    """The obstacle model ``--perception`` names: oracle (dry runs only), nsidora (the shipped
    model) or a checkpoint file."""
    if args.perception == "oracle":
        if not args.dry_run:
            raise UsageError("--perception oracle exists only in the simulator: add --dry-run, "
                             "or fly on a trained model (--perception nsidora or FILE)")
        return None
    from .perception.nsidora import NSIDORA
    return NSIDORA(_model_path(args.perception))


def _with_people(model, detector: str, hfov_deg: float):
    """``model`` whose windows also see the people ``detector`` finds (``perception.fusion``);
    the model itself for --detector none and for the oracle (it sees people exactly)."""
    if detector == "oracle":
        raise UsageError("fly has no --detector oracle (the oracle perception already sees "
                         "people): use people, hog, FILE or none")
    from .perception.fusion import with_people
    return with_people(model, detector, hfov_deg)


def _fly_real(args, m, route, goal, model, rec, say) -> int:
    import asyncio

    from .camera import CaptureCamera, parse_source
    from .drone import Drone
    from .mission import fly_to

    say(f"flying {args.uri} on {model.name}, camera {args.camera}")
    camera = CaptureCamera(parse_source(args.camera), latency=args.camera_latency)
    asyncio.run(fly_to(Drone(mode=args.mode), args.uri, camera,
                       model, m, route, progress=say,
                       config=_flight_config(args, cruise=args.speed), safety=args.safety,
                       limit_s=args.timeout, recorder=rec, ranges=not args.ignore_multiranger,
                       hfov_deg=args.fov))
    return 0


def _flight_config(args, **more):
    """The FlightConfig of ``fly``'s and ``eval missions``' --no-* options (and ``more``)."""
    from .control.flight import FlightConfig
    config = FlightConfig(closing=not args.no_closing, relocalise=not args.no_relocalise,
                          looming=args.looming, parallax=args.parallax,
                          side_parallax=args.side_parallax, grid=args.grid, **more)
    return with_settings(config, getattr(args, "set", None) or ())  # eval missions --set


def _fly_dry_run(args, m, route, goal, model, rec, say) -> int:
    from .errors import FlightError
    from .sim.camera import Artefacts
    from .sim.dryrun import dry_run
    from .sim.world import CameraSpec

    seen = "oracle (the simulator's exact distances)" if model is None else \
        f"{model.name} ({getattr(model, 'backend', 'python')})"
    say(f"dry run: simulated Crazyflie (seed {args.seed}) under cflib, MuJoCo world from "
        f"{m.source}, perception: {seen}{_late(args)}")
    result = dry_run(m, route, seed=args.seed, model=model, progress=say, recorder=rec,
                     multiranger=args.multiranger, ranges=not args.ignore_multiranger,
                     camera=CameraSpec(hfov_deg=args.fov),
                     artefacts=Artefacts.none() if args.clean_camera else Artefacts(),
                     config=_flight_config(args, cruise=args.speed), realtime=args.realtime,
                     limit_s=args.timeout, faults=args.inject, mode=args.mode,
                     safety=args.safety, camera_latency=args.camera_latency)
    speed = result.sim_time_s / max(result.wall_s, 1e-9)
    say(f"dry run: {result.sim_time_s:.1f} s simulated in {result.wall_s:.1f} s wall "
        f"({speed:.1f}× real time); the drone is {result.truth_miss_m:.2f} m from {goal.id}"
        + (f"; crash: {result.crash_reason}" if result.crashed else ""))
    if result.error is not None:
        raise result.error
    if result.truth_miss_m > 0.5:
        raise FlightError(f"the simulated drone landed {result.truth_miss_m:.2f} m from "
                          f"{goal.id} (its estimate drifted)")
    return 0


# ---------------------------------------------------------------------- follow
def _heading_path(name: str) -> str | None:
    """What ``--heading`` names: the shipped model ("heading"), a file, or "none"."""
    from pathlib import Path

    if name == "none":
        return None
    if name != "heading":
        if not Path(name).is_file():
            raise UsageError(f"{name}: no such heading model; train one with `groundstation "
                             f"train heading`, or pass --heading none (no feed-forward)")
        return name
    path = Path(__file__).resolve().parent.parent / SHIPPED_HEADING
    if not path.exists():
        raise UsageError(f"no trained heading model at {SHIPPED_HEADING}: train one with "
                         f"`groundstation train heading`, or pass --heading none")
    return str(path)


def cmd_follow(args) -> int:
    from .maps import load_map

    m = load_map(args.map)
    _mention_map_problems(m, args.map)
    heading = _heading_path(args.heading)
    if heading:
        from .perception import checkpoint
        checkpoint.load(heading, expect="heading")  # a bad file fails here, with its reason
    if args.detector == "oracle" and not args.dry_run:
        raise UsageError("--detector oracle exists only in the simulator: add --dry-run, or "
                         "use hog or an ONNX person detector")
    if args.start and args.dry_run:
        raise UsageError("--from is for real flights: a dry run's drone takes off where its "
                         "walk begins (--seed picks another walk, --walk map the map's person)")
    if args.start:
        m.place(args.start)  # an unknown place fails here, before the networks load
    _check_multiranger(args)
    model = _obstacle_model(args)
    info = {"kind": "follow", "map": str(m.source), "detector": args.detector,
            "heading": heading, "obstacles": model.name if model else "oracle",
            "dry_run": args.dry_run, "uri": args.uri, "seed": args.seed if args.dry_run else None,
            "people": True, "camera_latency_ms": 1000 * args.camera_latency}
    with _recording(args, info) as (rec, say):
        if args.dry_run:
            return _follow_dry_run(args, m, model, heading, rec, say)
        return _follow_real(args, m, model, heading, rec, say)


def _people_perception(args, heading, focal_px: float):
    from .perception.heading import HeadingEstimator
    from .perception.people import PersonPerception, make_detector

    return PersonPerception(make_detector(args.detector),
                            HeadingEstimator(heading) if heading else None, focal_px)


def _follow_real(args, m, model, heading, rec, say) -> int:
    import asyncio
    import math

    from .camera import CaptureCamera, parse_source
    from .control.follow import FollowConfig
    from .drone import Drone
    from .following import follow_person

    camera = CaptureCamera(parse_source(args.camera), latency=args.camera_latency)
    focal = (args.width / 2) / math.tan(math.radians(args.fov) / 2)
    people = _people_perception(args, heading, focal)
    start = (m.place(args.start) if args.start else m.start).xy
    say(f"following with {args.uri}: {people.name}, obstacles {model.name}, keeping "
        f"{args.distance:.1f} m for up to {args.duration:.0f} s")
    report = asyncio.run(follow_person(
        Drone(), args.uri, camera, model, people, m, (start[0], start[1], args.facing),
        duration=args.duration, config=FollowConfig(distance=args.distance,
                                                    feed_forward=heading is not None),
        progress=say, recorder=rec, ranges=not args.ignore_multiranger, hfov_deg=args.fov,
        relocalise=args.relocalise))
    result = {"in_view": report.in_view, "distance_error_m": report.distance_error_m,
              "collisions": None, "flight_s": report.flight_s, "estimated": True}
    if args.json:
        print(json.dumps(result))
    return 0


def _follow_dry_run(args, m, model, heading, rec, say) -> int:
    from .errors import FlightError
    from .sim.camera import Artefacts
    from .sim.dryrun import dry_run_follow

    walk = None
    if args.walk == "map":
        if not m.people:
            raise UsageError(f"{m.source}: the map has no people; use --walk generated")
        p = m.people[0]
        import math
        (x0, y0), (x1, y1) = p.path[0], p.path[1]
        u = math.atan2(y1 - y0, x1 - x0)
        walk = ([tuple(q) for q in p.path],
                (x0 - 2.2 * math.cos(u), y0 - 2.2 * math.sin(u), math.degrees(u)))
        if not m.is_free(walk[1][0], walk[1][1], margin=0.2):
            walk = ([(x0 + 2.2 * math.cos(u), y0 + 2.2 * math.sin(u))] + [tuple(q) for q in p.path[1:]],
                    (x0, y0, math.degrees(u)))
    say(f"{m.name}: dry run, following a simulated walker (seed {args.seed}){_late(args)}; "
        f"detector {args.detector}, heading {'off' if heading is None else heading}, obstacles "
        f"{model.name if model else 'oracle'}")
    r = dry_run_follow(m, seed=args.seed, walk=walk, distance=args.distance,
                       detector=args.detector, heading_model=heading, model=model,
                       feed_forward=heading is not None and not args.no_feed_forward,
                       progress=say, recorder=rec,
                       artefacts=Artefacts.none() if args.clean_camera else Artefacts(),
                       realtime=args.realtime, extra_people=not args.alone,
                       camera_latency=args.camera_latency, multiranger=args.multiranger,
                       ranges=not args.ignore_multiranger, relocalise=args.relocalise)
    result = {"in_view": r.in_view, "distance_error_m": r.distance_error_m,
              "collisions": r.collisions, "walk_m": r.walk_m, "sim_time_s": round(r.sim_time_s, 2),
              "wall_s": round(r.wall_s, 2), "seed": args.seed, "map": m.name,
              "error": str(r.error) if r.error else None}
    say(f"report: person in view {100 * r.in_view:.0f} % of the {r.walk_m:.1f} m walk, mean "
        f"distance error {r.distance_error_m:.2f} m (truth), collisions {r.collisions}"
        + (f" ({r.crash_reason})" if r.crash_reason else ""))
    if args.json:
        print(json.dumps(result))
    if r.error is not None:
        raise r.error
    if r.collisions:
        raise FlightError(f"the simulated drone crashed: {r.crash_reason}")
    return 0


# ---------------------------------------------------------------------- dataset
def cmd_dataset_depth(args) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from .training.depth_data import from_recordings, generate, read_rows

    out = Path(args.out)
    if args.from_recording:
        with tqdm(unit="frame", desc="converting", disable=args.quiet) as bar:
            n = from_recordings(out, args.from_recording, progress=bar.update,
                                every=args.every, nearer_than=args.nearer_than)
        info = json.loads((out / "info.json").read_text())
        far = f", {info['far_frames_left_out']} with the centre window no nearer than " \
              f"{args.nearer_than:g} m" if args.nearer_than is not None else ""
        print(f"{out}: {n} frames with window labels from {len(args.from_recording)} "
              f"recording(s) (labels.csv, frames/; unknown windows left empty; "
              f"{info['unlabeled_frames_left_out']} frames without any label left out{far})")
        return 0
    have = len(read_rows(out)) if (out / "labels.csv").exists() else 0
    if have >= args.frames:
        print(f"{out}: already has {have} frames")
        return 0
    with tqdm(total=args.frames, initial=have, unit="frame", desc="rendering",
              disable=args.quiet) as bar:
        n = generate(out, args.maps, args.frames, args.seed, progress=bar.update,
                     frames_per_flight=args.flight_frames, facing_boxes=args.facing_boxes,
                     level_boxes=args.level_boxes, facing_people=args.facing_people,
                     slide=args.slide)
    print(f"{out}: {n} frames with window labels (labels.csv, frames/)")
    return 0


def cmd_dataset_heading(args) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from .training.heading_data import generate, read_rows

    out = Path(args.out)
    if args.from_video:
        from .perception.people import make_detector
        from .training.heading_data import from_video
        if args.detector == "oracle":
            raise UsageError("--detector oracle exists only in the simulator; a recording "
                             "needs people, hog, FILE.pt or FILE.onnx")
        detector = make_detector(args.detector)
        with tqdm(unit="frame", desc=f"detecting ({detector.name}) and tracking",
                  disable=args.quiet) as bar:
            n = from_video(out, args.from_video, progress=bar.update, detector=detector)
        print(f"{out}: {n} unlabeled crops of tracked people from {args.from_video} (for the "
              f"SSL estimator; label some by writing heading_rad)")
        return 0
    have = len(read_rows(out)) if (out / "labels.csv").exists() else 0
    if have >= args.crops:
        print(f"{out}: already has {have} crops")
        return 0
    seq = max(3, -(-args.crops // args.people)) if args.people else args.sequence
    with tqdm(total=args.crops, initial=have, unit="crop", desc="rendering",
              disable=args.quiet) as bar:
        n = generate(out, args.maps, args.crops, args.seed, progress=bar.update,
                     seq_frames=seq, balance=args.balance)
    print(f"{out}: {n} person crops with heading labels (labels.csv, crops/)")
    return 0


def cmd_dataset_people(args) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from .training.people_data import generate, read_frames

    out = Path(args.out)
    have = len(read_frames(out)[0]) if (out / "frames.csv").exists() else 0
    if have >= args.frames:
        print(f"{out}: already has {have} frames")
        return 0
    with tqdm(total=args.frames, initial=have, unit="frame", desc="rendering",
              disable=args.quiet) as bar:
        n = generate(out, args.maps, args.frames, args.seed, progress=bar.update,
                     near=args.near, hard=args.hard)
    names, boxes = read_frames(out)
    print(f"{out}: {n} frames, {sum(len(b) for b in boxes.values())} people boxed "
          f"(frames.csv, boxes.csv, frames/)")
    return 0


# ---------------------------------------------------------------------- train, eval
def cmd_train_depth(args) -> int:
    from .training.train_depth import train

    record = train(args)
    if record and int(__import__("os").environ.get("RANK", "0")) == 0:
        print(f"{args.out}: best checkpoint (epoch with the lowest validation decision RMSE); "
              f"last epoch: decision RMSE {record['decision_rmse_m']:.3f} m, danger F1 "
              f"{record['danger_f1']:.3f}, safe F1 {record['safe_f1']:.3f}")
    return 0


def _evaluation(module: str):
    """An ``eval`` command: ``training.<module>.run(args)`` prints its table; --json adds the
    result as the last line."""
    def command(args) -> int:
        import importlib
        result = importlib.import_module(f".training.{module}", __package__).run(args)
        if args.json:
            print(json.dumps(result))
        return 0
    return command


cmd_eval_depth = _evaluation("eval_depth")


def _training(module: str, summary):
    """A ``train`` command: ``training.<module>.train(args)`` returns the best epoch's record;
    ``summary(record)`` says what made it the best."""
    def command(args) -> int:
        import importlib
        best = importlib.import_module(f".training.{module}", __package__).train(args)
        print(f"{args.out}: best checkpoint (epoch {best['epoch']}, {summary(best)}")
        return 0
    return command


cmd_train_heading = _training("train_heading", lambda b: (
    f"lowest validation MSE {b['val_loss']:.4f}); AngleDiff {b['val_angle_diff_rad']:.3f} rad, "
    f"Acc {100 * b['val_acc']:.1f} % on the validation crops"))


cmd_eval_heading = _evaluation("eval_heading")


cmd_train_people = _training("train_people", lambda b: (
    f"highest validation AP50 {100 * b['val_ap50']:.1f} %); precision "
    f"{100 * b['val_precision']:.1f} %, recall {100 * b['val_recall']:.1f} % at its threshold"))


def cmd_eval_people(args) -> int:
    from .evaluation.people import score_detector
    from .perception.people import make_detector
    from .training.people_data import PeopleFrames

    frames = PeopleFrames(args.data)
    results = {}
    print(f"{args.data}: {len(frames)} frames, {sum(len(b) for b in frames.boxes)} people")
    print(f"  {'detector':<28} {'AP50':>6} {'prec.':>6} {'recall':>6} {'far':>5} {'mid':>5} "
          f"{'near':>5} {'false/frame':>11} {'frames/s':>9}")
    for name in args.detector:
        r = score_detector(make_detector(name), frames)
        results[name] = r

        def pct(v):
            return "  n/a" if v is None else f"{100 * v:5.0f}"
        for label, m, fps in ((name, r, f"{r['fps']:9.0f}"),
                              ("  duplicates merged", r["merged"], "")):
            print(f"  {label:<28} {100 * m['ap50']:6.1f} {100 * m['precision']:6.1f} "
                  f"{100 * m['recall']:6.1f} {pct(m['recall_far'])} {pct(m['recall_mid'])} "
                  f"{pct(m['recall_near'])} {m['false_alarms_per_frame']:11.2f} {fps:>9}")
    if args.json:
        print(json.dumps(results))
    return 0


def cmd_eval_follow(args) -> int:
    from .evaluation.follow import evaluate
    from .maps import load_map

    for path in args.maps:
        load_map(path)
    heading = _heading_path(args.heading)
    perception = _model_path(args.perception)
    print(f"{args.n} walks per map on {', '.join(m.split('/')[-1] for m in args.maps)} (seed "
          f"{args.seed}), detector {args.detector}, heading {heading or 'none'}"
          + (", Multi-ranger fitted" if args.multiranger else "")
          + (", the estimate corrected on the walls" if args.relocalise and args.multiranger
             else "")
          + (", with and without feed-forward" if heading and not args.no_ablation else ""),
          flush=True)
    r = evaluate(args.maps, args.n, args.seed, args.detector, heading, perception, args.jobs,
                 not args.no_ablation, progress=lambda line: print(line, flush=True),
                 out=args.out, camera_latency=args.camera_latency,
                 multiranger=args.multiranger, relocalise=args.relocalise)
    for key, label in (("feed_forward", "with heading feed-forward"),
                       ("no_feed_forward", "without feed-forward")):
        if key in r:
            a = r[key]
            err = f"{a['distance_error_m']:.2f} m" if a["distance_error_m"] is not None else "n/a"
            print(f"{label}: in view {100 * a['in_view']:.1f} % (worst walk "
                  f"{100 * a['in_view_min']:.0f} %, {a['walks_in_view_90']}/{a['walks']} walks "
                  f"≥ 90 %), distance error {err}, collisions {a['collisions']}")
    print(f"{r['wall_s']:.0f} s wall")
    if args.json:
        print(json.dumps(r))
    return 0


def cmd_eval_missions(args) -> int:
    from pathlib import Path

    from .evaluation.missions import evaluate

    perception = _model_path(args.perception)
    if perception != "oracle":
        from .perception import checkpoint
        checkpoint.load(perception, expect="nsidora")  # a bad file fails here, not in a worker
    from .maps import load_map
    for path in args.maps:
        load_map(path)
    fused = perception != "oracle" and args.detector != "none"  # as fusion.with_people
    if fused:
        from .perception.people import make_detector
        make_detector(args.detector)  # a missing or bad detector fails here, not in a worker
    people = f" + {args.detector}" if fused else ""
    nobody = ", nobody walking" if args.no_walkers else ""
    if args.record:
        from .recorder import new_folder
        new_folder(args.record, "each mission gets one inside it")
    if args.only and max(args.only) > args.n:
        raise UsageError(f"--only {max(args.only)}: there are only {args.n} missions (--n); "
                         f"give numbers from 1 to {args.n}")
    which = f"missions {', '.join(map(str, sorted(set(args.only))))} of {args.n}" \
        if args.only else f"{args.n} missions"
    print(f"{which} on {', '.join(Path(p).stem for p in args.maps)} (seed "
          f"{args.seed}{nobody}), perception: {Path(perception).name}{people}"
          f"{' + Multi-ranger' if args.multiranger else ''}{_late(args)}, "
          f"{args.jobs} process(es)", flush=True)
    if args.set:
        print("set: " + ", ".join(f"{g + '.' if g else ''}{f}={v}" for g, f, v in args.set),
              flush=True)
    result = evaluate(args.maps, args.n, args.seed, perception, args.jobs, args.out,
                      progress=lambda line: print(line, flush=True), detector=args.detector,
                      config=_flight_config(args), walkers=not args.no_walkers,
                      only=args.only, record=args.record,
                      camera_latency=args.camera_latency, multiranger=args.multiranger)
    causes = ", ".join(f"{k} {v}" for k, v in result["failures"].items()) or "none"
    print(f"success {result['successes']}/{result['missions']} "
          f"({100 * result['success_rate']:.0f} %), collisions {result['collisions']}, "
          f"failures: {causes}")
    if result["mean_flight_s"] is not None:
        def f2(key):  # None where no mission measured it (a route of 0 m, never airborne)
            return "n/a" if result[key] is None else f"{result[key]:.2f}"
        print(f"mean flight {result['mean_flight_s']:.1f} s, path/route "
              f"{f2('path_over_route')}, least clearance {f2('min_clearance_m')} m "
              f"(median of missions {f2('median_min_clearance_m')} m), "
              f"{result['wall_s']:.0f} s wall" + (f"; logs in {args.out}" if args.out else ""))
    if args.json:
        print(json.dumps(result))
    return 0


def cmd_eval_compare(args) -> int:
    from .evaluation.compare import compare, load_run, report

    result = compare(load_run(args.a), load_run(args.b))
    report(result, args.a, args.b)
    if args.json:
        print(json.dumps(result))
    return 0


# ---------------------------------------------------------------------- camera, model
def cmd_camera_check(args) -> int:
    import asyncio

    from .camera import CaptureCamera, parse_source

    async def check():
        cam = CaptureCamera(parse_source(args.camera), paced=False)
        await cam.start()
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        try:
            first = await cam.frames.next(timeout=5.0)
        except TimeoutError:
            await cam.close()
            raise CameraError(f"camera {args.camera} opened but sent no frame in 5 s: is the "
                              f"receiver tuned to the drone's video channel?") from None
        await asyncio.sleep(args.seconds)
        health = cam.health(loop.time())
        await cam.close()
        return first, health, loop.time() - t0

    first, health, span = asyncio.run(check())
    h, w = first.image.shape[:2]
    print(f"camera {args.camera}: {w}×{h}, {health.frames / span:.1f} frames/s over {span:.1f} s, "
          f"{health.dropped} dropped")
    if health.dark_since is not None:
        print("  the picture is black: no video signal (check the receiver's channel)")
    elif health.frozen_since is not None:
        print("  the picture is frozen: the same frame again and again")
    if health.ended:
        print(f"  the source ended: {health.error}")
    return 0


def cmd_camera_latency(args) -> int:
    import asyncio
    import math

    from .maps import load_map

    m = load_map(args.map)
    if args.dry_run:
        from .sim.dryrun import dry_run_latency
        print(f"dry run: a simulated receiver {args.simulate:.0f} ms late, its frames stamped "
              f"when they arrive, as an uncalibrated capture's")
        result, error = dry_run_latency(m, seed=args.seed, latency=args.simulate / 1000.0,
                                        fly=not args.by_hand, seconds=args.seconds,
                                        progress=_say)
        if error is not None:
            raise error
    else:
        from .camera import CaptureCamera, parse_source
        from .camera_latency import measure
        from .drone import Drone
        place = m.place(args.start) if args.start else m.start
        result = asyncio.run(measure(
            Drone(), args.uri, CaptureCamera(parse_source(args.camera)),
            _obstacle_model(args) if not args.by_hand else None, m,
            (place.xy[0], place.xy[1], args.facing), hfov_deg=args.fov, fly=not args.by_hand,
            seconds=args.seconds, progress=_say))
    print(result.summary())
    ms = round(1000 * result.latency_s)
    print(f"fly and follow with --camera-latency {max(ms, 0)}")
    if args.json:
        print(json.dumps({"latency_ms": ms, "correlation": round(result.correlation, 3),
                          "kept": round(result.kept, 3),
                          "segments_ms": [round(1000 * v) for v in result.segments_s],
                          "frames": result.frames,
                          "turn_deg_s": round(math.degrees(result.turn_rad_s), 1)}))
    return 0


def cmd_recording_show(args) -> int:
    from .recorder import summary

    s = summary(args.folder)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['folder']}: {s['command'] or '?'}")
    print(f"  outcome: {s['outcome']}" + (f" — {s['error']}" if s["error"] else ""))
    print(f"  {s['pose_s']:.1f} s of telemetry, {s['airborne_s']:.1f} s in the air; {s['frames']} frames at {s['frames_per_s']:.1f}"
          f"/s (longest gap {s['frame_gap_max_s'] or 0:.2f} s), video "
          f"{'video.avi' if s['video'] else 'none'}; {s['setpoints']} setpoint changes"
          + (f"; {s['people_rows']} person tracks" if s["people_rows"] else ""))
    if s["nearest_m"] is not None:
        print(f"  nearest obstacle reading in the air {s['nearest_m']:.2f} m at "
              f"{s['nearest_at_s']:.1f} s")
    for t, line in s["events"][-args.last:] if args.last else s["events"]:
        print(f"  {'' if t is None else f'{t:7.2f} s':>9}  {line}")
    if s["video"]:
        print(f"  the video with the readings drawn on it: groundstation recording video "
              f"{args.folder} --out FILE.avi")
    return 0


def cmd_recording_video(args) -> int:
    from .overlay import write

    n = write(args.folder, args.out, args.scale, progress=lambda line: print(line, flush=True),
              map_path=args.map, panel=not args.no_map)
    print(f"{args.out}: {n} frames annotated")
    return 0


def cmd_doctor(args) -> int:
    from .doctor import run

    marks = {"ok": "ok  ", "note": "note", "fail": "FAIL"}
    if not args.json:
        print("groundstation doctor: what this machine has for flying (about 10 s)")
    found = run(progress=None if args.json else
                lambda f: print(f"  {marks[f.level]}  {f.name}: {f.text}", flush=True))
    fails = [f for f in found if f.level == "fail"]
    notes = [f for f in found if f.level == "note"]
    if args.json:
        print(json.dumps({"ok": not fails, "checks": [f.__dict__ for f in found]}))
    else:
        print(f"{len(found) - len(fails) - len(notes)} ok, {len(notes)} notes, {len(fails)} "
              f"failed" + ("" if fails else ": ready for dry runs" +
                           (" and real flights" if not notes else "")))
    return 1 if fails else 0


def cmd_model_check(args) -> int:
    from .perception import checkpoint

    model, ck = checkpoint.load(args.file)
    params = sum(p.numel() for p in model.parameters())
    print(f"{args.file}: {ck['arch']} model, {params:,} parameters")
    for key, value in sorted(ck.get("meta", {}).items()):
        print(f"  {key}: {value}")
    return 0


# ---------------------------------------------------------------------- bench
def cmd_bench(args) -> int:
    import importlib

    runs = {  # name: (what it does while it runs, how to run it)
        "perception": ("measuring perception (about 20 s)",
                       lambda m: m.run(seconds=min(args.seconds, 3.0), threads=args.threads)),
        "planner": ("timing the planner on generated maps (about 10 s)", lambda m: m.run()),
        "render": ("timing the simulated world (about 5 s)", lambda m: m.run()),
        "looming": ("rendering approaches to a box face (about 20 s)", lambda m: m.run()),
        "parallax": ("rendering slides across a box face (about 30 s)", lambda m: m.run()),
        "pipeline": ("following a simulated walker in real time, twice (about 70 s)",
                     lambda m: m.run(detector=args.detector)),
        "link": ("measuring the link (about 30 s)",
                 lambda m: m.run(seconds=args.seconds, connects=args.connects)),
    }
    for name, (doing, run) in runs.items():
        if args.what not in (name, "all"):
            continue
        module = importlib.import_module(f".bench.{name}", __package__)
        print(f"{doing}…", file=sys.stderr, flush=True)
        result = run(module)
        if args.json:
            print(json.dumps({name: result} if args.what == "all" else result))
        else:
            print(module.format_table(result))
    return 0


# ---------------------------------------------------------------------- parser
def _dataset_parser(dataset_sub, kind: str, help: str, description: str, count: str,
                    default: int, what: str):
    """A ``dataset <kind>`` parser with the arguments every kind has: --out, --maps,
    the count (``count``), --seed, --quiet."""
    p = dataset_sub.add_parser(kind, help=help, description=description)
    p.add_argument("--out", required=True, metavar="DIR", help="where to write the set")
    p.add_argument("--maps", nargs="+", default=["maps/lab.yaml", "maps/office.yaml"],
                   metavar="FILE", help=f"maps to {what} (default lab and office)")
    names = [f"--{count}"] + (["--frames"] if count != "frames" else [])
    p.add_argument(*names, dest=count, type=_positive_int, default=default,
                   help=f"{count} in the set (default {default})")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _backend_option(p) -> None:
    """--backend: the runtimes of ``perception.runtime.BACKENDS``, spelt out here so that
    ``--help`` does not import torch."""
    p.add_argument("--backend", choices=["auto", "openvino", "onnx", "torch"], default="auto",
                   help="inference runtime, as in flight (default auto: the fastest for this "
                        "CPU, OpenVINO where it has native bf16, else onnxruntime)")


def _train_parser(train_sub, kind: str, help: str, description: str, *, epochs: int,
                  batch: int, batch_help: str | None = None, quiet: str = "no progress bar",
                  steps_help: str | None = None, augment_help: str | None = None):
    """A ``train <kind>`` parser with the arguments every trainer has (--data, --out,
    --epochs, --batch, --lr, --seed, --resume, --quiet) and, given ``steps_help``, the
    step-sampled trainers' --steps-per-epoch, --no-augment and --threads."""
    p = train_sub.add_parser(kind, help=help, description=description)
    p.add_argument("--data", nargs="+", required=True, metavar="DIR",
                   help=f"data set(s) made by `groundstation dataset {kind}`")
    p.add_argument("--out", required=True, metavar="FILE", help="checkpoint to write")
    p.add_argument("--epochs", type=_positive_int, default=epochs,
                   help=f"passes over the training split (default {epochs})")
    p.add_argument("--batch", type=_positive_int, default=batch,
                   help=batch_help or f"images a step (default {batch})")
    p.add_argument("--lr", type=_number(1e-6, 1.0, above_low=True), default=2e-3,
                   help="peak learning rate, decayed on a cosine to zero (default 2e-3)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of weights, order and augmentation (default 0)")
    if steps_help:
        p.add_argument("--steps-per-epoch", type=int, default=0,
                       help=f"steps per epoch (default: {steps_help})")
        p.add_argument("--no-augment", dest="augment", action="store_false", help=augment_help)
        p.add_argument("--threads", type=int, default=0,
                       help="torch threads (default: all cores)")
    p.add_argument("--resume", action="store_true", help="continue from --out.state")
    p.add_argument("--quiet", action="store_true", help=quiet)
    return p


CAMERA_LATENCY_HELP = ("the camera's latency, ms from the picture to its read (the receiver's "
                       "digitiser, USB, decoding; `groundstation camera latency` measures "
                       "it): frames are stamped when the picture was taken. Dry runs "
                       "simulate a receiver this late (default 0)")
SIMULATED_LATENCY_HELP = ("the simulated receiver hands each frame over this late, stamped "
                          "when taken (default 0)")


def _camera_latency_option(parser, help: str) -> None:
    """``--camera-latency MS`` (0-300), kept in ``args.camera_latency`` in seconds."""
    ms = _number(0.0, 300.0)
    parser.add_argument("--camera-latency", type=lambda text: ms(text) / 1000.0, default=0.0,
                        metavar="MS", help=help)


def _drone_or_dry_run(parser, dry_run_help: str, drone: str = "the real drone") -> None:
    """The required choice of a command that flies: ``--uri URI`` or ``--dry-run``."""
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--uri", help=f"{drone}, e.g. radio://0/80/2M/E7E7E7E7E7")
    which.add_argument("--dry-run", action="store_true", help=dry_run_help)


def _check_multiranger(args) -> None:
    if args.multiranger and not args.dry_run:
        raise UsageError("--multiranger is for dry runs (it fits the simulated drone with the "
                         "deck); a real drone's Multi-ranger is found and used by itself")


def _late(args) -> str:
    """", the camera N ms late" for a progress line, or nothing."""
    return f", the camera {1000 * args.camera_latency:.0f} ms late" if args.camera_latency else ""


def _group(sub, name: str, help: str, metavar: str):
    """A command with sub-commands (``sim serve``, ``train depth`` …): alone, it prints help."""
    group = sub.add_parser(name, help=help)
    group.set_defaults(func=lambda _args: group.print_help() or 2)
    return group.add_subparsers(dest=f"{name}_command", metavar=metavar)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="groundstation",
        description="Fly a Crazyflie 2.x indoors on its own, or its simulated twin.",
        epilog="Exit codes: 0 ok, 2 bad input, 3 no connection, 4 pre-flight refused, "
               "5 flight failed, 6 camera failed, 7 perception failed, 130 interrupted.")
    p.add_argument("--version", action="version", version=f"groundstation {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks and cflib's log")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    sim_sub = _group(sub, "sim", "the simulated Crazyflie", "SIMCOMMAND")
    serve = sim_sub.add_parser(
        "serve", help="serve simulated Crazyflies over UDP for cflib and cfclient",
        description="Serve simulated Crazyflies over UDP, one CRTP packet per datagram, as "
                    "CrazySim does: unmodified cflib programs and cfclient connect with "
                    "udp://HOST:PORT (set CFLIB_URI for cflib's examples).")
    serve.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    serve.add_argument("--port", type=_port, default=19850,
                       help="UDP port of the first drone (default 19850, where cflib scans)")
    serve.add_argument("--count", type=_positive_int, default=1,
                       help="number of drones, on consecutive ports (default 1)")
    serve.add_argument("--seed", type=int, default=0, help="seed of the first drone (default 0)")
    serve.add_argument("--no-flow-deck", action="store_true",
                       help="simulate a drone without its Flow deck")
    serve.add_argument("--multiranger", action="store_true",
                       help="simulate an attached Multi-ranger deck (range.* values)")
    serve.add_argument("--map", metavar="FILE",
                       help="fly in the world built from this corridor map (walls, obstacles, "
                            "people: collisions crash the drone, the Multi-ranger sees them); "
                            "the drone starts at the map's first place")
    _camera_latency_option(serve, "with --video-port: each frame is served this late, as a "
                                  "5.8 GHz receiver on USB delivers it (default 0)")
    serve.add_argument("--video-port", type=_port_or_zero, metavar="PORT",
                       help="also serve each drone's FPV camera (needs --map) as an MJPEG "
                            "stream at http://HOST:PORT/fpv.mjpg, drone i on PORT + i (0: "
                            "free ports), for `fly`/`follow --uri udp://… --camera URL`")
    serve.add_argument("--people-wait", type=_number(0.0, 3600.0), metavar="S",
                       help="with --map: the map's people stand at the start of their paths "
                            "until the drone has been in the air S seconds (a scene for "
                            "`follow`: someone in front of the camera at take-off)")
    serve.add_argument("--fps", type=_frame_rate, default=30.0,
                       help="camera frames per second with --video-port (default 30)")
    serve.add_argument("--battery", type=_fraction, default=1.0,
                       help="battery charge at power-on, 0-1 (default 1.0)")
    serve.set_defaults(func=cmd_sim_serve)

    scan = sub.add_parser("scan", help="list the Crazyflies the radio (or UDP) reaches",
                          description="Scan with cflib for Crazyflies: every channel and data "
                                      "rate of a Crazyradio PA, USB, and UDP peers on "
                                      "127.0.0.1:19850 onwards (`groundstation sim serve`, "
                                      "CrazySim). Prints each URI, for --uri.")
    scan.add_argument("--address", type=_radio_address, default=None, metavar="HEX",
                      help="the drone's radio address, e.g. E7E7E7E7E7 (cflib's default)")
    scan.add_argument("--json", action="store_true", help="last line: one JSON object")
    scan.set_defaults(func=cmd_scan)

    route = sub.add_parser("route", help="print the shortest route to a place",
                           description="Dijkstra over the map's corridors (Euclidean lengths). "
                                       "Places are named by id or alias, in any case.")
    route.add_argument("--to", required=True, metavar="PLACE", help="where to go")
    route.add_argument("--from", dest="start", metavar="PLACE",
                       help="where to start (default: the map's first place)")
    route.add_argument("--map", default=DEFAULT_MAP, metavar="FILE",
                       help=f"corridor map (default {DEFAULT_MAP})")
    route.set_defaults(func=cmd_route)

    doctor = sub.add_parser(
        "doctor", help="check this machine: models, runtimes, video, simulator, radio",
        description="Check what flying needs on this machine: Python and the packages, the "
                    "shipped models (loaded as flights load them) and how fast they run, "
                    "OpenCV's video (FFmpeg, an MJPG round trip, HOG), MuJoCo's offscreen "
                    "rendering for dry runs, a Crazyradio on USB and video devices for real "
                    "flights. Each line says ok, note (only some flights need it) or FAIL, "
                    "with what to do. Exit 1 when something fails.")
    doctor.add_argument("--json", action="store_true", help="one JSON object")
    doctor.set_defaults(func=cmd_doctor)

    map_sub = _group(sub, "map", "corridor maps", "MAPCOMMAND")
    mgen = map_sub.add_parser(
        "generate", help="write a random building as a map file",
        description="A random corridor map (jittered grid of junctions, loops, the odd "
                    "diagonal, offices along the corridors, random widths and ceiling, "
                    "walkers): buildings for training data and for flying unseen maps.")
    mgen.add_argument("--out", required=True, metavar="FILE", help="map file to write (.yaml)")
    mgen.add_argument("--places", type=_positive_int, default=16,
                      help="about how many places (default 16)")
    mgen.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    mgen.add_argument("--widths", type=float, nargs=2, metavar=("LO", "HI"),
                      help="corridor widths drawn from LO..HI m (default: 1.2–3 m as in "
                           "buildings; 4 7 makes halls, for heading crops seen from the side)")
    mgen.set_defaults(func=cmd_map_generate)
    mcheck = map_sub.add_parser(
        "check", help="check a map file of your building before flying it",
        description="Load a map as fly does, then look for what only shows in the air: "
                    "places no corridor reaches, corridors that cross with no place where "
                    "they meet, a place halfway along a corridor that does not stop there, "
                    "boxes that block the way or sit on a place; and notes (corridors too "
                    "narrow to steer round anything, boxes under the cruise height). --png "
                    "draws it with the places named and the findings ringed. Exit 2 when "
                    "there is a problem.")
    mcheck.add_argument("map", metavar="FILE", help="the map file (or a shipped map's name)")
    mcheck.add_argument("--png", metavar="FILE", help="also draw the map to this PNG")
    mcheck.add_argument("--scale", type=_number(5.0, 200.0), default=40.0,
                        help="pixels a metre in the picture (default 40)")
    mcheck.add_argument("--json", action="store_true", help="last line: one JSON object")
    mcheck.set_defaults(func=cmd_map_check)

    fly = sub.add_parser(
        "fly", help="fly to a place on the map",
        description="Plan the shortest route to PLACE, take off, follow it corridor by "
                    "corridor on the Flow-deck position estimate while the camera's obstacle "
                    "distances slow and steer the drone, and land at PLACE. --dry-run flies "
                    "the same code against a simulated Crazyflie in a world built from the map.",
        epilog="Exit codes: 0 landed at the place; 2 bad input (unknown place, bad map, no "
               "route); 3 link lost or degraded, no telemetry; 4 pre-flight refused; 5 crash; "
               "6 camera failed; 7 perception failed; 8 battery; 9 left the map (geofence); "
               "10 mission timeout; 11 landed away from the place; 130 Ctrl-C (landed); "
               "131 second Ctrl-C (emergency stop); 143 SIGTERM (landed). docs/safety.md")
    fly.add_argument("--to", required=True, metavar="PLACE", help="where to go (id or alias)")
    fly.add_argument("--from", dest="start", metavar="PLACE",
                     help="where the drone stands (default: the map's first place)")
    fly.add_argument("--map", default=DEFAULT_MAP, metavar="FILE",
                     help=f"corridor map (default {DEFAULT_MAP})")
    _drone_or_dry_run(fly, "fly a simulated Crazyflie (through cflib, on simulated time)")
    fly.add_argument("--camera", default="0", metavar="SRC",
                     help="real flights: video device index, file or URL (default 0)")
    fly.add_argument("--perception", default="nsidora", metavar="MODEL",
                     help="obstacle distances: nsidora (the shipped models/nsidora.pt, the "
                          "default), a checkpoint FILE, or oracle (the simulator's exact "
                          "distances: a simulator option, dry runs only)")
    fly.add_argument("--detector", default="people", metavar="DETECTOR",
                     help="people seen in the obstacle distances: people (the shipped "
                          "models/people.pt, the default), hog, a checkpoint .pt or ONNX "
                          "file, or none (the obstacle network alone)")
    fly.add_argument("--no-closing", action="store_true", help=NO_CLOSING_HELP)
    fly.add_argument("--looming", action="store_true", help=LOOMING_HELP)
    fly.add_argument("--grid", action="store_true", help=GRID_HELP)
    fly.add_argument("--parallax", action="store_true", help=PARALLAX_HELP)
    fly.add_argument("--side-parallax", action="store_true", help=SIDE_PARALLAX_HELP)
    fly.add_argument("--no-relocalise", action="store_true", help=NO_RELOCALISE_HELP)
    fly.add_argument("--seed", type=int, default=0,
                     help="dry runs: textures, lights, people, sensor noise (default 0)")
    fly.add_argument("--speed", type=_number(0.1, 1.5), default=0.6,
                     help="cruise speed, m/s (default 0.6)")
    fly.add_argument("--fov", type=_number(40.0, 150.0), default=90.0,
                     help="horizontal field of view of the camera, degrees: a person's range "
                          "from their size needs it; dry runs simulate it (default 90)")
    _camera_latency_option(fly, CAMERA_LATENCY_HELP)
    fly.add_argument("--clean-camera", action="store_true",
                     help="dry runs: no analog-video artefacts (noise, blur, dropouts)")
    fly.add_argument("--realtime", action="store_true",
                     help="dry runs: run at wall-clock pace instead of simulated time")
    fly.add_argument("--mode", choices=["onboard", "stream"], default="onboard",
                     help="how cruising is commanded: onboard = short on-board trajectories "
                          "(a dropped link leaves the drone hovering; default), stream = "
                          "hover setpoints at 50 Hz (a dropped link brings it down)")
    fly.add_argument("--safety", metavar="FILE",
                     help="YAML file overriding the safety supervisor's thresholds "
                          "(docs/safety.md lists them)")
    fly.add_argument("--inject", metavar="SPEC", action="append", type=_fault, default=[],
                     help="dry runs: inject a fault (repeatable), times after take-off: "
                          "link-loss@Ts[+Ds], packet-loss=P%%, latency=Nms, camera-freeze@Ts, "
                          "camera-black@Ts, camera-disconnect@Ts, battery-sag@Ts[=V], "
                          "perception-nan@Ts, flow-drift=xK")
    fly.add_argument("--timeout", type=_seconds, default=None,
                     help="give up and land after this many seconds of flight "
                          "(default 30 s + 3× the cruise time of the route)")
    fly.add_argument("--record", metavar="DIR", help=RECORD_HELP)
    fly.add_argument("--view", metavar="[HOST:]PORT", help=VIEW_HELP)
    fly.add_argument("--multiranger", action="store_true", help=MULTIRANGER_HELP)
    fly.add_argument("--ignore-multiranger", action="store_true", help=IGNORE_MULTIRANGER_HELP)
    fly.set_defaults(func=cmd_fly)

    follow = sub.add_parser(
        "follow", help="follow a walking person",
        description="Take off, find the person in the camera (models/people.pt, HOG, or "
                    "your ONNX detector), track them, read their walking direction from the crop "
                    "(models/heading.pt) and keep them centred at --distance, flying along "
                    "the trail they walked, anticipating with their heading, kept off walls by "
                    "the obstacle distances; out of sight: fly on to where they were last "
                    "seen, search by yawing, land after 15 s. --dry-run follows a simulated "
                    "walker (a generated walk with turns, or the map's first person).",
        epilog="Exit codes as `fly`; 5 also when the person was lost (after landing).")
    follow.add_argument("--map", default=DEFAULT_MAP, metavar="FILE",
                        help=f"corridor map (default {DEFAULT_MAP})")
    _drone_or_dry_run(follow, "a simulated Crazyflie and walker (through cflib, simulated time)")
    follow.add_argument("--distance", type=_number(0.8, 5.0), default=2.0,
                        help="metres kept to the person (2.0)")
    follow.add_argument("--seed", type=int, default=0, help="dry runs: world and walk (0)")
    follow.add_argument("--walk", choices=["generated", "map"], default="generated",
                        help="dry runs: a generated walk with turns, or the map's first person")
    follow.add_argument("--detector", default="people",
                        metavar="people|hog|FILE.pt|FILE.onnx|oracle",
                        help="person detector: people (models/people.pt, our learned detector, "
                             "default), hog (OpenCV's, no training data), a `train people` "
                             "checkpoint, an ONNX SSD/YOLO file, or oracle (the simulator's "
                             "exact boxes; dry runs only)")
    follow.add_argument("--heading", default="heading", metavar="heading|FILE|none",
                        help="heading model: the shipped models/heading.pt (default), a "
                             "checkpoint, or none (no heading feed-forward)")
    follow.add_argument("--no-feed-forward", action="store_true",
                        help="estimate heading but do not feed it forward (ablation)")
    follow.add_argument("--perception", default="nsidora", metavar="MODEL",
                        help="obstacle distances, as for fly (nsidora, FILE, or oracle in dry runs)")
    follow.add_argument("--camera", default="0", metavar="SRC",
                        help="real flights: video device index, file or URL (default 0)")
    follow.add_argument("--fov", type=_number(40.0, 150.0), default=90.0,
                        help="real camera: horizontal field of view, degrees (90)")
    _camera_latency_option(follow, CAMERA_LATENCY_HELP)
    follow.add_argument("--multiranger", action="store_true", help=MULTIRANGER_HELP)
    follow.add_argument("--ignore-multiranger", action="store_true", help=IGNORE_MULTIRANGER_HELP)
    follow.add_argument("--relocalise", action="store_true", help=FOLLOW_RELOCALISE_HELP)
    follow.add_argument("--width", type=_positive_int, default=256,
                        help="real camera: frame width in pixels the detector sees (256)")
    follow.add_argument("--from", dest="start", metavar="PLACE",
                        help="real flights: the place the drone stands on at take-off "
                             "(default: the map's first place)")
    follow.add_argument("--facing", type=float, default=0.0,
                        help="real flights: the drone's heading at take-off, degrees (map "
                             "frame: 0 east, 90 north; default 0)")
    follow.add_argument("--duration", type=_seconds, default=120.0,
                        help="real flights: land after this many seconds (120)")
    follow.add_argument("--alone", action="store_true",
                        help="dry runs: leave out the map's other walkers")
    follow.add_argument("--clean-camera", action="store_true",
                        help="dry runs: no analog-video artefacts")
    follow.add_argument("--realtime", action="store_true",
                        help="dry runs: at wall-clock pace instead of simulated time")
    follow.add_argument("--json", action="store_true", help="last line: one JSON object")
    follow.add_argument("--record", metavar="DIR", help=RECORD_HELP)
    follow.add_argument("--view", metavar="[HOST:]PORT", help=VIEW_HELP)
    follow.set_defaults(func=cmd_follow)

    dataset_sub = _group(sub, "dataset", "make training data in the simulator", "KIND")
    ddepth = _dataset_parser(
        dataset_sub, "depth", "frames with left/centre/right obstacle distances",
        "Render frames along randomized flights (positions, headings, heights, obstacles, "
        "people, textures, lights, camera artefacts) with the three window labels. Resumable: "
        "run again with a larger --frames to add more.", "frames", 10000, "fly in")
    ddepth.add_argument("--flight-frames", type=_positive_int, default=16,
                        help="consecutive frames per flight (16; the two-stream model needs "
                             "2 or more): fewer gives more distinct views for the same frames")
    ddepth.add_argument("--facing-boxes", type=_number(0.0, 1.0), default=0.0, metavar="P",
                        help="fraction of flights that start 0.08-1.4 m in front of a box, "
                             "facing it (0; with it, 2-5 boxes a building instead of 0-3)")
    ddepth.add_argument("--level-boxes", type=_number(0.0, 1.0), default=0.0, metavar="P",
                        help="of those, the fraction with the camera 3 cm under to 7 cm over "
                             "the box's top, where the drone's body meets it or just clears "
                             "it (0)")
    ddepth.add_argument("--facing-people", type=_number(0.0, 1.0), default=0.0, metavar="P",
                        help="fraction of flights that start 0.1-1.4 m from a person, who "
                             "may be anywhere across the view (0)")
    ddepth.add_argument("--slide", type=_number(0.0, 2.0), default=0.0, metavar="M_S",
                        help="each flight also drifts sideways at up to this speed (m/s), as "
                             "the drone does when it sidesteps (0: along its heading only)")
    ddepth.add_argument("--from-recording", nargs="+", metavar="DIR",
                        help="instead of rendering: the frames of flights kept with "
                             "`fly/follow --record`, labelled by the simulator (dry runs) or "
                             "by a Multi-ranger's front range (the centre window only)")
    ddepth.add_argument("--every", type=_positive_int, default=1, metavar="N",
                        help="with --from-recording: keep every N-th frame (1: all)")
    ddepth.add_argument("--nearer-than", type=_number(0.0, 100.0, above_low=True), default=None,
                        metavar="M",
                        help="with --from-recording: keep only frames whose centre window is "
                             "labelled nearer than M metres (where the flight decides: a box, "
                             "wall or person ahead; default: all)")
    ddepth.set_defaults(func=cmd_dataset_depth)
    dheading = _dataset_parser(
        dataset_sub, "heading", "person crops with their walking direction",
        "Render crops of walking people (varied bodies, clothes, skin and hair, buildings and "
        "lights, distances 1.4-5 m, camera heights 0.4-2 m, the person anywhere across the "
        "view, partial occlusion by other walkers, analog-video artefacts), labelled with the "
        "heading in the thesis's convention (E = 0, N = pi/2, relative to the camera), in "
        "ordered per-actor sequences at 5 frames/s for the semi-supervised loss; the 8 "
        "compass directions the crops show are balanced (halls from `map generate --widths "
        "4 7` give the side views). Resumable: run again with a larger --crops to add more.",
        "crops", 5000, "walk in")
    dheading.add_argument("--people", type=_positive_int,
                          help="simulated people (actors) to spread the crops over (default: "
                               "one per --sequence crops)")
    dheading.add_argument("--sequence", type=_positive_int, default=32,
                          help="crops per actor's sequence (default 32)")
    dheading.add_argument("--no-balance", dest="balance", action="store_false",
                          help="keep the views corridors give (mostly front and back) instead "
                               "of flattening the 8 compass directions the crops show: for "
                               "test sets that should look like flying")
    dheading.add_argument("--from-video", metavar="FILE",
                          help="instead of rendering: unlabeled per-person sequences from a "
                               "video file or a `--record` folder (detector + tracker, "
                               "5 frames/s)")
    dheading.add_argument("--detector", default="people", metavar="people|hog|FILE.pt|FILE.onnx",
                          help="--from-video: the person detector, as `follow --detector` "
                               "(default people: models/people.pt)")
    dheading.set_defaults(func=cmd_dataset_heading)
    dpeople = _dataset_parser(
        dataset_sub, "people", "frames with every person's box, for the learned detector",
        "Render FPV frames (256x160, analog artefacts) near walking people and anywhere in "
        "the building, with each visible person's exact box (frames.csv, boxes.csv, "
        "frames/). Resumable by whole worlds.", "frames", 5000, "render in")
    dpeople.add_argument("--near", type=_number(0.0, 1.0), default=0.0, metavar="P",
                         help="the fraction of frames near a walker taken from 0.6-1.2 m "
                              "instead of 1.2-7 m, where a hovering drone meets people who "
                              "wait or step aside (0)")
    dpeople.add_argument("--hard", type=_number(0.0, 1.0), default=0.0, metavar="P",
                         help="the fraction of frames taken close up (0.1-1.4 m) to a wall "
                              "or a box face, the worlds with boxes in their corridors: what "
                              "a detector must not take for a person (0)")
    dpeople.set_defaults(func=cmd_dataset_people)

    train_sub = _group(sub, "train", "train a network on recorded or rendered data", "KIND")
    tdepth = _train_parser(
        train_sub, "depth", "NSIDORA obstacle distances (or the two-stream baseline)",
        "Train NSIDOR-Net or the two-stream baseline on a depth data set. Runs unchanged under "
        "torchrun --nproc_per_node=N (DDP). Keeps the best checkpoint at --out and a resumable "
        "state at --out.state.", epochs=8, batch=32, quiet="no progress bar or epoch lines")
    tdepth.add_argument("--discretization", choices=["nsid", "nud", "sid", "ud"], default="nsid",
                        help="distance bins (default nsid, the paper's; nud, sid and ud for "
                             "its comparisons)")
    tdepth.add_argument("--head", choices=["ordinal", "coral"], default="ordinal",
                        help="ordinal: the paper's independent classifiers (default); coral: "
                             "rank-consistent, shared weights with ordered biases")
    tdepth.add_argument("--model", choices=["nsidora", "two-stream"], default="nsidora",
                        help="nsidora (default) or the two-stream regression baseline "
                             "(frame + optical flow)")
    tdepth.add_argument("--column-weight", type=_number(0.0, 100.0), default=0.0,
                        metavar="W",
                        help="also teach a column head (NSIDOR-Net only, training only) each "
                             "of the 8 feature-map columns' own distance, its ordinal loss "
                             "weighted W beside the windows' (0, the default: off; needs a "
                             "set with col0…col7)")
    tdepth.add_argument("--motion", action="store_true",
                        help="our variant, not the paper's: NSIDOR-Net also sees the previous "
                             "frame and the drone's motion and height between the two (the "
                             "set's poses; in flight, the state estimate's)")
    tdepth.add_argument("--correlate", action="store_true",
                        help="our variant, not the paper's: as --motion, but the network is "
                             "handed the correlation of the two frames' stem features (the "
                             "correspondence, FlowNetC's layer) instead of both pictures")
    tdepth.add_argument("--fine", action="store_true",
                        help="our variant, not the paper's: NSIDOR-Net's last residual block "
                             "keeps its resolution (128×10×16 features, dilated), for near "
                             "things at a window's edge")
    tdepth.add_argument("--width", type=_positive_int, default=1, metavar="W",
                        help="our variant, not the paper's: every layer of NSIDOR-Net W times "
                             "as many channels (default 1, the paper's ResNet-8)")
    tdepth.add_argument("--workers", type=int, default=None,
                        help="data loader processes (default: 1, or 0 where each process has "
                             "one core, as under torchrun on 2 cores: the loader then only "
                             "contends with the training for it)")
    tdepth.add_argument("--bf16", action="store_true",
                        help="bfloat16 autocast (weights stay fp32): ~25 %% faster on CPUs "
                             "with AMX or AVX-512 BF16")
    tdepth.add_argument("--max-steps", type=int, default=0,
                        help="stop each epoch after this many steps (smoke tests)")
    tdepth.add_argument("--init", metavar="FILE",
                        help="fine-tune: start from this checkpoint's weights (same model, "
                             "head and discretization) with a fresh optimizer and schedule")
    tdepth.set_defaults(func=cmd_train_depth)

    theading = _train_parser(
        train_sub, "heading", "heading direction of a person (the thesis's HDE models)",
        "Train an extractor (base: Table 3.1, mobile: Table 3.2) with an estimator (vanilla, "
        "rnn, or ssl: vanilla plus the temporal triplet loss on each actor's unlabeled "
        "sequence) on a heading data set. Keeps the checkpoint with the lowest validation MSE "
        "at --out and a resumable state at --out.state.", epochs=10, batch=64,
        batch_help="labeled batch (64)", steps_help="one pass over the labeled crops",
        augment_help="no augmentation (for checking that a set can be fitted)")
    theading.add_argument("--val", nargs="+", metavar="DIR",
                          help="validation set(s) (default: every 10th actor of --data)")
    theading.add_argument("--extractor", choices=["base", "mobile"], default="mobile",
                          help="feature extractor: the thesis's base (Table 3.1) or mobile "
                               "(Table 3.2, default) network")
    theading.add_argument("--estimator", choices=["vanilla", "rnn", "ssl"], default="vanilla",
                          help="vanilla (an FC layer, default), rnn (the feature in four steps "
                               "through a GRU cell) or ssl (vanilla plus the temporal triplet "
                               "loss on unlabeled sequences)")
    theading.add_argument("--labeled-fraction", type=_number(0.0, 1.0, above_low=True),
                          default=1.0, help="share of training crops whose labels are used (1)")
    theading.add_argument("--size", type=_positive_int, default=64,
                          help="input crop size in pixels (64; the thesis used 192)")
    theading.add_argument("--sequence", type=_positive_int, default=32,
                          help="unlabeled crops per SSL step, one actor's (32)")
    theading.add_argument("--triplets", type=_positive_int, default=64,
                          help="random triplets per unlabeled sequence (64)")
    theading.add_argument("--lam", "--lambda", dest="lam", type=float, default=0.005,
                          help="weight of the unsupervised loss, lambda (0.005, Table 5.2)")
    theading.add_argument("--epsilon", type=float, default=0.005,
                          help="triplet margin epsilon (0.005)")
    theading.set_defaults(func=cmd_train_heading)

    tpeople = _train_parser(
        train_sub, "people", "the learned person detector (CenterNet, one class)",
        "Train the person detector of perception/people_net.py on people sets. Keeps the "
        "checkpoint with the best validation AP50 at --out and a resumable state at "
        "--out.state.", epochs=10, batch=32, steps_help="one pass over the frames",
        augment_help="no augmentation")
    tpeople.add_argument("--val", required=True, metavar="DIR", help="validation set")
    tpeople.add_argument("--width", type=_multiple_of_16, default=16,
                         help="channels of the first stage, a multiple of 16 (16): torch "
                              "2.13's channels-last backward crashes with 8 or 12 here")
    tpeople.add_argument("--init", metavar="FILE",
                         help="fine-tune: start from this detector's weights (the same "
                              "--width) with a fresh optimizer and schedule")
    tpeople.set_defaults(func=cmd_train_people)

    eval_sub = _group(sub, "eval", "evaluate a trained network", "KIND")
    epeople = eval_sub.add_parser(
        "people", help="person detectors side by side on a people set",
        description="AP at IoU 0.5, precision and recall at each detector's threshold, recall "
                    "by box height (far < 30 px, mid, near >= 80 px), false alarms per frame, "
                    "batch-1 frames/s with preprocessing.")
    epeople.add_argument("--data", required=True, metavar="DIR",
                         help="a set made by `groundstation dataset people`")
    epeople.add_argument("--detector", nargs="+", default=["people", "hog"],
                         metavar="people|hog|FILE.pt|FILE.onnx",
                         help="detectors to score (default: the shipped one and HOG)")
    epeople.add_argument("--json", action="store_true", help="last line: one JSON object")
    epeople.set_defaults(func=cmd_eval_people)
    edepth = eval_sub.add_parser(
        "depth", help="the NSIDORA paper's metrics on a data set",
        description="Danger/safe accuracy, precision, recall, F1; decision-area RMSE; RMSE over "
                    "the first 10 decision classes; per-class RMSE (and a PNG); batch-1 fps.")
    edepth.add_argument("--model", required=True, metavar="FILE",
                        help="a `train depth` checkpoint (NSIDORA or two-stream)")
    source = edepth.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", nargs="+", metavar="DIR", help="a depth data set")
    source.add_argument("--map", metavar="FILE", help="render a fresh set from this map")
    edepth.add_argument("--frames", type=_positive_int, default=1000,
                        help="frames to render with --map (1000)")
    edepth.add_argument("--seed", type=int, default=12345, help="seed for --map (12345)")
    edepth.add_argument("--decoder", choices=["penalty", "dorn", "coral"], default=None,
                        help="ordinal decoder (default: penalty; coral for a CORAL head)")
    _backend_option(edepth)
    edepth.add_argument("--plot", metavar="PNG", help="write the per-class RMSE chart here")
    edepth.add_argument("--json", action="store_true", help="last line: one JSON object")
    edepth.set_defaults(func=cmd_eval_depth)

    eheading = eval_sub.add_parser(
        "heading", help="heading-direction metrics of a model",
        description="MSE, AngleDiff (rad, wrapped to [0, pi]) and Acc (AngleDiff <= pi/8) of a "
                    "heading model on a data set, or on crops rendered now from --maps with "
                    "--seed (default: the ring map, which no shipped training uses); each crop "
                    "batch-1 through the flight's runtime, the box's bearing taken off.")
    eheading.add_argument("--model", required=True, metavar="FILE",
                          help="a `train heading` checkpoint")
    src = eheading.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", nargs="+", metavar="DIR", help="data set(s) to score")
    src.add_argument("--frames", "--crops", type=_positive_int, metavar="N",
                     help="render N crops now")
    eheading.add_argument("--maps", nargs="+", metavar="FILE", help="maps for --frames")
    eheading.add_argument("--seed", type=int, default=99, help="seed for --frames (99)")
    _backend_option(eheading)
    eheading.add_argument("--json", action="store_true", help="last line: one JSON object")
    eheading.set_defaults(func=cmd_eval_heading)

    efollow = eval_sub.add_parser(
        "follow", help="follow N simulated walks per map, with and without heading feed-forward",
        description="Generated walks with turns on each map, each followed by the code of "
                    "`follow --dry-run` (detector, tracker, heading, NSIDORA, cflib) on "
                    "simulated time, once with the heading feed-forward and once without (the "
                    "same walk, walker and world). Reports the share of each walk the person "
                    "was in view (truth), the distance error and collisions.")
    efollow.add_argument("--maps", nargs="+", metavar="FILE",
                         default=["maps/lab.yaml", "maps/ring.yaml", "maps/office.yaml"],
                         help="maps to walk on (default: the shipped lab, ring, office)")
    efollow.add_argument("--n", type=_positive_int, default=5, help="walks per map (5)")
    efollow.add_argument("--seed", type=int, default=0, help="first walk's seed (0)")
    efollow.add_argument("--detector", default="people",
                         metavar="people|hog|FILE.pt|FILE.onnx|oracle",
                         help="person detector, as for follow (default people)")
    efollow.add_argument("--heading", default="heading", metavar="heading|FILE|none",
                         help="heading model, as for follow (default the shipped one)")
    efollow.add_argument("--perception", default="nsidora", metavar="oracle|nsidora|FILE",
                         help="obstacle distances, as for fly (default the shipped NSIDORA)")
    efollow.add_argument("--no-ablation", action="store_true",
                         help="only with feed-forward (half the time)")
    efollow.add_argument("--jobs", type=_positive_int, default=2, help="processes (2)")
    _camera_latency_option(efollow, SIMULATED_LATENCY_HELP)
    efollow.add_argument("--multiranger", action="store_true",
                         help=SIMULATED_MULTIRANGER_HELP)
    efollow.add_argument("--relocalise", action="store_true", help=FOLLOW_RELOCALISE_HELP)
    efollow.add_argument("--out", metavar="DIR", help="write walks.jsonl here")
    efollow.add_argument("--json", action="store_true", help="last line: one JSON object")
    efollow.set_defaults(func=cmd_eval_follow)

    emissions = eval_sub.add_parser(
        "missions", help="fly N random missions closed-loop in the simulator",
        description="Random start and goal places, random boxes in the corridors (a gap "
                    "always left), walkers, building looks; each flown by the code of `fly "
                    "--dry-run` (cflib and all) on the simulated clock. A mission succeeds "
                    "when the drone lands within 0.5 m of the goal, without a collision, "
                    "inside the time limit (30 s + 5 s per metre of route).")
    emissions.add_argument("--maps", nargs="+", metavar="FILE",
                           default=["maps/lab.yaml", "maps/ring.yaml", "maps/office.yaml"],
                           help="maps, taken in turn (default: the shipped lab, ring, office)")
    emissions.add_argument("--n", type=_positive_int, default=100, help="missions (100)")
    emissions.add_argument("--seed", type=int, default=0, help="seed (0)")
    emissions.add_argument("--perception", default="nsidora", metavar="oracle|nsidora|FILE",
                           help="obstacle distances: the shipped NSIDORA model (default), a "
                                "checkpoint, or the simulator's exact ones")
    emissions.add_argument("--detector", default="people", metavar="DETECTOR",
                           help="people seen in the obstacle distances, as `fly --detector`: "
                                "people (default), hog, FILE, or none")
    emissions.add_argument("--no-closing", action="store_true", help=NO_CLOSING_HELP)
    emissions.add_argument("--looming", action="store_true", help=LOOMING_HELP)
    emissions.add_argument("--grid", action="store_true", help=GRID_HELP)
    emissions.add_argument("--parallax", action="store_true", help=PARALLAX_HELP)
    emissions.add_argument("--side-parallax", action="store_true", help=SIDE_PARALLAX_HELP)
    emissions.add_argument("--no-relocalise", action="store_true", help=NO_RELOCALISE_HELP)
    emissions.add_argument("--set", action="append", type=_config_setting, metavar="FIELD=VALUE",
                           help="for an experiment: a field of the flight's FlightConfig "
                                "(groundstation/control/flight.py), as flip_after_s=2, of "
                                "its closing memory's (closing.py), as closing.forget_s=2, or "
                                "of --grid's (obstacle_grid.py), as grid.band_m=0; repeat for "
                                "more")
    emissions.add_argument("--no-walkers", action="store_true",
                           help="the same missions with nobody walking (neither the extra "
                                "walkers nor the map's own): to compare two versions of the "
                                "flight on boxes and walls, where only the change moves a "
                                "flight (walkers keep their own clock)")
    emissions.add_argument("--only", type=_mission_numbers, metavar="N,N,…",
                           help="fly just these missions of the --n (1-based, as `eval "
                                "compare` numbers them): to fly a failed one again")
    _camera_latency_option(emissions, SIMULATED_LATENCY_HELP)
    emissions.add_argument("--multiranger", action="store_true",
                           help=SIMULATED_MULTIRANGER_HELP)
    emissions.add_argument("--jobs", type=_positive_int, default=2,
                           help="missions flown at once, one process each (default 2)")
    emissions.add_argument("--out", metavar="DIR",
                           help="write missions.jsonl, a log per mission, a PNG per failure "
                                "(each as its mission ends: a stopped run keeps them)")
    emissions.add_argument("--record", metavar="DIR",
                           help="keep each mission's flight in DIR/mission-NNN/ as `fly "
                                "--record` does (video, streams, outcome): for `recording show`, "
                                "or `dataset depth --from-recording` (frames the drone met "
                                "on its own flights, with the simulator's labels)")
    emissions.add_argument("--json", action="store_true", help="last line: one JSON object")
    emissions.set_defaults(func=cmd_eval_missions)

    ecompare = eval_sub.add_parser(
        "compare", help="two `eval missions` runs of the same missions, mission by mission",
        description="Pairs the missions two runs of `eval missions --out` both flew (the same "
                    "--maps, --seed and --no-walkers; a run stopped part way will do): how "
                    "many flew alike, which the second run fixed and which it broke, and a "
                    "sign test of that split. Over 100 missions two versions of the flight "
                    "differ by two or three collisions by chance alone; judge a change on "
                    "the missions it changed.")
    ecompare.add_argument("a", metavar="RUN_A", help="the first run's --out folder (the base)")
    ecompare.add_argument("b", metavar="RUN_B", help="the second run's --out folder (the change)")
    ecompare.add_argument("--json", action="store_true", help="last line: one JSON object")
    ecompare.set_defaults(func=cmd_eval_compare)

    rec_sub = _group(sub, "recording", "look at a flight kept with --record", "RECCOMMAND")
    rshow = rec_sub.add_parser(
        "show", help="sum up a recorded flight",
        description="The outcome of a flight recorded with `fly/follow --record DIR`, how "
                    "long it flew, the camera's frame rate and its longest gap, the nearest "
                    "obstacle reading, and the messages it printed, with their times.")
    rshow.add_argument("folder", metavar="DIR", help="the folder given to --record")
    rshow.add_argument("--last", type=_positive_int, default=None, metavar="N",
                       help="only the last N messages")
    rshow.add_argument("--json", action="store_true", help="one JSON object")
    rshow.set_defaults(func=cmd_recording_show)
    rvideo = rec_sub.add_parser(
        "video", help="the recorded video with what the ground station knew on each frame",
        description="Write a copy of the recording's video with, on each frame, the three "
                    "obstacle windows' readings as coloured bars (danger red, decision amber, "
                    "safe green; the simulator's truth beside them in dry runs), the followed "
                    "person's box, range and heading, and below it the time, the position "
                    "estimate, the setpoint in force and the latest progress line; beside it "
                    "the map with the route, the estimate's trail and the drone: why the "
                    "drone did what it did, frame by frame.")
    rvideo.add_argument("folder", metavar="DIR", help="the folder given to --record")
    rvideo.add_argument("--out", required=True, metavar="FILE",
                        help="the video to write: .avi (MJPG) or .mp4 (mp4v)")
    rvideo.add_argument("--scale", type=int, choices=(1, 2, 3, 4), default=3,
                        help="how many times larger than the recorded frames (default 3)")
    rvideo.add_argument("--map", metavar="FILE",
                        help="the map for the panel beside the picture (default: the "
                             "recording's own, if it can be found)")
    rvideo.add_argument("--no-map", action="store_true",
                        help="the picture alone, without the map panel")
    rvideo.set_defaults(func=cmd_recording_video)

    camera_sub = _group(sub, "camera", "check a camera", "CAMERACOMMAND")
    ccheck = camera_sub.add_parser(
        "check", help="open a camera and report its frames",
        description="Open a video device (the FPV receiver is usually 0), file or URL, read "
                    "frames for a few seconds and report size, rate, drops, and a black or "
                    "frozen picture. Exit 6 if it does not open or sends nothing.")
    ccheck.add_argument("--camera", default="0", metavar="SRC",
                        help="device index, video file or URL (default 0)")
    ccheck.add_argument("--seconds", type=_seconds, default=3.0, help="how long to read (3 s)")
    ccheck.set_defaults(func=cmd_camera_check)
    clat = camera_sub.add_parser(
        "latency", help="measure how late the FPV picture arrives (for --camera-latency)",
        description="Measure the camera's latency — from the picture to OpenCV's read "
                    "returning it (the receiver's digitiser, USB, decoding) — on the drone "
                    "itself: it hovers where it stands and turns left and right for a few "
                    "seconds (or, with --by-hand, stays down while you turn it), and the "
                    "picture's turning is lined up with the gyro's. Prints the value to give "
                    "fly and follow as --camera-latency. Needs a lit, textured view a metre "
                    "or more away. Exit 6 if the picture does not follow the turns.")
    _drone_or_dry_run(clat, "rehearse on the simulator, its receiver --simulate ms late",
                      "the drone")
    clat.add_argument("--camera", default="0", metavar="SRC",
                      help="video device index or URL (default 0)")
    clat.add_argument("--by-hand", action="store_true",
                      help="do not take off: turn the powered drone by hand, a quarter turn "
                           "each way about once a second, for the whole --seconds")
    clat.add_argument("--seconds", type=_number(5.0, 60.0), default=12.0,
                      help="how long to turn (default 12 s)")
    clat.add_argument("--fov", type=_number(40.0, 150.0), default=90.0,
                      help="horizontal field of view of the camera, degrees (default 90)")
    clat.add_argument("--map", default=DEFAULT_MAP, metavar="FILE",
                      help=f"the map the drone stands on (default {DEFAULT_MAP}); it hovers "
                           f"at its cruise height")
    clat.add_argument("--from", dest="start", metavar="PLACE",
                      help="where the drone stands (default: the map's first place)")
    clat.add_argument("--facing", type=float, default=0.0, metavar="DEG",
                      help="its heading on the map, degrees counter-clockwise from +x "
                           "(default 0)")
    clat.add_argument("--perception", default="nsidora", metavar="MODEL",
                      help="what watches for obstacles while it hovers (default nsidora)")
    clat.add_argument("--simulate", type=_number(0.0, 300.0), default=80.0, metavar="MS",
                      help="dry runs: the simulated receiver's latency (default 80 ms)")
    clat.add_argument("--seed", type=int, default=0, help="dry runs: the world's seed")
    clat.add_argument("--json", action="store_true",
                      help="end with one JSON line: latency_ms, correlation, kept, "
                           "segments_ms, frames, turn_deg_s")
    clat.set_defaults(func=cmd_camera_latency)

    model_sub = _group(sub, "model", "inspect a trained model file", "MODELCOMMAND")
    mcheck = model_sub.add_parser(
        "check", help="load a checkpoint and describe it",
        description="Load a checkpoint the safe way (weights only) and check it against its "
                    "architecture: names, shapes, finite weights. Exit 2 with the reason if "
                    "it is not usable.")
    mcheck.add_argument("file", metavar="FILE", help="checkpoint (.pt)")
    mcheck.set_defaults(func=cmd_model_check)

    bench = sub.add_parser("bench", help="measure speed and timing, print the figures")
    bench.add_argument("what", nargs="?", default="all",
                       choices=["link", "perception", "pipeline", "planner", "render", "looming",
                                "parallax", "all"],
                       help="which benchmark (default all)")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--seconds", type=_seconds, default=10.0,
                       help="length of the streaming test (default 10 s)")
    bench.add_argument("--connects", type=_positive_int, default=5,
                       help="connections to time (default 5)")
    bench.add_argument("--threads", type=_positive_int, default=1,
                       help="perception: CPU threads for inference (default 1, as in flight)")
    bench.add_argument("--detector", default="people", metavar="people|hog|FILE",
                       help="pipeline: the person detector (default people, the shipped one)")
    bench.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.debug else logging.ERROR,
                        format="%(levelname)s %(name)s: %(message)s")
    if not args.debug:  # cflib logs expected link errors with tracebacks: ours say it in a line
        logging.getLogger("cflib").setLevel(logging.CRITICAL)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except GroundstationError as e:
        if args.debug:
            raise
        print(f"groundstation: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("groundstation: interrupted", file=sys.stderr)
        return 130
