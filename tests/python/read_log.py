"""Read a skein flight log with the official Python MCAP reader.

Checks chunk CRCs, decodes every message of every channel as JSON, and prints (as JSON) the
message count per topic, the schema name per topic, every /tf transform and the metadata.
"""

import json
import sys

from mcap.reader import NonSeekingReader, make_reader


def main(path: str, truncated: bool) -> None:
    counts: dict[str, int] = {}
    schemas: dict[str, str] = {}
    tf = []
    metadata = {}
    error = None
    with open(path, "rb") as f:
        # A file cut short by a crash has no summary: read it front to back, as far as it goes.
        reader = NonSeekingReader(f, validate_crcs=True) if truncated else make_reader(f, validate_crcs=True)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                data = json.loads(message.data)
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                schemas[channel.topic] = schema.name if schema else ""
                if channel.topic == "/tf":
                    t = data["translation"]
                    tf.append([message.log_time, data["child_frame_id"], t["x"], t["y"], t["z"]])
            if not truncated:
                metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        except Exception as e:  # noqa: BLE001 - the truncated tail is expected to fail
            if not truncated:
                raise
            error = repr(e)
    out = {"counts": counts, "schemas": schemas, "tf": tf, "metadata": metadata, "error": error}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1], "--truncated" in sys.argv[2:])
