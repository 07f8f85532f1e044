"""`fly/follow --view PORT`: the flight in a browser, the camera with what the ground station
knows drawn on it (``liveview.py``); and it changes nothing in the flight."""
import threading
import urllib.request

import cv2
import numpy as np

from groundstation import cli
from groundstation.liveview import Both, LiveView, parse_address
from groundstation.maps import parse_map
from groundstation.overlay import DANGER, DECISION, SAFE, STRIP_PX
from groundstation.planner import plan
from groundstation.sim.dryrun import dry_run

from test_fly import STRAIGHT_WITH_BOX


def read_pictures(url: str, out: list, ready: threading.Event) -> None:
    """Every JPEG of an MJPEG stream until it ends, decoded."""
    with urllib.request.urlopen(url, timeout=30) as stream:
        ready.set()
        while True:
            line = stream.readline()
            if not line:
                return
            if line.lower().startswith(b"content-length:"):
                size = int(line.split(b":")[1])
                stream.readline()
                out.append(cv2.imdecode(np.frombuffer(stream.read(size), np.uint8),
                                        cv2.IMREAD_COLOR))


def test_a_viewed_dry_run_flies_as_unviewed_and_shows_its_readings():
    m = parse_map(STRAIGHT_WITH_BOX, "box-in-the-way")
    plain = dry_run(m, plan(m, "end"), seed=4, fps=10.0, progress=lambda _: None)
    pictures, ready = [], threading.Event()
    with LiveView(port=0) as view:
        reader = threading.Thread(target=read_pictures, args=(view.url, pictures, ready))
        reader.start()
        assert ready.wait(10)
        lines = []
        viewed = dry_run(m, plan(m, "end"), seed=4, fps=10.0, recorder=Both(view),
                         progress=view.tee(lines.append))
    reader.join(10)
    assert not reader.is_alive()  # closing the view ends the viewers' streams
    # The view sets no timers and waits on nothing: the same flight to the bit.
    assert viewed.error is None and viewed.trajectory == plain.trajectory
    assert view.drawn >= 5 and len(pictures) >= 3  # at most VIEW_FPS a second of wall time
    for img in pictures:
        assert img.shape == (160 * 2 + STRIP_PX, 256 * 2, 3)
    # The oracle's windows are drawn as bars over their columns in a zone colour, and the
    # messages in the strip below.
    zones = np.array([DANGER, DECISION, SAFE])

    def bars_in_zone_colours(img):
        bars = [img[4 + 22 * k + 9, int(512 * (k + 2) / 4) - 8].astype(int) for k in range(3)]
        return all(np.abs(zones - b).max(axis=1).min() < 40 for b in bars)

    assert sum(map(bars_in_zone_colours, pictures)) >= 0.8 * len(pictures)
    assert all(img[320:].max() > 150 for img in pictures)  # text in the strip


def test_view_addresses_are_a_port_or_host_and_port(capsys):
    assert parse_address("8090") == ("127.0.0.1", 8090)
    assert parse_address("0.0.0.0:8091") == ("0.0.0.0", 8091)
    assert not Both(None, None) and Both(None, object())
    for bad in ("abc", "70000", "host:"):
        assert cli.main(["fly", "--to", "room235", "--dry-run", "--view", bad]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and all("give a port (e.g. 8090) or HOST:PORT" in e for e in err)
    with LiveView(port=0) as taken:
        port = int(taken.url.split(":")[2].split("/")[0])
        assert cli.main(["fly", "--to", "room235", "--dry-run", "--view", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--view 127.0.0.1:{port}: cannot serve there" in err
