"""pymavlink peer of crates/skein-link/tests/mav_pymavlink.rs (run with MAVLINK20=1).

usage: mav_peer.py plain PORT
       mav_peer.py signed PORT KEY_HEX

Connects with `udpout:127.0.0.1:PORT` (dialect common) as system 1, component 1, and:
1. sends, as a PX4 vehicle: HEARTBEAT, LOCAL_POSITION_NED, COMMAND_ACK, SYS_STATUS (signed with
   KEY on link 5 in `signed` mode);
2. receives until it has decoded our HEARTBEAT, SET_POSITION_TARGET_LOCAL_NED, ODOMETRY and
   COMMAND_LONG (pymavlink checks CRC and CRC_EXTRA, and in `signed` mode the signature:
   unsigned or badly signed frames come out as BAD_DATA), or 5 s pass;
3. prints one JSON object: the decoded fields per message type, the BAD_DATA count and the
   signing counters. NaN floats are written as the string "NaN".
"""

import json
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

WANT = {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "ODOMETRY", "COMMAND_LONG"}


def clean(v):
    if isinstance(v, float) and math.isnan(v):
        return "NaN"
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items()}
    return v


def main():
    mode, port = sys.argv[1], int(sys.argv[2])
    conn = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % port, dialect="common", source_system=1, source_component=1
    )
    mav = conn.mav
    if mode == "signed":
        conn.setup_signing(bytes.fromhex(sys.argv[3]), sign_outgoing=True, link_id=5)

    c = mavutil.mavlink
    base_mode = c.MAV_MODE_FLAG_SAFETY_ARMED | c.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    mav.heartbeat_send(c.MAV_TYPE_QUADROTOR, c.MAV_AUTOPILOT_PX4, base_mode, 6 << 16, c.MAV_STATE_ACTIVE)
    mav.local_position_ned_send(1234, 1.0, 2.0, -3.0, 0.5, -0.25, 0.125)
    mav.command_ack_send(c.MAV_CMD_DO_SET_MODE, c.MAV_RESULT_ACCEPTED, target_system=255, target_component=190)
    mav.sys_status_send(0, 0, 0, 0, 12345, -1, 77, 0, 0, 0, 0, 0, 0)

    got, bad = {}, 0
    deadline = time.time() + 5.0
    while time.time() < deadline and not WANT <= set(got):
        m = conn.recv_match(blocking=True, timeout=0.5)
        if m is None:
            continue
        t = m.get_type()
        if t == "BAD_DATA":
            bad += 1
            continue
        d = m.to_dict()
        d["_src"] = [m.get_srcSystem(), m.get_srcComponent()]
        d["_signed"] = bool(getattr(m, "_signed", False))
        d["_link_id"] = getattr(m, "_link_id", None)
        got[t] = d
    s = mav.signing
    print(
        json.dumps(
            clean(
                {
                    "got": got,
                    "bad_data": bad,
                    "goodsig": s.goodsig_count,
                    "badsig": s.badsig_count,
                }
            )
        )
    )


if __name__ == "__main__":
    main()
