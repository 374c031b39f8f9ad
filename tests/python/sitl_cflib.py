"""cflib's own Crazyflie flies the lifecycle of a skein SITL Crazyflie: the peer side of
tests/lifecycle.rs.

cflib.crtp's UDP driver and cflib.crazyflie.Crazyflie, connected with SyncCrazyflie (its full
connection setup: link source, protocol version, log/memory/parameter tables), arm with the
deprecated platform.send_arming_request (which goes to the supervisor), then the
HighLevelCommander takes off, goes to a relative point, lands and stops. The supervisor's
bitfield is read with cflib's own Supervisor at each stage. Usage: sitl_cflib.py PORT.
Prints JSON; exits non-zero if a bitfield is not what the firmware reports there.
"""

import json
import sys
import time
import warnings

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

CAN_BE_ARMED, IS_ARMED, CAN_FLY, IS_FLYING, IS_LOCKED, IS_CRASHED = 0x01, 0x02, 0x08, 0x10, 0x40, 0x80
HL_ACTIVE = 0x100


def main():
    port = int(sys.argv[1])
    cflib.crtp.init_drivers()
    out = {}
    with SyncCrazyflie(f"udp://127.0.0.1:{port}", cf=Crazyflie(rw_cache=None)) as scf:
        cf = scf.cf
        out["protocol"] = cf.platform.get_protocol_version()
        out["before_arm"] = cf.supervisor.read_bitfield()
        hlc = cf.high_level_commander
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cf.platform.send_arming_request(True)
        time.sleep(0.3)
        out["armed"] = cf.supervisor.read_bitfield()
        hlc.takeoff(1.0, 2.0)
        time.sleep(3.0)
        out["hovering"] = cf.supervisor.read_bitfield()
        hlc.go_to(0.5, 0.0, 0.0, 0.0, 1.5, relative=True)
        time.sleep(2.0)
        hlc.land(0.0, 2.0)
        time.sleep(2.5)
        out["landed"] = cf.supervisor.read_bitfield()
        hlc.stop()
        time.sleep(0.2)
    print(json.dumps(out))
    checks = [
        out["protocol"] == 12,
        out["before_arm"] & (CAN_BE_ARMED | IS_ARMED) == CAN_BE_ARMED,
        out["armed"] & (IS_ARMED | CAN_FLY) == IS_ARMED | CAN_FLY,
        out["hovering"] & (IS_FLYING | HL_ACTIVE) == IS_FLYING | HL_ACTIVE,
        out["landed"] & (IS_LOCKED | IS_CRASHED | HL_ACTIVE) == 0,
    ]
    sys.exit(0 if all(checks) else 1)


if __name__ == "__main__":
    main()
