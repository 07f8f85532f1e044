"""The one entry point: ``groundstation COMMAND …``.

Exit codes: 0 success; 1 unexpected error; 2 bad usage or input; 3 no connection / link lost;
4 pre-flight check refused; 5 flight failed; 6 camera failed; 7 perception failed;
130 interrupted.
"""
from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading

from . import __version__
from .errors import CameraError, GroundstationError, UsageError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be 1 or more")
    return value


def _port(text: str) -> int:
    value = _positive_int(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a UDP port (1-65535)")
    return value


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


# ---------------------------------------------------------------------- sim serve
def cmd_sim_serve(args) -> int:
    from .sim.crazyflie import SimCrazyflie
    from .sim.udp import UdpServer

    worlds, start = [None] * args.count, (0.0, 0.0, 0.0, 0.0)
    if args.map:
        from .maps import load_map
        from .sim.world import MapWorld
        m = load_map(args.map)
        worlds = [MapWorld(m, seed=args.seed + i) for i in range(args.count)]
        for w in worlds:
            w.drone_starts_at(*m.start.xy)
        start = (*m.start.xy, 0.0, 0.0)
    sims = [SimCrazyflie(seed=args.seed + i, flow_deck=not args.no_flow_deck,
                         multiranger=args.multiranger, battery_soc=args.battery,
                         auto_reboot=True, name=f"cf{i}", world=worlds[i], start=start)
            for i in range(args.count)]
    try:
        server = UdpServer(sims, host=args.host, port=args.port).start()
    except OSError as e:
        raise UsageError(f"cannot serve on {args.host}:{args.port}: {e.strerror or e}; "
                         f"pick another --port or stop the program using it") from None
    decks = "Flow deck v2" if not args.no_flow_deck else "no Flow deck"
    decks += " + Multi-ranger" if args.multiranger else ""
    decks += f", in {args.map}" if args.map else ""
    print(f"groundstation {__version__}: serving {args.count} simulated Crazyflie 2.1 "
          f"({decks}, seed {args.seed}) over UDP:", flush=True)
    for uri in server.uris:
        print(f"  {uri}", flush=True)
    print(f"connect with cflib or cfclient, e.g.  CFLIB_URI={server.uris[0]} python3 script.py",
          flush=True)
    print("Ctrl-C stops the server.", flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    seen = [0] * len(sims)
    try:
        while not stop.wait(0.2):
            for i, sim in enumerate(sims):
                for t, what in sim.events[seen[i]:]:
                    print(f"[{server.uris[i]} t={t:.2f}s] {what}", flush=True)
                seen[i] = len(sim.events)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    print("server stopped", flush=True)
    return 0


# ---------------------------------------------------------------------- route
DEFAULT_MAP = "maps/lab.yaml"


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


def cmd_map_generate(args) -> int:
    import os
    from pathlib import Path

    import yaml

    from .mapgen import generate
    from .maps import parse_map

    doc = generate(args.seed, args.places)
    m = parse_map(doc, args.out)
    out = Path(args.out)
    tmp = out.with_name(out.name + ".tmp")
    try:
        tmp.write_text(yaml.safe_dump(doc, sort_keys=False, width=100, default_flow_style=None))
        os.replace(tmp, out)
    except OSError as e:
        if tmp.parent.exists():
            tmp.unlink(missing_ok=True)  # nothing half-written stays
        raise UsageError(f"{out}: cannot write the map ({e.strerror}); pick a writable "
                         f"path") from None
    length = sum(c.length for c in m.corridors)
    print(f"{out}: {m.name}, {len(m.places)} places, {len(m.corridors)} corridors "
          f"({length:.0f} m), ceiling {m.ceiling} m, {len(m.people)} walkers")
    return 0


# ---------------------------------------------------------------------- fly
def cmd_fly(args) -> int:
    from .control.safety import SafetyConfig
    from .maps import load_map
    from .planner import plan

    m = load_map(args.map)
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
    model = _obstacle_model(args)
    if not args.dry_run:
        return _fly_real(args, m, route, goal, model)
    return _fly_dry_run(args, m, route, goal, model)


SHIPPED_MODEL = "models/nsidora.pt"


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


def _fly_real(args, m, route, goal, model) -> int:
    import asyncio

    from .camera import CaptureCamera, parse_source
    from .drone import Drone
    from .mission import fly_to

    print(f"flying {args.uri} on {model.name}, camera {args.camera}", flush=True)
    asyncio.run(fly_to(Drone(mode=args.mode), args.uri, CaptureCamera(parse_source(args.camera)),
                       model, m, route, progress=lambda line: print(line, flush=True),
                       config=_flight_config(args), safety=args.safety, limit_s=args.timeout))
    return 0


def _flight_config(args):
    from .control.flight import FlightConfig
    return FlightConfig(cruise=args.speed)


def _fly_dry_run(args, m, route, goal, model) -> int:
    from .errors import FlightError
    from .sim.camera import Artefacts
    from .sim.dryrun import dry_run
    from .sim.world import CameraSpec

    seen = "oracle (the simulator's exact distances)" if model is None else \
        f"{model.name} ({getattr(model, 'backend', 'python')})"
    print(f"dry run: simulated Crazyflie (seed {args.seed}) under cflib, MuJoCo world from "
          f"{m.source}, perception: {seen}", flush=True)
    result = dry_run(m, route, seed=args.seed, model=model,
                     progress=lambda line: print(line, flush=True),
                     camera=CameraSpec(hfov_deg=args.fov),
                     artefacts=Artefacts.none() if args.clean_camera else Artefacts(),
                     config=_flight_config(args), realtime=args.realtime,
                     limit_s=args.timeout, faults=args.inject, mode=args.mode,
                     safety=args.safety)
    speed = result.sim_time_s / max(result.wall_s, 1e-9)
    print(f"dry run: {result.sim_time_s:.1f} s simulated in {result.wall_s:.1f} s wall "
          f"({speed:.1f}× real time); the drone is {result.truth_miss_m:.2f} m from {goal.id}"
          + (f"; crash: {result.crash_reason}" if result.crashed else ""), flush=True)
    if result.error is not None:
        raise result.error
    if result.truth_miss_m > 0.5:
        raise FlightError(f"the simulated drone landed {result.truth_miss_m:.2f} m from "
                          f"{goal.id} (its estimate drifted)")
    return 0


# ---------------------------------------------------------------------- dataset
def cmd_dataset_depth(args) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from .training.depth_data import generate, read_rows

    out = Path(args.out)
    have = len(read_rows(out)) if (out / "labels.csv").exists() else 0
    if have >= args.frames:
        print(f"{out}: already has {have} frames")
        return 0
    with tqdm(total=args.frames, initial=have, unit="frame", desc="rendering",
              disable=args.quiet) as bar:
        n = generate(out, args.maps, args.frames, args.seed, progress=bar.update)
    print(f"{out}: {n} frames with window labels (labels.csv, frames/)")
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


def cmd_eval_depth(args) -> int:
    from .training.eval_depth import run

    result = run(args)
    if args.json:
        print(json.dumps(result))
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
    print(f"{args.n} missions on {', '.join(Path(p).stem for p in args.maps)} (seed "
          f"{args.seed}), perception: {Path(perception).name}, {args.jobs} process(es)",
          flush=True)
    result = evaluate(args.maps, args.n, args.seed, perception, args.jobs, args.out,
                      progress=lambda line: print(line, flush=True))
    causes = ", ".join(f"{k} {v}" for k, v in result["failures"].items()) or "none"
    print(f"success {result['successes']}/{result['missions']} "
          f"({100 * result['success_rate']:.0f} %), collisions {result['collisions']}, "
          f"failures: {causes}")
    if result["mean_flight_s"] is not None:
        print(f"mean flight {result['mean_flight_s']:.1f} s, path/route "
              f"{result['path_over_route']:.2f}, least clearance {result['min_clearance_m']:.2f} m "
              f"(median of missions {result['median_min_clearance_m']:.2f} m), "
              f"{result['wall_s']:.0f} s wall" + (f"; logs in {args.out}" if args.out else ""))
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
            first = await asyncio.wait_for(cam.frames.next(), 5.0)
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
    serve.add_argument("--battery", type=_fraction, default=1.0,
                       help="battery charge at power-on, 0-1 (default 1.0)")
    serve.set_defaults(func=cmd_sim_serve)

    route = sub.add_parser("route", help="print the shortest route to a place",
                           description="Dijkstra over the map's corridors (Euclidean lengths). "
                                       "Places are named by id or alias, in any case.")
    route.add_argument("--to", required=True, metavar="PLACE", help="where to go")
    route.add_argument("--from", dest="start", metavar="PLACE",
                       help="where to start (default: the map's first place)")
    route.add_argument("--map", default=DEFAULT_MAP, metavar="FILE",
                       help=f"corridor map (default {DEFAULT_MAP})")
    route.set_defaults(func=cmd_route)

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
    mgen.set_defaults(func=cmd_map_generate)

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
    target = fly.add_mutually_exclusive_group(required=True)
    target.add_argument("--uri", help="the real drone, e.g. radio://0/80/2M/E7E7E7E7E7")
    target.add_argument("--dry-run", action="store_true",
                        help="fly a simulated Crazyflie (through cflib, on simulated time)")
    fly.add_argument("--camera", default="0", metavar="SRC",
                     help="real flights: video device index, file or URL (default 0)")
    fly.add_argument("--perception", default="nsidora", metavar="MODEL",
                     help="obstacle distances: nsidora (the shipped models/nsidora.pt, the "
                          "default), a checkpoint FILE, or oracle (the simulator's exact "
                          "distances: a simulator option, dry runs only)")
    fly.add_argument("--seed", type=int, default=0,
                     help="dry runs: textures, lights, people, sensor noise (default 0)")
    fly.add_argument("--speed", type=_number(0.1, 1.5), default=0.6,
                     help="cruise speed, m/s (default 0.6)")
    fly.add_argument("--fov", type=_number(40.0, 150.0), default=90.0,
                     help="dry runs: horizontal field of view of the camera, degrees (default 90)")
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
    fly.set_defaults(func=cmd_fly)

    dataset_sub = _group(sub, "dataset", "make training data in the simulator", "KIND")
    ddepth = dataset_sub.add_parser(
        "depth", help="frames with left/centre/right obstacle distances",
        description="Render frames along randomized flights (positions, headings, heights, "
                    "obstacles, people, textures, lights, camera artefacts) with the three "
                    "window labels. Resumable: run again with a larger --frames to add more.")
    ddepth.add_argument("--out", required=True, metavar="DIR", help="where to write the set")
    ddepth.add_argument("--maps", nargs="+", default=["maps/lab.yaml", "maps/office.yaml"],
                        metavar="FILE", help="maps to fly in (default lab and office)")
    ddepth.add_argument("--frames", type=_positive_int, default=10000,
                        help="frames in the set (default 10000)")
    ddepth.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    ddepth.add_argument("--quiet", action="store_true", help="no progress bar")
    ddepth.set_defaults(func=cmd_dataset_depth)

    train_sub = _group(sub, "train", "train a network on recorded or rendered data", "KIND")
    tdepth = train_sub.add_parser(
        "depth", help="NSIDORA obstacle distances (or the two-stream baseline)",
        description="Train NSIDOR-Net or the two-stream baseline on a depth data set. Runs "
                    "unchanged under torchrun --nproc_per_node=N (DDP). Keeps the best "
                    "checkpoint at --out and a resumable state at --out.state.")
    tdepth.add_argument("--data", nargs="+", required=True, metavar="DIR",
                        help="data set(s) made by `groundstation dataset depth`")
    tdepth.add_argument("--out", required=True, metavar="FILE", help="checkpoint to write")
    tdepth.add_argument("--discretization", choices=["nsid", "nud", "sid", "ud"], default="nsid")
    tdepth.add_argument("--head", choices=["ordinal", "coral"], default="ordinal")
    tdepth.add_argument("--model", choices=["nsidora", "two-stream"], default="nsidora")
    tdepth.add_argument("--epochs", type=_positive_int, default=8)
    tdepth.add_argument("--batch", type=_positive_int, default=32)
    tdepth.add_argument("--lr", type=_number(1e-6, 1.0, above_low=True), default=2e-3)
    tdepth.add_argument("--seed", type=int, default=0)
    tdepth.add_argument("--workers", type=int, default=1, help="data loader processes (1)")
    tdepth.add_argument("--bf16", action="store_true",
                        help="bfloat16 autocast (weights stay fp32): ~25 %% faster on CPUs "
                             "with AMX or AVX-512 BF16")
    tdepth.add_argument("--max-steps", type=int, default=0,
                        help="stop each epoch after this many steps (smoke tests)")
    tdepth.add_argument("--resume", action="store_true", help="continue from --out.state")
    tdepth.add_argument("--quiet", action="store_true", help="no progress bar or epoch lines")
    tdepth.set_defaults(func=cmd_train_depth)

    eval_sub = _group(sub, "eval", "evaluate a trained network", "KIND")
    edepth = eval_sub.add_parser(
        "depth", help="the NSIDORA paper's metrics on a data set",
        description="Danger/safe accuracy, precision, recall, F1; decision-area RMSE; RMSE over "
                    "the first 10 decision classes; per-class RMSE (and a PNG); batch-1 fps.")
    edepth.add_argument("--model", required=True, metavar="FILE")
    source = edepth.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", nargs="+", metavar="DIR", help="a depth data set")
    source.add_argument("--map", metavar="FILE", help="render a fresh set from this map")
    edepth.add_argument("--frames", type=_positive_int, default=1000)
    edepth.add_argument("--seed", type=int, default=12345)
    edepth.add_argument("--decoder", choices=["penalty", "dorn", "coral"], default=None,
                        help="ordinal decoder (default: penalty; coral for a CORAL head)")
    edepth.add_argument("--backend", choices=["auto", "openvino", "onnx", "torch"],
                        default="auto", help="inference runtime, as in flight (default auto: "
                                             "the fastest installed)")
    edepth.add_argument("--plot", metavar="PNG", help="write the per-class RMSE chart here")
    edepth.add_argument("--json", action="store_true", help="last line: one JSON object")
    edepth.set_defaults(func=cmd_eval_depth)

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
    emissions.add_argument("--jobs", type=_positive_int, default=2,
                           help="missions flown at once, one process each (default 2)")
    emissions.add_argument("--out", metavar="DIR",
                           help="write missions.jsonl, a log per mission, a PNG per failure")
    emissions.add_argument("--json", action="store_true", help="last line: one JSON object")
    emissions.set_defaults(func=cmd_eval_missions)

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
                       choices=["link", "perception", "planner", "render", "all"],
                       help="which benchmark (default all)")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--seconds", type=_seconds, default=10.0,
                       help="length of the streaming test (default 10 s)")
    bench.add_argument("--connects", type=_positive_int, default=5,
                       help="connections to time (default 5)")
    bench.add_argument("--threads", type=_positive_int, default=1,
                       help="perception: CPU threads for inference (default 1, as in flight)")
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
