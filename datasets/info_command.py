"""`slam info BAG`: what a recording holds, before spending a SLAM run on it.

Prints the layout, the streams with resolution and encoding, every topic with its type, count and rate, the duration,
the emitter mode and whether ground truth is present (in the bag or as groundtruth.tum beside it).
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the reader is imported when there is a bag to read: `slam run` takes its flags from here
    from datasets.bag_reader import Recording
    from datasets.bag_summary import RecordingSummary


def add_topic_flags(parser: argparse.ArgumentParser) -> None:
    """--ir-topic / --depth-topic / --color-topic, shared with every command that opens a recording."""
    parser.add_argument("--ir-topic", default=None, help="IR1 image topic (default: from the detected layout)")
    parser.add_argument("--depth-topic", default=None, help="depth image topic, aligned to IR1")
    parser.add_argument("--color-topic", default=None, help="colour image topic")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="ROS1 .bag file or ROS2 bag folder (sqlite3 or mcap)")
    add_topic_flags(parser)


def run(args: argparse.Namespace) -> int:
    from datasets.bag_reader import open_recording

    with open_recording(args.bag, ir_topic=args.ir_topic, depth_topic=args.depth_topic,
                        color_topic=args.color_topic) as rec:
        summary = rec.summary()
        print(describe(rec, summary))
    return 0


def describe(rec: Recording, summary: RecordingSummary) -> str:
    """The report `slam info` prints, as text."""
    lines = [f"bag:          {rec.path} ({rec.fmt.upper()})", f"layout:       {rec.layout.name}"]
    streams = rec.streams
    for role, label in (("ir", "IR1"), ("depth", "depth"), ("color", "colour"), ("ir2", "IR2")):
        if role not in streams:
            lines.append(f"{label + ':':<14}none")
            continue
        s = streams[role]
        stats = summary.topics[s.topic]
        rate = f"{stats.rate_hz:.2f} Hz" if stats.rate_hz else "- Hz"
        lines.append(f"{label + ':':<14}{s.topic}  {s.width}x{s.height} {s.encoding}  {stats.count} frames  {rate}")
    lines.append(f"resolution:   {rec.rig.ir1.width}x{rec.rig.ir1.height} (IR1: fx={rec.rig.ir1.fx:.2f} "
                 f"fy={rec.rig.ir1.fy:.2f} cx={rec.rig.ir1.cx:.2f} cy={rec.rig.ir1.cy:.2f})")
    lines.append(f"duration:     {summary.duration:.3f} s ({summary.ir_frames} IR frames)")
    counts = ""
    if summary.emitter_mode != "unknown":
        counts = f" ({summary.emitter_on_frames} on, {summary.emitter_off_frames} off)"
    lines.append(f"emitter:      {summary.emitter_mode}{counts}")
    gt = rec.ground_truth
    lines.append(f"ground truth: yes, {len(gt)} poses from {rec.ground_truth_source}" if gt is not None else
                 "ground truth: no")
    lines.append("topics:")
    width = max(len(name) for name in summary.topics)
    type_width = max(len(t.msgtype) for t in summary.topics.values())
    for name, stats in sorted(summary.topics.items()):
        rate = f"{stats.rate_hz:9.2f} Hz" if stats.rate_hz else "        - Hz"
        lines.append(f"  {name:<{width}}  {stats.msgtype:<{type_width}}  {stats.count:>7}  {rate}")
    return "\n".join(lines)
