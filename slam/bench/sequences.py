"""The bench's rendered-sequence cache: each sequence rendered once with `slam sim` and reused while the options it
was rendered with match, so that reruns and other benches on the same sequences skip the rendering.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
from pathlib import Path

from datasets.atomic import atomic_write_text
from slam.bench.plan import Sequence, Settings

SIM_RECORD = "bench-sim.json"  # beside a rendered sequence: the `slam sim` options it was rendered with


def sim_argv(sequence: Sequence, settings: Settings, color: bool) -> list[str]:
    decimate = settings.decimate if sequence.decimate is None else sequence.decimate
    argv = ["--scene", sequence.scene, "--seq", sequence.seq, "--light", sequence.light, "--seed", str(sequence.seed),
            "--decimate", str(decimate)]
    if sequence.depth_noise != 1.0:
        argv += ["--depth-noise", f"{sequence.depth_noise:g}"]
    if sequence.speed is not None:
        argv += ["--speed", f"{sequence.speed:g}"]
    if settings.max_frames is not None:
        argv += ["--max-frames", str(settings.max_frames)]
    return argv + ([] if color else ["--no-color"])


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _without_color(argv: list[str]) -> list[str]:
    return [a for a in argv if a != "--no-color"]


def rendered(folder: Path, argv: list[str]) -> bool:
    """Whether `folder` holds a complete render made with these `slam sim` options (one with colour serves a
    request without)."""
    record, meta = read_json(folder / SIM_RECORD), read_json(folder / "meta.json")
    if record is None or meta is None or meta.get("interrupted") or not (folder / "seq.bag").is_file():
        return False
    have = record.get("argv", [])
    return _without_color(have) == _without_color(argv) and ("--no-color" in argv or "--no-color" not in have)


def keep_out_of_git(cache: Path) -> None:
    """A `*` .gitignore in the sequence cache (as `python -m venv` does): a bench folder inside a repository keeps
    its tables and reports under version control but never its hundreds of MB of rendered bags."""
    cache.mkdir(parents=True, exist_ok=True)
    ignore = cache / ".gitignore"
    if not ignore.exists():
        atomic_write_text(ignore, "# rendered by slam bench, remade on demand\n*\n")


def render(sequence: Sequence, settings: Settings, color: bool, log) -> Path | None:
    """The sequence's bag, rendered now unless a matching render is cached; None if rendering was interrupted."""
    from datasets.sim import command as sim

    folder = settings.sequences / sequence.name
    keep_out_of_git(settings.sequences)
    argv = sim_argv(sequence, settings, color)
    if rendered(folder, argv):
        return folder / "seq.bag"
    record = read_json(folder / SIM_RECORD)
    if record is not None and _without_color(record.get("argv", [])) == _without_color(argv):
        log(f"{sequence.name}: the cached render has no colour stream, which a colour frontend needs; "
            "rendering it again with colour")
    (folder / SIM_RECORD).unlink(missing_ok=True)
    parser = argparse.ArgumentParser(prog="slam sim")
    sim.configure(parser)
    with contextlib.redirect_stdout(io.StringIO()) as said:
        code = sim.run(parser.parse_args([*argv, "--out", str(folder)]))
    log(f"{sequence.name}: {said.getvalue().strip()}")
    if code != 0:
        return None
    atomic_write_text(folder / SIM_RECORD, json.dumps({"argv": argv}, indent=2) + "\n")
    return folder / "seq.bag"
