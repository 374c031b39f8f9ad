"""CRTP packets as cflib itself builds them: the peer side of crates/skein-link/tests/crtp_cflib.rs.

Drives cflib's own Commander, HighLevelCommander, Localization and Supervisor on a fake
Crazyflie that captures every packet instead of sending it, once as current firmware (CRTP
protocol 12) and once as firmware before the supervisor port (protocol 11). Prints JSON:

    {"cflib": version,
     "packets": {case: hex of header byte + payload},
     "quats": {name: {"xyzw_bits": [u64 bits of x, y, z, w], "compressed": cflib's code}}}

Floats cross over as their IEEE-754 bit patterns so that nothing is lost in JSON.
"""

import json
import math
import struct
import warnings
from importlib.metadata import version

from cflib.crazyflie.commander import Commander
from cflib.crazyflie.high_level_commander import HighLevelCommander
from cflib.crazyflie.localization import Localization
from cflib.crazyflie.supervisor import Supervisor
from cflib.utils.encoding import compress_quaternion


class FakePlatform:
    """Reports a fixed CRTP protocol version, as the drone's platform service would."""

    def __init__(self, version):
        self._version = version

    def get_protocol_version(self):
        return self._version


class FakeCrazyflie:
    """Just enough of cflib.crazyflie.Crazyflie for the senders: captures packets."""

    def __init__(self, version):
        self.platform = FakePlatform(version)
        self.sent = []
        self.supervisor = Supervisor(self)

    def add_port_callback(self, port, callback):
        pass

    def send_packet(self, pk):
        self.sent.append(bytes([pk.get_header()]) + bytes(pk.data))


def capture(version, send):
    """The one packet `send(cf)` makes cflib send to a drone of protocol `version`."""
    cf = FakeCrazyflie(version)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # deprecation and legacy-firmware warnings
        send(cf)
    assert len(cf.sent) == 1, cf.sent
    return cf.sent[0].hex()


