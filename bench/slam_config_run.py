"""`slam run` with SlamConfig fields overridden, for measuring a threshold before changing its default
(docs/denoiser-dark.md "Loops on the dark laps").

python -m bench.slam_config_run FIELD=VALUE [FIELD=VALUE ...] -- SLAM-RUN-ARGS (e.g. BAG --frontend ir-fusion --mode mono)
"""
import dataclasses
import sys

import slam.config
from datasets.errors import InputError
from slam.cli import main as slam_main


def overrides(pairs: list[str]) -> dict:
    """FIELD=VALUE strings as typed SlamConfig overrides (a bad field or value is an InputError)."""
    fields = {f.name: f.type for f in dataclasses.fields(slam.config.SlamConfig)}
    out = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if name not in fields or not value:
            raise InputError(f"bench.slam_config_run: {pair!r} is not FIELD=VALUE of a SlamConfig field")
        kind = fields[name]
        try:
            out[name] = value == "True" if kind == "bool" else {"int": int, "float": float}[kind](value)
        except (KeyError, ValueError):
            raise InputError(f"bench.slam_config_run: {pair!r}: expected a {kind}") from None
    return out


def main() -> int:
    split = sys.argv.index("--") if "--" in sys.argv else len(sys.argv)
    try:
        fixed = overrides(sys.argv[1:split])
    except InputError as e:
        print(e, file=sys.stderr)
        return 2
    made = slam.config.SlamConfig
    slam.config.SlamConfig = lambda **kw: made(**{**kw, **fixed})  # the run builds its config from this module
    return slam_main(["run", *sys.argv[split + 1:]])


if __name__ == "__main__":
    sys.exit(main())
