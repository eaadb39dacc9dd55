"""The bundled sample the README's first command runs on: intact, and what `slam info` says it is."""
import hashlib
from pathlib import Path

import pytest

import slam.cli

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample" / "test-office_sq1_ell"


def test_sample_matches_its_recorded_sha256():
    for line in (SAMPLE / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split()
        assert hashlib.sha256((SAMPLE / name).read_bytes()).hexdigest() == digest, name


@pytest.mark.slow
def test_info_on_the_sample(capsys):
    assert slam.cli.main(["info", str(SAMPLE / "seq.bag")]) == 0
    out = capsys.readouterr().out
    assert "realsense-ros" in out and "60 frames" in out and "ground truth: yes" in out
    assert "emitter:      on" in out
