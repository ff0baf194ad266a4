"""Summarises an MCAP file with the Python `mcap` package (a reader this project did not write):
prints one JSON object {topic: {schema, schema_encoding, message_encoding, count}} and the
profile/library of the header. Used by tests/tests/viz_mcap.rs."""

import json
import sys

from mcap.reader import make_reader


def main(path):
    channels = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        for schema, channel, _message in reader.iter_messages():
            entry = channels.setdefault(
                channel.topic,
                {
                    "schema": schema.name if schema else "",
                    "schema_encoding": schema.encoding if schema else "",
                    "message_encoding": channel.message_encoding,
                    "count": 0,
                },
            )
            entry["count"] += 1
        summary = reader.get_summary()
        stats = summary.statistics.message_count if summary and summary.statistics else None
    print(json.dumps({"library": header.library, "statistics_messages": stats, "channels": channels}))


if __name__ == "__main__":
    main(sys.argv[1])
