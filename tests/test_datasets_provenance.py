"""Provenance records name files relative to where their command ran (datasets.provenance)."""
import os

from datasets.provenance import portable_command, portable_path, portable_values


def test_absolute_paths_become_relative_and_the_rest_stays(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    data = tmp_path.parent / "data" / "office-1"
    assert portable_path(str(data)) == os.path.join("..", "data", "office-1")
    assert portable_path("runs/x") == "runs/x" and portable_path("0.5") == "0.5"
    command = f"slam train-denoiser {data}/ --out={tmp_path}/runs --lr 3e-4 --init-weights {tmp_path}/w.pt"
    assert portable_command(command) == ("slam train-denoiser ../data/office-1 --out=runs --lr 3e-4 "
                                         "--init-weights w.pt")
    assert portable_values({"a": [str(tmp_path / "r")], "b": 1, "c": None}) == {"a": ["r"], "b": 1, "c": None}
