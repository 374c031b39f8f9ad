"""Real NatNet clients against skein's Motive emulator (crates/skein-transport/tests/natnet_python.rs).

Each PyPI client connects to the emulator on 127.0.0.1, waits for a frame with the expected
number of rigid bodies (and, where the client exposes the frame suffix, STAMPS frames) and prints
what it decoded on one line prefixed "RESULT ", as JSON:
{"peer", "version", "bodies": [{"id", "name", "pos": [x, y, z], "quat": [x, y, z, w], "tracked"}],
 "stamps": [[frame number, timestamp (s), mid-exposure (ticks), transmit (ticks)], ...]}
(fields a client does not expose are null). The clients print their own chatter on stdout and
stderr too, hence the prefix.

    natnet_peers.py PEER --port P --expect N [--multicast --group G --data-port D]

PEER: natnet (0.3.0, unicast or multicast), new_natnet_client (4.1.2, unicast; the script sends
its connect request, which the package's own connect() drops),
motioncapture (libmotioncapture 1.1 bindings, type "optitrack"; multicast: in unicast it
listens on the server's data port, where Motive does not send, and never sends keep-alives; its
Python bindings expose no timestamps, so it reports no stamps).
"""

import argparse
import json
import os
import sys
import threading
import time

TIMEOUT_S = 12.0
# Frames whose suffix timestamps are reported.
STAMPS = 5


def result(peer, version, bodies, stamps=None):
    out = {"peer": peer, "version": version, "bodies": bodies, "stamps": stamps}
    print("RESULT " + json.dumps(out), flush=True)


def run_natnet(args):
    from natnet import NatNetClient

    client = NatNetClient(
        server_ip_address="127.0.0.1",
        local_ip_address="127.0.0.1",
        multicast_address=args.group,
        command_port=args.port,
        data_port=args.data_port,
        use_multicast=args.multicast,
    )
    frames, descriptions = [], []
    client.on_data_frame_received_event.handlers.append(frames.append)
    client.on_data_description_received_event.handlers.append(descriptions.append)
    client.connect(timeout=TIMEOUT_S)
    client.request_modeldef()
    deadline = time.time() + TIMEOUT_S
    while time.time() < deadline:
        client.update_sync()
        full = [f for f in frames if len(f.rigid_bodies) == args.expect]
        if descriptions and len(full) >= STAMPS:
            names = {d.id_num: d.name for d in descriptions[-1].rigid_bodies}
            bodies = [
                {
                    "id": rb.id_num,
                    "name": names.get(rb.id_num),
                    "pos": list(rb.pos),
                    "quat": list(rb.rot),
                    "tracked": rb.tracking_valid,
                }
                for rb in full[-1].rigid_bodies
            ]
            stamps = [
                [
                    f.prefix.frame_number,
                    f.suffix.timestamp,
                    f.suffix.stamp_camera_mid_exposure,
                    f.suffix.stamp_transmit,
                ]
                for f in full[-STAMPS:]
            ]
            result("natnet", str(client.protocol_version), bodies, stamps)
            client.shutdown()
            return
        time.sleep(0.01)
    sys.exit("natnet: no full frame (%d frames, %d model defs)" % (len(frames), len(descriptions)))


def run_new_natnet_client(args):
    from new_natnet_client.Client import NatNetClient
    from new_natnet_client.NatNetTypes import NAT_Messages

    client = NatNetClient(
        server_address="127.0.0.1",
        local_ip_address="127.0.0.1",
        use_multicast=args.multicast,
        multicast_address=args.group,
        command_port=args.port,
        data_port=args.data_port,
    )
    # Its connect() sends the connect request before it marks itself running, so the request
    # is never sent: send it again (this waits for the command thread's 2 s receive).
    client.send_request(NAT_Messages.CONNECT, "")
    deadline = time.time() + TIMEOUT_S
    asked = time.time()
    stamps = {}
    while time.time() < deadline:
        mocap = client.MoCap
        if mocap is not None:
            sfx = mocap.suffix_data
            stamps[mocap.prefix_data.frame_number] = [
                mocap.prefix_data.frame_number,
                sfx.timestamp,
                sfx.camera_mid_exposure,
                sfx.stamp_transmit,
            ]
        if mocap is None and time.time() - asked > 2.0:
            # On a loaded machine the first request can go out before the client listens for
            # the answer: ask again, as a user would, until frames flow.
            client.send_request(NAT_Messages.CONNECT, "")
            asked = time.time()
        full = mocap is not None and mocap.rigid_body_data.num_rigid_bodies == args.expect
        if full and len(stamps) >= STAMPS:
            info = client.server_info
            bodies = [
                {
                    "id": rb.id,
                    "name": None,
                    "pos": [rb.pos.x, rb.pos.y, rb.pos.z],
                    "quat": [rb.rot.x, rb.rot.y, rb.rot.z, rb.rot.w],
                    "tracked": rb.tracking,
                }
                for rb in mocap.rigid_body_data.rigid_bodies
            ]
            version = "%d.%d" % (info.nat_net_major, info.nat_net_minor)
            result("new_natnet_client", version, bodies, [stamps[n] for n in sorted(stamps)[-STAMPS:]])
            os._exit(0)  # its threads block up to 3 s in recv on shutdown
        time.sleep(0.01)
    print("new_natnet_client: no full frame", file=sys.stderr, flush=True)
    os._exit(1)


def run_motioncapture(args):
    import motioncapture

    cfg = {"hostname": "127.0.0.1", "interface_ip": "127.0.0.1", "port_command": str(args.port)}
    mc = motioncapture.connect("optitrack", cfg)
    deadline = time.time() + TIMEOUT_S
    while time.time() < deadline:
        # waitForNextFrame blocks without a timeout (and releases the GIL): run it aside.
        waiter = threading.Thread(target=mc.waitForNextFrame, daemon=True)
        waiter.start()
        waiter.join(max(0.0, deadline - time.time()))
        if waiter.is_alive():
            break
        bodies = mc.rigidBodies
        if len(bodies) == args.expect:
            out = [
                {
                    "id": None,
                    "name": name,
                    "pos": [float(x) for x in rb.position],
                    "quat": [rb.rotation.x, rb.rotation.y, rb.rotation.z, rb.rotation.w],
                    "tracked": True,  # libmotioncapture returns tracked bodies only
                }
                for name, rb in bodies.items()
            ]
            result("motioncapture", motioncapture.__version__, out)
            os._exit(0)
    print("motioncapture: no full frame", file=sys.stderr, flush=True)
    os._exit(1)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("peer", choices=["natnet", "new_natnet_client", "motioncapture"])
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--expect", type=int, required=True)
    p.add_argument("--multicast", action="store_true")
    p.add_argument("--group", default="239.255.42.99")
    p.add_argument("--data-port", type=int, default=1511)
    args = p.parse_args()
    {"natnet": run_natnet, "new_natnet_client": run_new_natnet_client, "motioncapture": run_motioncapture}[
        args.peer
    ](args)


if __name__ == "__main__":
    main()
