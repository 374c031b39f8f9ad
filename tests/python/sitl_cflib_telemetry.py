"""cflib's own Crazyflie reads a skein SITL Crazyflie's log and parameters over udp://: the
peer side of sitl/tests/cflib_telemetry.rs.

SyncCrazyflie connects (link source, protocol version, log TOC, memories, parameter TOC with
extended types, every parameter value), a LogConfig of pm.vbat, pm.state, supervisor.info
and stateEstimate.z at 100 ms runs through SyncLogger, and stabilizer.estimator is set with
Param.set_value and read back. Usage: sitl_cflib_telemetry.py PORT SAMPLES. Prints JSON.
"""

import json
import sys
import threading
import time

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.crazyflie.syncLogger import SyncLogger


def main():
    port, samples = int(sys.argv[1]), int(sys.argv[2])
    cflib.crtp.init_drivers()
    out = {}
    with SyncCrazyflie(f"udp://127.0.0.1:{port}", cf=Crazyflie(rw_cache=None)) as scf:
        cf = scf.cf
        scf.wait_for_params()
        out["log_toc"] = sorted(f"{g}.{n}" for g, names in cf.log.toc.toc.items() for n in names)
        out["param_toc"] = sorted(f"{g}.{n}" for g, names in cf.param.toc.toc.items() for n in names)
        out["persistent"] = cf.param.toc.get_element_by_complete_name("pm.lowVoltage").is_persistent()
        out["estimator_before"] = cf.param.get_value("stabilizer.estimator")
        updated = threading.Event()
        cf.param.add_update_callback(group="stabilizer", name="estimator", cb=lambda name, value: updated.set())
        cf.param.set_value("stabilizer.estimator", 2)
        out["estimator_updated"] = updated.wait(timeout=5.0)
        out["estimator_after"] = cf.param.get_value("stabilizer.estimator")

        config = LogConfig(name="power", period_in_ms=100)
        for name in ["pm.vbat", "pm.state", "supervisor.info", "stateEstimate.z"]:
            config.add_variable(name)
        got = []
        with SyncLogger(scf, config) as logger:
            for timestamp, data, _ in logger:
                got.append({"timestamp": timestamp, "values": data})
                if len(got) >= samples:
                    break
        out["samples"] = got
        time.sleep(0.1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
