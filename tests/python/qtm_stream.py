"""Real peer of skein's QTM RT codec: PyPI qtm-rt's own client talks to a loopback "QTM" that
serves packets built by skein's encoder, and prints what qtm-rt decoded as JSON.

Usage: qtm_stream.py PORT FRAMES

qtm_rt.connect() negotiates version 1.25, get_parameters(["6d"]) fetches the 6D XML (its body
names are read with ElementTree, as Qualisys' examples do), stream_frames() asks for 6D and 6D
residual components and decodes FRAMES data packets with QRTPacket.get_6d() and
get_6d_residual(). NaN (an untracked body) is printed as null.
"""

import asyncio
import json
import math
import sys
import xml.etree.ElementTree as ET

import qtm_rt


def num(v):
    return None if math.isnan(v) else v


def body_row(position, matrix, residual=None):
    row = [num(position.x), num(position.y), num(position.z)] + [num(v) for v in matrix.matrix]
    if residual is not None:
        row.append(num(residual.residual))
    return row


async def main(port, frames):
    conn = await qtm_rt.connect("127.0.0.1", port=port, version="1.25", timeout=5)
    if conn is None:
        sys.exit("qtm_rt could not connect")
    xml = await conn.get_parameters(parameters=["6d"])
    names = [name.text.strip() for name in ET.fromstring(xml).findall("*/Body/Name")]

    got = []
    done = asyncio.get_running_loop().create_future()

    def on_packet(packet):
        info, bodies = packet.get_6d()
        res_info, res_bodies = packet.get_6d_residual()
        got.append(
            {
                "frame": packet.framenumber,
                "timestamp": packet.timestamp,
                "six_d": [info.body_count, info.drop_rate, info.out_of_sync_rate],
                "bodies": [body_row(p, m) for p, m in bodies],
                "residual": [res_info.body_count, res_info.drop_rate, res_info.out_of_sync_rate],
                "residual_bodies": [body_row(p, m, r) for p, m, r in res_bodies],
            }
        )
        if len(got) == frames and not done.done():
            done.set_result(None)

    await conn.stream_frames(frames="allframes", components=["6d", "6dres"], on_packet=on_packet)
    await asyncio.wait_for(done, 5)
    conn.disconnect()
    print(json.dumps({"names": names, "frames": got}))


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), int(sys.argv[2])))
