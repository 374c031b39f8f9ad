"""cflib flies a skein SITL Crazyflie: the peer side of tests/links.rs.

cflib's own UDP driver (udp://, one datagram per CRTP packet) carries cflib's own Commander
setpoints and Localization external poses to a simulated Crazyflie hosted by skein's SITL
behind a real socket. Usage: cflib_fly.py PORT X Y Z SECONDS. Prints JSON {"sent": n}.
"""

import json
import sys
import time
import warnings

from cflib.crazyflie.commander import Commander
from cflib.crazyflie.localization import Localization
from cflib.crtp.udpdriver import UdpDriver


class LinkedCrazyflie:
    """Just enough of cflib.crazyflie.Crazyflie for the senders: packets go to the UDP driver."""

    class Platform:
        def get_protocol_version(self):
            return 12

    def __init__(self, driver):
        self.platform = LinkedCrazyflie.Platform()
        self.driver = driver
        self.sent = 0

    def add_port_callback(self, port, callback):
        pass

    def send_packet(self, pk):
        self.driver.send_packet(pk)
        self.sent += 1


def main():
    port, x, y, z, seconds = int(sys.argv[1]), *map(float, sys.argv[2:6])
    driver = UdpDriver()
    driver.connect(f"udp://127.0.0.1:{port}", None, None)
    cf = LinkedCrazyflie(driver)
    commander, localization = Commander(cf), Localization(cf)
    end = time.monotonic() + seconds
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        while time.monotonic() < end:
            commander.send_position_setpoint(x, y, z, 0.0)
            localization.send_extpose([x, y, z], [0.0, 0.0, 0.0, 1.0])
            time.sleep(0.02)
    driver.close()
    print(json.dumps({"sent": cf.sent}))


if __name__ == "__main__":
    main()
