"""`slam info`'s pass over a whole recording: per-topic counts, rates and time spans, IR duration, emitter mode."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from datasets.bag_metadata import EmitterMetadata, emitter_mode
from datasets.bag_sync import StampOrder
from datasets.errors import InputError
from datasets.image_msgs import header_stamp_ns

if TYPE_CHECKING:
    from datasets.bag_reader import Recording


@dataclass
class TopicStats:
    """What a pass over a topic measured: message count, rate (Hz, None for one message) and time span (s: header
    stamps for image topics, bag time for the others)."""

    name: str
    msgtype: str
    count: int
    rate_hz: float | None
    first: float | None
    last: float | None


@dataclass
class RecordingSummary:
    """The result of one pass over a recording, for `slam info`."""

    topics: dict[str, TopicStats]
    ir_frames: int
    duration: float
    emitter_mode: str  # on | off | alternating | mixed | unknown
    emitter_on_frames: int = 0
    emitter_off_frames: int = 0
    ir_bad_stamps: int = 0  # IR frames whose stamp repeats or goes back (frames() skips them)


def summarise(rec: Recording, progress: bool = True) -> RecordingSummary:
    """One pass over the whole bag: per-topic counts and rates, IR duration, emitter mode."""
    from tqdm import tqdm

    ir_topic = rec.layout.ir.image
    image_topics = {s.image for s in rec._streams().values()}
    meta_topic = rec.layout.ir.metadata if rec.layout.ir.metadata in rec.topics else None
    meta = EmitterMetadata(rec, meta_topic, keep=None)
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    count: dict[str, int] = dict.fromkeys(rec.topics, 0)
    ir_keys: list[tuple[int, int]] = []
    order = StampOrder(rec)
    total = sum(t.count for t in rec.topics.values())
    bar = tqdm(total=total, unit="msg", desc=f"scanning {rec.path.name}", leave=False,
               disable=None if progress else True)  # None: shown on a terminal only
    for conn, bag_t, raw in rec._messages(rec._reader.connections):
        bar.update()
        name = conn.topic
        count[name] += 1
        t = bag_t
        if name in image_topics:
            try:
                t = header_stamp_ns(raw, rec._cdr)
            except InputError:
                continue
            if name == ir_topic:
                if not order.accept(t):
                    continue
                ir_keys.append((bag_t, t))
        elif name == meta_topic:
            meta.add(raw, bag_t)
        first[name] = min(first.get(name, t), t)
        last[name] = max(last.get(name, t), t)
    bar.close()
    stats = {}
    for name, info in rec.topics.items():
        n = count[name]
        span = (last[name] - first[name]) / 1e9 if name in first else 0.0
        rate = (n - 1) / span if n >= 2 and span > 0 else None
        stats[name] = TopicStats(name, info.msgtype, n, rate, first[name] / 1e9 if name in first else None,
                                 last[name] / 1e9 if name in first else None)
    flags = [meta.emitter(b, s) for b, s in ir_keys]
    ir_stats = stats[ir_topic]
    duration = (ir_stats.last - ir_stats.first) if ir_keys else 0.0
    return RecordingSummary(stats, len(ir_keys), duration, emitter_mode(flags),
                            sum(f is True for f in flags), sum(f is False for f in flags), order.skipped)
