import contextlib
import itertools
import os
import tempfile
from pathlib import Path

import pytest

from groundstation.sim import SimCrazyflie, clock, register
from groundstation.sim.link import unregister

# cflib caches TOCs on disk: keep the tests' cache out of the user's home.
os.environ.setdefault("XDG_CACHE_HOME", tempfile.mkdtemp(prefix="gs-test-cache-"))

_names = itertools.count()
ROOT = Path(__file__).resolve().parent.parent


class DryRunStopped(Exception):
    """Raised by :func:`dry_run_keywords`'s stand-in dry runs, once they have been called."""


# The `fly --dry-run` and `follow --dry-run` command lines (oracle perception: no network loads).
DRY_RUN_COMMANDS = (["fly", "--to", "room235", "--dry-run", "--perception", "oracle"],
                    ["follow", "--dry-run", "--perception", "oracle", "--detector", "oracle"])


@pytest.fixture
def dry_run_keywords(monkeypatch):
    """dry_run_keywords(argv) -> the keywords ``groundstation argv`` called ``dry_run`` or
    ``dry_run_follow`` with (neither flies): what a command line hands the simulator."""
    import groundstation.sim.dryrun as dryrun
    from groundstation import cli
    seen = {}

    def stand_in(*a, **kw):
        seen.update(kw)
        raise DryRunStopped
    monkeypatch.setattr(dryrun, "dry_run", stand_in)
    monkeypatch.setattr(dryrun, "dry_run_follow", stand_in)

    def run(argv):
        seen.clear()
        with pytest.raises(DryRunStopped):
            cli.main(argv)
        return dict(seen)
    return run


@pytest.fixture
def lockstep():
    """lockstep(flight, **sim_options) -> (result, sim): run ``await flight(uri, sim)`` on
    simulated time against a fresh simulated Crazyflie."""
    made = []

    def run(flight, **options):
        options.setdefault("seed", 1)
        sim = SimCrazyflie(name=f"test-{next(_names)}", **options)
        uri = register(sim)
        made.append(uri)
        return clock.run(lambda: flight(uri, sim), sims=[sim]), sim

    yield run
    for uri in made:
        unregister(uri)


def free_port() -> int:
    """A UDP port nobody is using now, for a served simulator."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def served_lab(*options: str):
    """`groundstation sim serve` of the lab with its camera, in a process of its own:
    yields (its udp:// URI, its camera's URL, the banner's camera line)."""
    import re
    import subprocess
    import sys
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "groundstation", "sim", "serve", "--map",
                             "maps/lab.yaml", "--port", str(port), "--video-port", "0",
                             *options], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        banner = [proc.stdout.readline() for _ in range(2)]
        assert f"udp://127.0.0.1:{port}" in banner[1], banner
        url = re.search(r"camera: (http://\S+/fpv\.mjpg)", banner[1]).group(1)
        yield f"udp://127.0.0.1:{port}", url, banner[1]
    finally:
        proc.terminate()
        proc.wait(timeout=10)
