"""Read a skein flight log with the official Python MCAP reader.

Checks chunk CRCs, decodes every message of every channel as JSON, and prints (as JSON) the
message count per topic, the schema name per topic, every /tf transform and the metadata.
"""

import json
import sys

from mcap.reader import make_reader


def main(path: str) -> None:
    counts: dict[str, int] = {}
    schemas: dict[str, str] = {}
    tf = []
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            data = json.loads(message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name if schema else ""
            if channel.topic == "/tf":
                t = data["translation"]
                tf.append([message.log_time, data["child_frame_id"], t["x"], t["y"], t["z"]])
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    json.dump({"counts": counts, "schemas": schemas, "tf": tf, "metadata": metadata}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
