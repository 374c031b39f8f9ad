"""pymavlink peer of crates/skein-link/tests/mav_pymavlink.rs and
crates/skein-transport/tests/mav_px4_peer.rs (run with MAVLINK20=1).

usage: mav_peer.py plain PORT
       mav_peer.py signed PORT KEY_HEX
       mav_peer.py px4 PORT DISARM_LAND_S [KEY_HEX CLOCK]
                                              (a PX4 vehicle, signing with KEY if given, its
                                              clock CLOCK = now | ahead (an hour fast) | boot
                                              (no real-time clock: from 2015-01-01); see px4())
       mav_peer.py telemetry PORT             (battery, texts and a SiK radio; see telemetry() below)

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


class Px4:
    """A PX4 multicopter after the rules the station relies on (docs/mavlink.md):

    - DO_SET_MODE OFFBOARD only under a setpoint stream (gaps < 0.5 s) at least 1 s old (as
      read by its 25 ms loop), else TEMPORARILY_REJECTED; arming always accepted;
    - a disarm (400, param1 = 0) only when landed, unless forced with param2 = 21196
      (Commander::disarm), else TEMPORARILY_REJECTED; every command gets its COMMAND_ACK;
    - climbs towards the setpoint's height at 1 m/s when armed in offboard; the land detector
      says IN_AIR above 0.15 m and ON_GROUND after 0.5 s below 0.05 m with a setpoint at the
      ground; with DISARM_LAND_S > 0 it disarms by itself that long after landing from a flight
      (COM_DISARM_LAND);
    - sends HEARTBEAT and EXTENDED_SYS_STATE every 0.25 s (PX4: 1 Hz; faster keeps the test
      short), SYS_STATUS (15.2 V, 64 %) every 0.5 s, LOCAL_POSITION_NED and ATTITUDE (which the
      station does not read) every 50 ms.
    """

    def __init__(self, conn, disarm_land_s):
        self.conn, self.mav, self.c = conn, conn.mav, mavutil.mavlink
        self.disarm_land_s = disarm_land_s
        self.armed = self.offboard = self.flown = False
        self.landed = True
        self.z = self.sp_z = 0.0
        self.stream_start = self.last_sp = self.low_since = self.landed_at = None
        self.events, self.commands, self.sent, self.streams = [], [], {}, []
        self.bad = 0

    def event(self, kind):
        if not self.events or self.events[-1] != kind:
            self.events.append(kind)

    def send(self, name, *args):
        getattr(self.mav, name.lower() + "_send")(*args)
        self.sent[name] = self.sent.get(name, 0) + 1

    def on_command(self, m, now):
        c = self.c
        cmd, p1, p2 = m.command, m.param1, m.param2
        if cmd == c.MAV_CMD_DO_SET_MODE:
            # 1 s, less the read loop's 25 ms granularity on both ends of the stream.
            warm = self.stream_start is not None and now - self.stream_start >= 0.95 and now - self.last_sp < 0.5
            ok = warm and int(p1) & 1 and int(p2) == 6
            self.offboard = self.offboard or bool(ok)
            result = c.MAV_RESULT_ACCEPTED if ok else c.MAV_RESULT_TEMPORARILY_REJECTED
        elif cmd == c.MAV_CMD_COMPONENT_ARM_DISARM and round(p1) == 1:
            self.armed, result = True, c.MAV_RESULT_ACCEPTED
        elif cmd == c.MAV_CMD_COMPONENT_ARM_DISARM and round(p1) == 0:
            if self.landed or round(p2) == 21196:
                self.armed, result = False, c.MAV_RESULT_ACCEPTED
            else:
                result = c.MAV_RESULT_TEMPORARILY_REJECTED
        else:
            result = c.MAV_RESULT_UNSUPPORTED
        self.commands.append({"command": cmd, "param1": p1, "param2": p2, "confirmation": m.confirmation,
                              "t": now, "result": result})
        self.send("COMMAND_ACK", cmd, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())

    def receive(self, now):
        while True:
            m = self.conn.recv_match(blocking=False)
            if m is None:
                return
            t = m.get_type()
            if t == "BAD_DATA":
                self.bad += 1
                continue
            if t == "COMMAND_LONG":
                self.event("COMMAND_LONG")
                self.on_command(m, now)
            elif t == "SET_POSITION_TARGET_LOCAL_NED":
                self.event(t)
                if self.last_sp is None or now - self.last_sp >= 0.5:
                    self.stream_start = now
                    self.streams.append(now)
                self.last_sp, self.sp_z = now, -m.z
            elif t == "ODOMETRY":
                self.event(t)

    def physics(self, now, dt):
        if self.armed and self.offboard and self.last_sp is not None and now - self.last_sp < 0.5:
            step = max(-dt, min(dt, self.sp_z - self.z))
            self.z = max(0.0, self.z + step)
        if self.z > 0.15:
            self.landed, self.flown, self.low_since = False, True, None
        elif not self.landed and self.z < 0.05 and self.sp_z <= 0.05:
            self.low_since = now if self.low_since is None else self.low_since
            if now - self.low_since >= 0.5:
                self.landed, self.landed_at = True, now
        if self.armed and self.flown and self.landed and 0 < self.disarm_land_s <= now - self.landed_at:
            self.armed = False

    def telemetry(self, tick):
        c = self.c
        if tick % 5 == 0:
            base = c.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (c.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            mode = (6 if self.offboard else 3) << 16
            state = c.MAV_STATE_ACTIVE if self.armed else c.MAV_STATE_STANDBY
            self.send("HEARTBEAT", c.MAV_TYPE_QUADROTOR, c.MAV_AUTOPILOT_PX4, base, mode, state)
            landed = c.MAV_LANDED_STATE_ON_GROUND if self.landed else c.MAV_LANDED_STATE_IN_AIR
            self.send("EXTENDED_SYS_STATE", c.MAV_VTOL_STATE_UNDEFINED, landed)
        if tick % 10 == 0:
            self.send("SYS_STATUS", 0, 0, 0, 0, 15200, -1, 64, 0, 0, 0, 0, 0, 0)
        if tick % 2 == 0:
            ms = tick * 25
            self.send("LOCAL_POSITION_NED", ms, 0.0, 0.0, -self.z, 0.0, 0.0, 0.0)
            self.send("ATTITUDE", ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


SIGNING_EPOCH = 1420070400  # 2015-01-01, Unix s


def px4(port, disarm_land_s, key_hex=None, clock="now"):
    """Fly as a PX4 vehicle until 1 s after it disarmed from armed, or 25 s; print JSON.

    With KEY_HEX pymavlink signs every frame and checks ours (its own signing code:
    `setup_signing`, timestamps from `initial_timestamp`, 10 us units since 2015, raised past
    every signed frame it accepts)."""
    conn = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % port, dialect="common", source_system=1, source_component=1
    )
    if key_hex:
        start = {"now": time.time(), "ahead": time.time() + 3600.0, "boot": SIGNING_EPOCH + 1.0}[clock]
        initial = int((start - SIGNING_EPOCH) * 100000)
        conn.setup_signing(bytes.fromhex(key_hex), sign_outgoing=True, initial_timestamp=initial)
    v = Px4(conn, disarm_land_s)
    start = time.monotonic()
    tick, armed_ever, disarmed_at = 0, False, None
    while True:
        now = time.monotonic() - start
        v.receive(now)
        v.physics(now, 0.025)
        v.telemetry(tick)
        armed_ever |= v.armed
        if armed_ever and not v.armed and disarmed_at is None:
            disarmed_at = now
        if (disarmed_at is not None and now - disarmed_at >= 1.0) or now >= 25.0:
            break
        tick += 1
        time.sleep(max(0.0, start + tick * 0.025 - time.monotonic()))
    s = conn.mav.signing
    signing = {"goodsig": s.goodsig_count, "badsig": s.badsig_count, "unsigned": s.unsigned_count,
               "reject": s.reject_count}
    print(json.dumps({"events": v.events, "commands": v.commands, "sent": v.sent, "bad_data": v.bad,
                      "stream_starts": v.streams, "signing": signing,
                      "final": {"armed": v.armed, "landed": v.landed, "offboard": v.offboard, "z": v.z}}))


LONG_TEXT = "Preflight Fail: " + "".join("sensor %02d not ready; " % i for i in range(5))


def telemetry(port):
    """The peer of crates/skein-transport/tests/mav_telemetry_peer.rs: a PX4 vehicle (system 1,
    component 1) and, on the same socket, a SiK radio (system '3', component 'D', MAVLink 1 as old
    SiK firmware sends it) send, 20 ms apart:

    HEARTBEAT; SYS_STATUS 15.2 V 64 %; BATTERY_STATUS id 1 (4 x 4.1 V, 80 %); BATTERY_STATUS id 0
    (4.00/4.01/4.02/4.03 V, 70 %, 12.34 A); BATTERY_STATUS id 1 again; SYS_STATUS again;
    BATTERY_STATUS id 0 with every voltage invalid and remaining -1; STATUSTEXT "Armed by external
    command\t" (INFO, id 0); LONG_TEXT in 50-byte chunks (WARNING, id 42); "Failsafe enabled: no
    offboard\t" three times (CRITICAL, ids 43-45, as PX4 numbers every text); the radio's
    RADIO_STATUS (rssi 180, remrssi 150, noise 40, remnoise 35, rxerrors 3, fixed 1); then the
    vehicle skips 5 sequence numbers (5 frames lost) before a HEARTBEAT; the radio's RADIO_STATUS
    (rssi unknown 255, remrssi 100); and a RADIO_STATUS from the vehicle itself (rssi 200), as PX4
    forwards its radio's. Prints JSON: frames the vehicle and the radio sent, and the chunks.
    """
    conn = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % port, dialect="common", source_system=1, source_component=1
    )
    c, mav = mavutil.mavlink, conn.mav
    radio = c.MAVLink(conn, srcSystem=ord("3"), srcComponent=ord("D"))
    sent = {"vehicle": 0, "radio": 0}
    chunks = []

    def send(name, *args, via=None, **kw):
        getattr(via or mav, name.lower() + "_send")(*args, **kw)
        sent["radio" if via is radio else "vehicle"] += 1
        time.sleep(0.02)

    def battery(bid, cells_mv, remaining, current_ca=-1):
        voltages = list(cells_mv) + [65535] * (10 - len(cells_mv))
        send("BATTERY_STATUS", bid, c.MAV_BATTERY_FUNCTION_ALL, c.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
             current_ca, -1, -1, remaining, 0, 0, [0, 0, 0, 0])

    def text(severity, words, tid):
        raw = words.encode()
        pieces = [raw[i:i + 50] for i in range(0, len(raw), 50)] or [b""]
        for seq, piece in enumerate(pieces):
            chunks.append({"id": tid, "seq": seq, "len": len(piece)})
            send("STATUSTEXT", severity, piece, tid, seq)

    base = c.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    send("HEARTBEAT", c.MAV_TYPE_QUADROTOR, c.MAV_AUTOPILOT_PX4, base, 3 << 16, c.MAV_STATE_STANDBY)
    send("SYS_STATUS", 0, 0, 0, 0, 15200, -1, 64, 0, 0, 0, 0, 0, 0)
    battery(1, [4100] * 4, 80)
    battery(0, [4000, 4010, 4020, 4030], 70, 1234)
    battery(1, [4100] * 4, 80)
    send("SYS_STATUS", 0, 0, 0, 0, 15200, -1, 64, 0, 0, 0, 0, 0, 0)
    battery(0, [], -1)
    text(c.MAV_SEVERITY_INFO, "Armed by external command\t", 0)
    text(c.MAV_SEVERITY_WARNING, LONG_TEXT, 42)
    for tid in (43, 44, 45):
        text(c.MAV_SEVERITY_CRITICAL, "Failsafe enabled: no offboard\t", tid)
    send("RADIO_STATUS", 180, 150, 90, 40, 35, 3, 1, via=radio, force_mavlink1=True)
    mav.seq = (mav.seq + 5) % 256
    send("HEARTBEAT", c.MAV_TYPE_QUADROTOR, c.MAV_AUTOPILOT_PX4, base, 3 << 16, c.MAV_STATE_STANDBY)
    send("RADIO_STATUS", 255, 100, 90, 40, 35, 4, 1, via=radio, force_mavlink1=True)
    send("RADIO_STATUS", 200, 190, 80, 30, 30, 0, 0)
    print(json.dumps({"sent": sent, "chunks": chunks, "long_text": LONG_TEXT}))


if __name__ == "__main__":
    if sys.argv[1] == "px4":
        px4(int(sys.argv[2]), float(sys.argv[3]), *sys.argv[4:6])
    elif sys.argv[1] == "telemetry":
        telemetry(int(sys.argv[2]))
    else:
        main()
