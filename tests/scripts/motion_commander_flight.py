"""cflib's MotionCommander example, shortened: take off, move, land."""
import time

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.positioning.motion_commander import MotionCommander
from cflib.utils import uri_helper

uri = uri_helper.uri_from_env(default="radio://0/80/2M/E7E7E7E7E7")
cflib.crtp.init_drivers()
with SyncCrazyflie(uri, cf=Crazyflie(rw_cache="./cache")) as scf:
    samples = []
    conf = LogConfig(name="pos", period_in_ms=50)
    for v in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"):
        conf.add_variable(v, "float")
    conf.data_received_cb.add_callback(lambda ts, data, _: samples.append(data))
    scf.cf.log.add_config(conf)
    conf.start()
    with MotionCommander(scf, default_height=0.5) as mc:
        mc.forward(0.5)
        mc.left(0.3)
    time.sleep(0.5)
    conf.stop()
    top = max(s["stateEstimate.z"] for s in samples)
    end = samples[-1]
    print("TOP %.3f" % top)
    print("END %.3f %.3f %.3f" % (end["stateEstimate.x"], end["stateEstimate.y"],
                                  end["stateEstimate.z"]))
