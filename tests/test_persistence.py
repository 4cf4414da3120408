import joblib
import numpy as np
import pytest

import spacp
from spacp.persistence import IncompatibleModelError


def test_round_trip_and_version_check(tmp_path):
    model = spacp.HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(
        np.random.default_rng(0).random((300, 4)).astype(np.float32))
    path = spacp.save(model, tmp_path / "voc.spacp")
    loaded = spacp.load(path)
    X = np.random.default_rng(1).random((50, 4)).astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    joblib.dump({"format": "spacp-model", "spacp_version": "0.0.1", "model": model}, tmp_path / "old")
    with pytest.raises(IncompatibleModelError, match="written by spacp 0.0.1"):
        spacp.load(tmp_path / "old")
    joblib.dump(model, tmp_path / "plain")
    with pytest.raises(IncompatibleModelError, match="not a spacp model file"):
        spacp.load(tmp_path / "plain")
    (tmp_path / "junk").write_bytes(b"not a pickle")
    with pytest.raises(IncompatibleModelError, match="not a readable spacp model"):
        spacp.load(tmp_path / "junk")
    with pytest.raises(FileNotFoundError):
        spacp.load(tmp_path / "missing")


def test_failed_save_leaves_the_old_file(tmp_path):
    path = tmp_path / "m.spacp"
    spacp.save(spacp.TranslationDictionary(mass=0.5), path)
    before = path.read_bytes()

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("cannot pickle")

    with pytest.raises(RuntimeError):
        spacp.save(Unpicklable(), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.spacp"]
