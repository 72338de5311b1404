"""Summarise a CoNav MCAP recording with the stock `mcap` reader (pip install mcap).

Usage: python3 read_mcap.py FILE.mcap
Prints one JSON object: per topic, its message count, message encoding and schema name.
"""
import json
import sys

from mcap.reader import make_reader


def main(path):
    topics = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            entry = topics.setdefault(channel.topic, {
                "messages": 0,
                "encoding": channel.message_encoding,
                "schema": schema.name if schema else None,
                "metadata": dict(channel.metadata),
            })
            entry["messages"] += 1
            if channel.message_encoding == "json":
                json.loads(message.data)  # every JSON message parses
        summary = reader.get_summary()
        chunks = len(summary.chunk_indexes) if summary else 0
    print(json.dumps({"chunks": chunks, "topics": topics}))


if __name__ == "__main__":
    main(sys.argv[1])