def quat_from_euler(roll, pitch, yaw):
    """[x, y, z, w] of the rotation yaw about z, then pitch about y, then roll about x."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]


QUATS = {
    "identity": [0.0, 0.0, 0.0, 1.0],
    "negated_identity": [0.0, 0.0, 0.0, -1.0],
    "yaw_90": quat_from_euler(0.0, 0.0, math.pi / 2),
    "yaw_minus_135": quat_from_euler(0.0, 0.0, -3 * math.pi / 4),
    "roll_180": quat_from_euler(math.pi, 0.0, 0.0),
    "tilted": quat_from_euler(0.1, -0.2, 0.7),
    "tumbling": quat_from_euler(2.5, 1.1, -2.9),
    "halves": [0.5, 0.5, 0.5, 0.5],
    "negated_tilted": [-c for c in quat_from_euler(0.1, -0.2, 0.7)],
    "tiny_negative": [-1e-9, 2e-9, 0.6, -0.8],
}

POS = [1.5, -2.25, 0.75]


def packets():
    v12, v11 = 12, 11
    hlc = HighLevelCommander
    p = {}
    p["stop"] = capture(v12, lambda cf: Commander(cf).send_stop_setpoint())
    p["position"] = capture(v12, lambda cf: Commander(cf).send_position_setpoint(1.5, -2.25, 0.75, 45.0))
    p["velocity_world"] = capture(
        v12, lambda cf: Commander(cf).send_velocity_world_setpoint(0.5, -0.25, 0.125, 30.0)
    )
    # Whole millimetres: cflib truncates (int()), we round, and here the two agree.
    p["full_state"] = capture(
        v12,
        lambda cf: Commander(cf).send_full_state_setpoint(
            POS, [0.25, -0.5, 0.125], [0.0, 0.5, -9.75], QUATS["tilted"], 0.25, -0.5, 1.0
        ),
    )
    # Fractions of a millimetre: cflib truncates towards zero, we round to nearest.
    p["full_state_sub_mm"] = capture(
        v12,
        lambda cf: Commander(cf).send_full_state_setpoint(
            [0.0016, -0.0016, 1.2346], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], QUATS["identity"], 0.0, 0.0, 0.0
        ),
    )
    p["notify_setpoint_stop"] = capture(v12, lambda cf: Commander(cf).send_notify_setpoint_stop(250))
    p["notify_setpoint_stop_default"] = capture(v12, lambda cf: Commander(cf).send_notify_setpoint_stop())
    p["takeoff"] = capture(v12, lambda cf: hlc(cf).takeoff(1.0, 2.5, group_mask=0b101, yaw=0.5))
    p["takeoff_current_yaw"] = capture(v12, lambda cf: hlc(cf).takeoff(0.75, 2.0, yaw=None))
    p["land"] = capture(v12, lambda cf: hlc(cf).land(0.0, 3.0, group_mask=2, yaw=-1.25))
    p["go_to_relative"] = capture(
        v12, lambda cf: hlc(cf).go_to(1.0, -0.5, 1.25, 1.5, 4.0, relative=True, linear=False, group_mask=4)
    )
    p["go_to_linear"] = capture(v12, lambda cf: hlc(cf).go_to(-1.0, 0.5, 0.25, -3.0, 2.0, linear=True))
    p["high_level_stop"] = capture(v12, lambda cf: hlc(cf).stop(group_mask=3))
    p["high_level_stop_all"] = capture(v12, lambda cf: hlc(cf).stop())
    p["extpos"] = capture(v12, lambda cf: Localization(cf).send_extpos(POS))
    p["extpose"] = capture(v12, lambda cf: Localization(cf).send_extpose(POS, QUATS["tilted"]))
    p["arm"] = capture(v12, lambda cf: cf.supervisor.send_arming_request(True))
    p["disarm"] = capture(v12, lambda cf: cf.supervisor.send_arming_request(False))
    p["emergency_stop"] = capture(v12, lambda cf: cf.supervisor.send_emergency_stop())
    p["emergency_stop_watchdog"] = capture(v12, lambda cf: cf.supervisor.send_emergency_stop_watchdog())
    # The deprecated Localization senders delegate to the supervisor on protocol 12 ...
    p["localization_emergency_stop"] = capture(v12, lambda cf: Localization(cf).send_emergency_stop())
    p["localization_emergency_stop_watchdog"] = capture(
        v12, lambda cf: Localization(cf).send_emergency_stop_watchdog()
    )
    # ... and before it everything falls back to the localization and platform ports.
    p["legacy_emergency_stop"] = capture(v11, lambda cf: cf.supervisor.send_emergency_stop())
    p["legacy_emergency_stop_watchdog"] = capture(v11, lambda cf: cf.supervisor.send_emergency_stop_watchdog())
    p["legacy_localization_emergency_stop"] = capture(v11, lambda cf: Localization(cf).send_emergency_stop())
    p["legacy_arm"] = capture(v11, lambda cf: cf.supervisor.send_arming_request(True))
    p["legacy_disarm"] = capture(v11, lambda cf: cf.supervisor.send_arming_request(False))
    # What the station's lifecycle commands should be (crates/skein-transport/tests/crtp_link_cflib.rs):
    # every group, current yaw; notify-setpoint-stop with the link's 100 ms.
    p["station_takeoff"] = capture(v12, lambda cf: hlc(cf).takeoff(0.5, 2.0, yaw=None))
    p["station_land"] = capture(v12, lambda cf: hlc(cf).land(0.0, 3.0, yaw=None))
    p["station_notify_stop"] = capture(v12, lambda cf: Commander(cf).send_notify_setpoint_stop(100))
    return p


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def main():
    quats = {
        name: {"xyzw_bits": [bits(c) for c in q], "compressed": int(compress_quaternion(q))}
        for name, q in QUATS.items()
    }
    print(json.dumps({"cflib": version("cflib"), "packets": packets(), "quats": quats}))


if __name__ == "__main__":
    main()
