"""cflib's own log and parameter clients against packets built by skein's encoders: the peer
side of crates/skein-link/tests/crtp_telemetry_cflib.rs.

Reads JSON from stdin: the answers a Crazyflie would give, as skein encodes them (hex of
header byte + payload), and the log configurations to ask for. Drives cflib 0.1.34's real
classes on a fake Crazyflie that captures what they send and delivers our answers to the
callbacks they registered:

- Log: refresh_toc (reset, TOC info, every item, through cflib's TocFetcher), then one
  LogConfig per block (create, start), our data packets, stop and delete;
- Param: refresh_toc (TOC, extended types through cflib's _ExtendedTypeFetcher thread), a
  read (cflib's _ParamUpdater thread), set_value and its echo.

Prints JSON: every packet cflib sent, in order, per step; cflib's view of our tables
(ident, group, name, ctype, access, extended, persistent); the values cflib decoded from our
log data and parameter answers.
"""

import json
import sys
import time
from importlib.metadata import version

from cflib.crazyflie.log import Log
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.param import Param
from cflib.crazyflie.toccache import TocCache
from cflib.crtp.crtpstack import CRTPPacket
from cflib.utils.callbacks import Caller


class FakePlatform:
    def get_protocol_version(self):
        return 12


class FakeCrazyflie:
    """Enough of cflib.crazyflie.Crazyflie for Log and Param: captures, and delivers answers."""

    def __init__(self):
        self.platform = FakePlatform()
        self.link = object()
        self.sent = []
        self.callbacks = {}
        self.disconnected = Caller()
        self.connection_requested = Caller()

    def add_port_callback(self, port, cb):
        self.callbacks.setdefault(port, [])
        if cb not in self.callbacks[port]:
            self.callbacks[port].append(cb)

    def remove_port_callback(self, port, cb):
        if cb in self.callbacks.get(port, []):
            self.callbacks[port].remove(cb)

    def is_called_by_incoming_handler_thread(self):
        return False

    def send_packet(self, pk, expected_reply=(), resend=False, timeout=0.2):
        self.sent.append(bytes([pk.get_header()]) + bytes(pk.data))

    def deliver(self, hex_packet):
        raw = bytes.fromhex(hex_packet)
        pk = CRTPPacket(raw[0], raw[1:])
        for cb in list(self.callbacks.get(pk.port, [])):
            cb(pk)

    def take(self, n=1, timeout=2.0):
        """The next n packets sent (cflib's threads send asynchronously)."""
        end = time.monotonic() + timeout
        while len(self.sent) < n and time.monotonic() < end:
            time.sleep(0.005)
        out, self.sent = self.sent[:n], self.sent[n:]
        return [p.hex() for p in out]


def element(e):
    return {
        "ident": e.ident,
        "group": e.group,
        "name": e.name,
        "ctype": e.ctype,
        "access": e.access,
        "extended": getattr(e, "extended", None),
        "persistent": e.is_persistent() if hasattr(e, "is_persistent") else None,
    }


def fetch_toc(cf, answers, sent):
    """Answer cflib's TocFetcher: info, then each item it asks for, recording its requests."""
    sent.extend(cf.take())
    cf.deliver(answers["info"])
    for item in answers["items"]:
        sent.extend(cf.take())
        cf.deliver(item)


def log_side(given):
    cf = FakeCrazyflie()
    log = Log(cf)
    cf.log = log
    out = {"sent": {}}
    done = []
    log.refresh_toc(lambda: done.append(True), TocCache())
    out["sent"]["reset"] = cf.take()
    cf.deliver(given["log"]["reset_answer"])
    out["sent"]["toc"] = []
    fetch_toc(cf, given["log"], out["sent"]["toc"])
    out["toc_done"] = bool(done)
    out["toc"] = [element(e) for g in log.toc.toc.values() for e in g.values()]
    out["blocks"] = []
    for block in given["log"]["blocks"]:
        lc = LogConfig(block["name"], block["period_ms"])
        for name, fetch_as in block["vars"]:
            lc.add_variable(name, fetch_as)
        log.add_config(lc)
        got = []
        lc.data_received_cb.add_callback(lambda ts, data, conf, got=got: got.append({"timestamp": ts, "values": data}))
        lc.start()
        sent = {"id": lc.id, "create": cf.take()}
        cf.deliver(block["create_answer"])
        sent["start"] = cf.take()
        cf.deliver(block["start_answer"])
        sent["started"] = lc.started
        for d in block["data"]:
            cf.deliver(d)
        sent["data"] = got
        lc.stop()
        sent["stop"] = cf.take()
        lc.delete()
        sent["delete"] = cf.take()
        out["blocks"].append(sent)
    return out


def param_side(given):
    cf = FakeCrazyflie()
    param = Param(cf)
    param._connection_requested("udp://fake")
    out = {"sent": {"toc": []}}
    done = []
    param.refresh_toc(lambda: done.append(True), TocCache())
    fetch_toc(cf, given["param"], out["sent"]["toc"])
    out["sent"]["extended"] = []
    for answer in given["param"]["extended_answers"]:
        out["sent"]["extended"].extend(cf.take())
        cf.deliver(answer)
    end = time.monotonic() + 2.0
    while not done and time.monotonic() < end:
        time.sleep(0.005)
    out["toc_done"] = bool(done)
    out["toc"] = [element(e) for g in param.toc.toc.values() for e in g.values()]
    read = given["param"]["read"]
    param.request_param_update(read["name"])
    out["sent"]["read"] = cf.take()
    cf.deliver(read["answer"])
    time.sleep(0.05)
    group, name = read["name"].split(".")
    out["read_value"] = param.values.get(group, {}).get(name)
    param._initialized.set()  # cflib waits for every value first; this test reads just one
    write = given["param"]["write"]
    param.set_value(write["name"], write["value"])
    out["sent"]["write"] = cf.take()
    cf.deliver(write["answer"])
    time.sleep(0.05)
    group, name = write["name"].split(".")
    out["written_value"] = param.values.get(group, {}).get(name)
    param._disconnected("udp://fake")
    return out


def main():
    given = json.load(sys.stdin)
    print(json.dumps({"cflib": version("cflib"), "log": log_side(given), "param": param_side(given)}))


if __name__ == "__main__":
    main()
