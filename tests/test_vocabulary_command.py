import json
from pathlib import Path

import numpy as np

import slam.cli
from slam.vocabulary import Vocabulary

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample" / "test-office_sq1_ell"


def test_builds_a_loadable_vocabulary_from_training_scenes(tmp_path, capsys):
    sim = tmp_path / "office-3"
    assert slam.cli.main(["sim", "--scene", "office-3", "--seq", "fb", "--light", "ll", "--max-frames", "3",
                          "--decimate", "15", "--no-color", "--out", str(sim)]) == 0
    out = tmp_path / "voc" / "orb.npz"
    assert slam.cli.main(["build-vocabulary", str(sim), "--k", "50", "--every", "1", "--out", str(out)]) == 0
    voc = Vocabulary.load(out)
    assert voc.k == 50 and voc.binary and voc.descriptor_dim == 32
    assert np.all(voc.idf >= 0)
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["inputs"] == ["office-3"] and record["images"] == 3 and record["seed"] == 0


def test_reserved_test_scenes_are_refused(tmp_path, capsys):
    code = slam.cli.main(["build-vocabulary", str(SAMPLE), "--out", str(tmp_path / "v.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "reserved for testing" in err and not (tmp_path / "v.npz").exists()
