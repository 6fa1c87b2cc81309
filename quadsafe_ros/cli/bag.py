"""``quadsafe bag``: record, inspect and repair rosbag2 (MCAP) bags without ROS.

    quadsafe bag record -o DIR [TOPIC ... | -a] [--domain N] [--duration S]
    quadsafe bag info DIR
    quadsafe bag reindex DIR

``record`` subscribes over Cyclone DDS (topics ``rt/<name>``, the publishers' QoS)
and stops cleanly on Ctrl-C or SIGTERM, leaving a complete bag; the bags open in
``ros2 bag info`` / ``ros2 bag play``. ``info`` prints what ``ros2 bag info`` prints,
plus each topic's offered QoS, then checks metadata.yaml against what the MCAP files
themselves hold (their summary, read with rosbags' MCAP reader): exit 0 when they agree,
1 when they disagree (each difference printed), 2 when a file is missing or corrupt.
``reindex`` recovers a bag whose recorder was killed.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from types import FrameType
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    rec = sub.add_parser("record", help="record topics over DDS into a new bag directory")
    rec.add_argument("-o", "--output", required=True, help="bag directory to create (must not exist)")
    rec.add_argument("topics", nargs="*", metavar="TOPIC", help="ROS topic names, e.g. /cf1/pose")
    rec.add_argument(
        "-a", "--all", action="store_true", help="record every topic whose type is known (also later ones)"
    )
    rec.add_argument("--domain", type=int, default=None, help="DDS domain id (default: $ROS_DOMAIN_ID or 0)")
    rec.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    rec.add_argument(
        "--flush-interval", type=float, default=0.2, help="seconds between flushes to disk (crash loss bound)"
    )
    rec.add_argument("-q", "--quiet", action="store_true", help="print only errors")

    info = sub.add_parser("info", help="print a bag's metadata like `ros2 bag info`")
    info.add_argument("bag", help="bag directory")
    info.add_argument("--no-qos", action="store_true", help="omit the offered QoS lines")

    rei = sub.add_parser("reindex", help="recover a bag whose recorder did not close it")
    rei.add_argument("bag", help="bag directory")


def run(args: argparse.Namespace) -> int:
    if args.action == "info":
        from quadsafe_ros.transport.bags import bag_disagreements, bag_info, format_bag_info, mcap_content

        info = bag_info(args.bag)
        content = mcap_content(info)  # a corrupt or missing MCAP file: QuadsafeError, exit 2
        print(format_bag_info(info, qos=not args.no_qos))
        differences = bag_disagreements(info, content)
        for line in differences:
            print(
                f"quadsafe bag info: {args.bag}: metadata.yaml disagrees with the MCAP files: {line}", file=sys.stderr
            )
        return 1 if differences else 0
    if args.action == "reindex":
        from quadsafe_ros.transport.bags import reindex

        count = reindex(args.bag)
        print(f"{args.bag}: {count} messages")
        return 0
    return _record(args)


def _record(args: argparse.Namespace) -> int:
    from pathlib import Path

    from quadsafe_ros.files.outputs import check_output_folder
    from quadsafe_ros.transport.bags.recorder import BagRecorder

    if not Path(args.output).exists():  # an existing one is refused by the writer (never overwritten)
        check_output_folder(args.output, "--output")

    logging.basicConfig(
        level=logging.WARNING if args.quiet else logging.INFO,
        format="[%(levelname)s] [quadsafe bag record]: %(message)s",
        stream=sys.stderr,
    )
    recorder = BagRecorder(
        args.output,
        args.topics,
        all_topics=args.all,
        domain_id=args.domain,
        flush_interval=args.flush_interval,
    )

    def _stop(signum: int, _frame: FrameType | None) -> None:
        # Only set a flag: the recording loop notices within 0.1 s, drains and closes the bag.
        recorder.stop()

    previous: dict[int, Any] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, _stop)
    try:
        if not args.quiet:
            what = "all topics" if args.all else ", ".join(sorted(recorder.wanted))
            print(
                f"Recording {what} on domain {recorder.domain_id} into {args.output} (Ctrl-C to stop)", file=sys.stderr
            )
        stats = recorder.run(duration_s=args.duration)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if not args.quiet:
        for topic in sorted(stats.counts):
            print(f"  {topic} ({stats.types[topic]}): {stats.counts[topic]} messages", file=sys.stderr)
        print(f"Recorded {stats.total} messages into {args.output}", file=sys.stderr)
    return 0
