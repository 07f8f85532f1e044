import itertools
import os
import tempfile

import pytest

from groundstation.sim import SimCrazyflie, clock, register
from groundstation.sim.link import unregister

# cflib caches TOCs on disk: keep the tests' cache out of the user's home.
os.environ.setdefault("XDG_CACHE_HOME", tempfile.mkdtemp(prefix="gs-test-cache-"))

_names = itertools.count()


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
