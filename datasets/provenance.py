"""Paths in provenance records (the JSON beside shipped weights): relative to the folder the command ran in, so a
record names the files it was made from without the absolute paths of the machine that made it."""
from __future__ import annotations

import os
import shlex


def portable_path(text: str) -> str:
    """An absolute path relative to the working folder (`../data/x` for `/work/data/x` run from `/work/main`);
    anything else unchanged."""
    return os.path.relpath(text) if os.path.isabs(text) else text


def portable_command(command: str) -> str:
    """A shell command line with every absolute path in it (a word, or the value of `--flag=PATH`) made relative."""
    words = []
    for word in shlex.split(command):
        flag, eq, value = word.partition("=")
        words.append(f"{flag}={portable_path(value)}" if eq and flag.startswith("-") else portable_path(word))
    return shlex.join(words)


def portable_values(value: object) -> object:
    """`value` (JSON-like: dicts, lists, strings) with every absolute path string made relative."""
    if isinstance(value, dict):
        return {k: portable_values(v) for k, v in value.items()}
    if isinstance(value, list):
        return [portable_values(v) for v in value]
    return portable_path(value) if isinstance(value, str) else value
