import joblib
import numpy as np
import pytest

import spacp
from spacp.persistence import IncompatibleModelError, ModelFileError


def test_round_trip_and_version_check(tmp_path):
    model = spacp.HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(
        np.random.default_rng(0).random((300, 4)).astype(np.float32))
    path = spacp.save(model, tmp_path / "voc.spacp")
    loaded = spacp.load(path)
    X = np.random.default_rng(1).random((50, 4)).astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    joblib.dump({"format": "spacp-model", "spacp_version": "0.0.1", "model": model}, tmp_path / "old")
    with pytest.raises(IncompatibleModelError, match="trust_pickle=True"):
        spacp.load(tmp_path / "old")  # a pickle: refused without trust
    with pytest.raises(IncompatibleModelError, match="written by spacp 0.0.1"):
        spacp.load(tmp_path / "old", trust_pickle=True)
    joblib.dump(model, tmp_path / "plain")
    with pytest.raises(IncompatibleModelError, match="pickle"):
        spacp.load(tmp_path / "plain")
    with pytest.raises(ModelFileError, match="not a spacp model file"):
        spacp.load(tmp_path / "plain", trust_pickle=True)
    (tmp_path / "junk").write_bytes(b"not a pickle")
    with pytest.raises(ModelFileError, match="not a spacp model file"):
        spacp.load(tmp_path / "junk")
    with pytest.raises(ModelFileError, match="not a readable spacp model file: .+"):
        spacp.load(tmp_path / "junk", trust_pickle=True)
    with pytest.raises(FileNotFoundError):
        spacp.load(tmp_path / "missing")


def test_failed_save_leaves_the_old_file(tmp_path):
    path = tmp_path / "m.spacp"
    spacp.save(spacp.TranslationDictionary(mass=0.5), path)
    before = path.read_bytes()

    class Unsaveable:  # not one of spacp's classes
        def get_params(self, deep=False):
            return {}

    with pytest.raises(ValueError, match="Unsaveable"):
        spacp.save(Unsaveable(), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.spacp"]
