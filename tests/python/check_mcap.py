"""Reads a hil MCAP recording with the Python `mcap` and `mcap-ros2-support` packages
(readers that others wrote) and checks that every channel holds ticks 0..N-1 exactly once,
in order, decoded as typed ros2msg fields. The parameters channel holds events, not ticks: its
changes are listed, each with its tick, name, old and new value, unit and source."""
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main(path: str, expected: int) -> int:
    ticks = {}
    fields = {}
    changes = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            print(f"{path}: no summary section")
            return 1
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic.endswith("/parameters"):
                changes.append(f"{channel.topic}: tick {decoded.tick} {decoded.name} "
                               f"{decoded.old!r} -> {decoded.new!r} {decoded.unit} ({decoded.source})")
                continue
            ticks.setdefault(channel.topic, []).append(decoded.tick)
            fields.setdefault(channel.topic, sorted(decoded.__slots__))
            if message.log_time != round(decoded.time_s * 1e9):
                print(f"{channel.topic}: log time {message.log_time} != time_s {decoded.time_s}")
                return 1
        stats = summary.statistics
    failed = False
    for topic, seen in sorted(ticks.items()):
        ok = seen == list(range(expected))
        failed |= not ok
        print(f"{topic}: {len(seen)} messages, ticks {seen[0]}..{seen[-1]}, "
              f"{'complete' if ok else 'INCOMPLETE'}; fields {','.join(fields[topic])}")
    for change in changes:
        print(change)
    if stats is not None:
        print(f"statistics: {stats.message_count} messages in {stats.channel_count} channels")
    if not ticks:
        print("no messages")
        return 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2])))
