"""pymavlink flies a skein SITL PX4 vehicle spawned on the floor: the peer side of
sitl/tests/python_peers.rs.

A ground station on udpin:127.0.0.1:PORT (MAVLink 2, common dialect) streams position targets,
switches to offboard, arms, and climbs to 1 m; then, by SCENARIO:
- "land": a normal disarm in the air (refused), MAV_CMD_NAV_LAND, and waits for
  EXTENDED_SYS_STATE ON_GROUND and the auto-disarm (HEARTBEAT without the armed flag);
- "kill": a forced disarm in the air (param2 21196; accepted, motors off).
It sends a GCS HEARTBEAT at 1 Hz (PX4 sends STATUSTEXT only to a connected GCS) and records
every STATUSTEXT (severity, text as pymavlink decodes it, id, chunk_seq) and BATTERY_STATUS (cell
voltages, extension cells, remaining, current, id).
Usage: sitl_mav.py PORT SCENARIO. Prints JSON of what it saw.
"""

import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
POSITION_ONLY = 0x0DF8  # ignore velocity, acceleration, yaw, yaw rate


class Gcs:
    def __init__(self, port):
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common",
                                            source_system=255, source_component=190)
        self.armed, self.landed_state, self.acks, self.landed_states = None, None, {}, []
        self.texts, self.batteries = [], []
        self.t0 = time.monotonic()
        self.next_hb = 0.0

    def pump(self, seconds, setpoint_z_ned=None):
        """Read for `seconds`, streaming a position target at 20 Hz if asked."""
        end = time.monotonic() + seconds
        next_sp = 0.0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= self.next_hb:
                self.next_hb = now + 1.0
                self.m.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
            if setpoint_z_ned is not None and now >= next_sp:
                next_sp = now + 0.05
                self.m.mav.set_position_target_local_ned_send(
                    int((now - self.t0) * 1000), 1, 1, mav.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
                    0.0, 0.0, setpoint_z_ned, 0, 0, 0, 0, 0, 0, 0, 0)
            msg = self.m.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                self.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "EXTENDED_SYS_STATE":
                self.landed_state = msg.landed_state
                if not self.landed_states or self.landed_states[-1] != msg.landed_state:
                    self.landed_states.append(msg.landed_state)
            elif kind == "COMMAND_ACK":
                self.acks.setdefault(msg.command, []).append(msg.result)
            elif kind == "STATUSTEXT":
                self.texts.append({"severity": msg.severity, "text": msg.text, "id": msg.id,
                                   "chunk_seq": msg.chunk_seq})
            elif kind == "BATTERY_STATUS":
                self.batteries.append({"voltages": list(msg.voltages), "voltages_ext": list(msg.voltages_ext),
                                       "remaining": msg.battery_remaining, "current": msg.current_battery,
                                       "id": msg.id})

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)


def main():
    port, scenario = int(sys.argv[1]), sys.argv[2]
    gcs = Gcs(port)
    hb = gcs.m.wait_heartbeat(timeout=10)
    gcs.armed = bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    gcs.pump(0.5)
    out = {"armed_at_start": gcs.armed, "landed_state_at_start": gcs.landed_state}
    gcs.pump(1.3, setpoint_z_ned=-1.0)
    gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 6)
    gcs.pump(0.3, setpoint_z_ned=-1.0)
    gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    gcs.pump(3.0, setpoint_z_ned=-1.0)
    out["armed_in_air"], out["landed_state_in_air"] = gcs.armed, gcs.landed_state
    if scenario == "land":
        gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        gcs.pump(0.3, setpoint_z_ned=-1.0)
        gcs.command(mav.MAV_CMD_NAV_LAND)
        gcs.pump(6.0)
    else:
        gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
        gcs.pump(1.5)
    out["armed_at_end"], out["landed_state_at_end"] = gcs.armed, gcs.landed_state
    out["landed_states"] = gcs.landed_states
    out["acks"] = {str(k): v for k, v in gcs.acks.items()}
    out["texts"], out["batteries"] = gcs.texts, gcs.batteries
    print(json.dumps(out))


if __name__ == "__main__":
    main()
