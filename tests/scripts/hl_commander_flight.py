"""A plain cflib script, as written for a real Crazyflie: nothing from groundstation."""
import time

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.crazyflie.syncLogger import SyncLogger
from cflib.utils import uri_helper
from cflib.utils.reset_estimator import reset_estimator

uri = uri_helper.uri_from_env(default="radio://0/80/2M/E7E7E7E7E7")
cflib.crtp.init_drivers()
with SyncCrazyflie(uri, cf=Crazyflie(rw_cache="./cache")) as scf:
    cf = scf.cf
    scf.wait_for_params()
    print("estimator", cf.param.get_value("stabilizer.estimator"))
    cf.param.set_value("ring.effect", 7)
    reset_estimator(cf)
    cf.supervisor.send_arming_request(True)
    hlc = cf.high_level_commander
    hlc.takeoff(1.0, 2.0)
    time.sleep(2.5)
    hlc.go_to(0.8, 0.4, 1.0, 0.0, 2.0)
    time.sleep(2.5)
    conf = LogConfig(name="pos", period_in_ms=100)
    for v in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"):
        conf.add_variable(v, "float")
    with SyncLogger(scf, conf) as logger:
        for _, data, _ in logger:
            print("AT %.3f %.3f %.3f" % (data["stateEstimate.x"], data["stateEstimate.y"],
                                         data["stateEstimate.z"]))
            break
    hlc.land(0.0, 2.0)
    time.sleep(2.5)
    hlc.stop()
    print("STATE", ",".join(cf.supervisor.read_state_list()))
