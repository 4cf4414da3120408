"""The reliability holes that adversarial use found: each reproducer, with the behaviour
chosen. Data loss and silent wrong results first, then tracebacks from inside
dependencies, then messages that misled."""

import json
import os
import resource
import subprocess
import sys

import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

from spacp import AppearanceChangePredictor, HierarchicalVocabulary, TranslationDictionary
from spacp._io import decode_image, write_image
from spacp.cli import build_parser, main
from spacp.metrics import precision_recall
from spacp.place_recognition import BriefGist, FabMap, SeqSLAM
from spacp.place_recognition.fabmap import ChowLiuTree
from spacp.segmentation import Segmentation
from spacp.synthesis import paint

RNG = np.random.default_rng(5)


def _frames(n, shape=(32, 64), seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(n)]


@pytest.fixture(scope="module")
def route_dir(tmp_path_factory):
    from spacp.datasets import make_route

    root = tmp_path_factory.mktemp("route")
    route = make_route(n_frames=10, image_size=(40, 72), conditions=("spring", "winter"),
                       random_state=1)
    for c in route.conditions:
        for i, im in enumerate(route[c]):
            write_image(root / c / f"{i:03d}.png", im)
    return root


def _fit_cli(route_dir, out, *extra):
    return main(["fit", "--source", str(route_dir / "spring"), "--target",
                 str(route_dir / "winter"), "-o", str(out), "--n-superpixels", "30",
                 "--n-words", "16", "--quiet", *extra])


@pytest.fixture(scope="module")
def models(route_dir, tmp_path_factory):
    """Two different models of the same data."""
    root = tmp_path_factory.mktemp("models")
    a, b = root / "a.spacp", root / "b.spacp"
    assert _fit_cli(route_dir, a) == 0
    assert _fit_cli(route_dir, b, "--seed", "7", "--n-words", "9") == 0
    return a, b


# ------------------------------------------------------------ 1. the cache folder
def test_fit_refuses_a_cache_folder_that_is_not_its_own(route_dir, tmp_path, capsys):
    mywork = tmp_path / "mywork"
    mywork.mkdir()
    (mywork / "notes.txt").write_text("mine")
    assert _fit_cli(route_dir, tmp_path / "m.spacp", "--cache", str(mywork)) == 2
    assert "not a spacp cache" in capsys.readouterr().err
    assert (mywork / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in mywork.iterdir()) == ["notes.txt"]


def test_fit_cache_in_the_working_folder_is_refused_and_deletes_nothing(route_dir, tmp_path,
                                                                        monkeypatch, capsys):
    work = tmp_path / "work"
    work.mkdir()
    (work / "old.spacp").write_bytes(b"keep")
    monkeypatch.chdir(work)
    assert _fit_cli(route_dir, "new.spacp", "--cache", ".") == 2
    assert (work / "old.spacp").read_bytes() == b"keep"
    assert not (work / "new.spacp").exists()


def test_fit_cache_that_is_the_training_images_is_refused(route_dir, tmp_path):
    before = sorted(p.name for p in (route_dir / "spring").iterdir())
    assert _fit_cli(route_dir, tmp_path / "m.spacp", "--cache", str(route_dir / "spring")) == 2
    assert sorted(p.name for p in (route_dir / "spring").iterdir()) == before


def test_fit_removes_a_cache_folder_it_created_and_only_its_entries_of_another(route_dir,
                                                                           tmp_path):
    created = tmp_path / "new-cache"
    assert _fit_cli(route_dir, tmp_path / "m.spacp", "--cache", str(created)) == 0
    assert not created.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _fit_cli(route_dir, tmp_path / "m2.spacp", "--cache", str(empty)) == 0
    assert empty.is_dir() and not any(empty.iterdir())  # the user's folder stays
    kept = tmp_path / "kept"
    assert _fit_cli(route_dir, tmp_path / "m3.spacp", "--cache", str(kept), "--keep-cache") == 0
    assert (kept / ".spacp-cache.json").is_file() and (kept / "joblib").is_dir()
    # the kept cache is spacp's: a later run reuses it, then cleans it
    assert _fit_cli(route_dir, tmp_path / "m4.spacp", "--cache", str(kept)) == 0
    assert not kept.exists()


def test_release_leaves_what_the_user_added_to_a_cache(tmp_path):
    from spacp._io import claim_cache_folder, release_cache_folder

    cache = claim_cache_folder(tmp_path / "c")
    (cache / "joblib").mkdir()
    (cache / "mine.txt").write_text("x")
    release_cache_folder(cache)
    assert [p.name for p in cache.iterdir()] == ["mine.txt"]


# ------------------------------------------------------ 3. kernels and fitted shapes
def test_seqslam_refuses_features_it_was_not_fitted_for():
    S, W = _frames(30), _frames(30, seed=1)
    s = SeqSLAM(ds=4).fit(S)
    expected = s.difference_matrix(W)
    s.set_params(image_size=(16, 32))
    for call in (s.difference_matrix, s.enhanced_matrix, s.predict):
        with pytest.raises(ValueError, match=r"image_size=\(16, 32\).*fitted with"):
            call(W)
    s.set_params(image_size=(32, 64))
    np.testing.assert_array_equal(s.difference_matrix(W), expected)
    with pytest.raises(ValueError, match=r"shape \(5, 3\).*\(n_query, 2048\)"):
        s.match(np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"shape \(5, 4096\)"):
        s.match(np.zeros((5, 4096), np.uint8))
    with pytest.raises(ValueError, match="outside the range"):
        s.match(np.full((30, 2048), 300, np.uint16))
    with pytest.raises(ValueError, match="dtype"):
        s.match(np.zeros((30, 2048), complex))


def test_brief_gist_and_fabmap_refuse_foreign_features():
    db = [im for im in _frames(6, (60, 80))]
    bg = BriefGist().fit(db)
    with pytest.raises(ValueError, match=r"shape \(2, 10\)"):
        bg.match(np.zeros((2, 10), np.uint8))
    with pytest.raises(ValueError, match="dtype"):
        bg.match(np.zeros((2, 96)))
    bg.set_params(n_tiles=2)
    with pytest.raises(ValueError, match="n_tiles=2 but the database was fitted with n_tiles=1"):
        bg.predict(db)
    fm = FabMap(n_words=16, random_state=0).fit(db)
    with pytest.raises(ValueError, match="shape"):
        fm.match(np.zeros((2, fm.database_features_.shape[1] + 1), bool))


def test_paint_refuses_patches_of_the_wrong_shape():
    seg = Segmentation.from_labels(np.zeros((2, 4)), np.array([[0, 0, 1, 1]] * 2))
    with pytest.raises(ValueError, match=r"\(n_segments, P, P, 3\)"):
        paint(seg, np.zeros((2, 4, 4), np.float32))
    with pytest.raises(ValueError, match="3 patches for 2 superpixels"):
        paint(seg, np.zeros((3, 4, 4, 3), np.float32))


# ------------------------------------------------- 4, 5, 8. prediction folders
def test_predict_refuses_another_models_outputs_and_overwrite_replaces(route_dir, models,
                                                                      tmp_path, capsys):
    a, b = models
    out = tmp_path / "pred"
    assert main(["predict", str(a), str(route_dir / "spring"), str(out), "--quiet"]) == 0
    made_by_a = decode_image(out / "000.png")[0]
    capsys.readouterr()
    assert main(["predict", str(b), str(route_dir / "spring"), str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "another model" in err and "--overwrite" in err
    np.testing.assert_array_equal(decode_image(out / "000.png")[0], made_by_a)
    # the same model resumes (keeps everything)
    assert main(["predict", str(a), str(route_dir / "spring"), str(out), "--quiet"]) == 0
    assert "predicted 0 images" in capsys.readouterr().out
    # a different mass is a different prediction
    assert main(["predict", str(a), str(route_dir / "spring"), str(out), "--mass", "wta",
                 "--quiet"]) == 2
    assert main(["predict", str(b), str(route_dir / "spring"), str(out), "--quiet",
                 "--overwrite"]) == 0
    assert "predicted 10 images" in capsys.readouterr().out
    ref = tmp_path / "ref"
    assert main(["predict", str(b), str(route_dir / "spring"), str(ref), "--quiet"]) == 0
    for name in ("000.png", "009.png"):
        np.testing.assert_array_equal(decode_image(out / name)[0], decode_image(ref / name)[0])
    manifest = json.loads((out / ".spacp-predictions.json").read_text())
    assert set(manifest["outputs"]) == {f"{i:03d}.png" for i in range(10)}


def test_predict_refuses_files_it_did_not_make(route_dir, models, tmp_path, capsys):
    a, _ = models
    out = tmp_path / "pred"
    out.mkdir()
    write_image(out / "003.png", np.zeros((40, 72, 3), np.uint8))
    assert main(["predict", str(a), str(route_dir / "spring"), str(out), "--quiet"]) == 2
    assert "not predicted by spacp" in capsys.readouterr().err
    assert not decode_image(out / "003.png")[0].any()


def test_evaluate_does_not_report_another_models_predictions(route_dir, models, tmp_path,
                                                             capsys):
    a, b = models
    out = tmp_path / "eval.json"
    common = ["evaluate", "--database", str(route_dir / "winter"), "--queries",
              str(route_dir / "spring"), "--matcher", "brief-gist", "--quiet"]
    assert main(common + ["--model", str(a), "--out", str(out)]) == 0
    assert main(common + ["--model", str(b), "--out", str(out)]) == 2
    assert "another model" in capsys.readouterr().err
    assert main(common + ["--model", str(b), "--out", str(out), "--overwrite"]) == 0
    result = json.loads(out.read_text())
    from spacp._prediction_folder import file_sha256

    assert result["model_sha256"] == file_sha256(b)
    # the database folder as the predictions: refused, not matched against itself
    assert main(common + ["--model", str(a), "--predictions", str(route_dir / "winter")]) == 2
    other = tmp_path / "copy"
    for p in (route_dir / "winter").iterdir():
        (other / p.name).parent.mkdir(exist_ok=True)
        (other / p.name).write_bytes(p.read_bytes())
    assert main(common + ["--model", str(a), "--predictions", str(other)]) == 2
    assert "not predicted by spacp" in capsys.readouterr().err


def test_two_inputs_with_one_stem_are_refused(route_dir, models, tmp_path, capsys):
    a, _ = models
    src = tmp_path / "src"
    src.mkdir()
    im = decode_image(route_dir / "spring" / "000.png")[0]
    write_image(src / "00017.png", im)
    write_image(src / "00017.jpg", im)
    assert main(["predict", str(a), str(src), str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "00017.png" in err and "00017.jpg" in err
    assert not (tmp_path / "out").exists()


def test_predict_deletes_only_its_own_temporaries(route_dir, models, tmp_path):
    a, _ = models
    out = tmp_path / "pred"
    out.mkdir()
    (out / ".notes.tmp").write_text("mine")
    (out / ".spacp-tmp-abcd1234-000.png.tmp").write_bytes(b"half")  # a killed run's
    assert main(["predict", str(a), str(route_dir / "spring"), str(out), "--quiet"]) == 0
    assert (out / ".notes.tmp").read_text() == "mine"
    assert not (out / ".spacp-tmp-abcd1234-000.png.tmp").exists()


# ------------------------------------------------------- 6, 7. mass and n_words
@pytest.fixture(scope="module")
def fitted():
    X = [(RNG.random((30, 40, 3)) * 255).astype(np.uint8) for _ in range(3)]
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=20, vocabulary__n_words=8)
    return acp.fit(X, [255 - x for x in X]), X


@pytest.mark.parametrize("mass", [1e-12, 1e-13, 1e-300, 5e-324])
def test_the_smallest_mass_keeps_the_best_translation(fitted, mass):
    acp, X = fitted
    wta = acp.set_params(dictionary__mass="wta").predict(X[0])
    tiny = acp.set_params(dictionary__mass=mass).predict(X[0])
    acp.set_params(dictionary__mass=1.0)
    assert tiny.any()
    np.testing.assert_array_equal(tiny, wta)


@pytest.mark.parametrize("n_words", [2, 3, 4, 5])
def test_few_words_at_depth_four_are_honoured(n_words):
    X = np.random.default_rng(0).random((400, 6)).astype(np.float32)
    voc = HierarchicalVocabulary(n_words=n_words, depth=4, random_state=0).fit(X)
    assert voc.n_words_ == n_words
    assert set(voc.predict(X).tolist()) == set(range(n_words))


def test_cli_n_words_four_gives_four_words(route_dir, tmp_path, capsys):
    assert main(["fit", "--source", str(route_dir / "spring"), "--target",
                 str(route_dir / "winter"), "-o", str(tmp_path / "m.spacp"),
                 "--n-superpixels", "30", "--n-words", "4", "--quiet"]) == 0
    assert "4 source and 4 target words" in capsys.readouterr().out


# ----------------------------------------------------------- 9. silent nonsense
def test_score_needs_aligned_pairs(fitted):
    acp, X = fitted
    with pytest.raises(ValueError, match="X has 3 images but y has 1"):
        acp.score(X, X[:1])
    with pytest.raises(ValueError, match=r"pair 1: X\[1\] is 40x30 but y\[1\] is 20x10"):
        acp.score(X[:2], [X[0], X[1][:10, :20]])


@pytest.mark.parametrize("kwargs, match", [
    ({"tolerance": float("nan")}, "tolerance must be a finite number"),
    ({"hard_tolerance": -1}, "hard_tolerance must be"),
    ({"tolerance": True}, "tolerance must be"),
])
def test_precision_recall_tolerances(kwargs, match):
    with pytest.raises(ValueError, match=match):
        precision_recall(np.eye(4), **kwargs)


def test_precision_recall_refuses_complex_and_empty_scores():
    with pytest.raises(ValueError, match="real numbers.*complex"):
        precision_recall(np.eye(3) * (1 + 2j))
    with pytest.raises(ValueError, match="real numbers"):
        precision_recall(np.array([0.5 + 1j, 0.2]), np.array([0, 1]))
    for empty in (np.zeros((0, 5)), np.zeros((3, 0))):
        with pytest.raises(ValueError, match="empty"):
            precision_recall(empty)
    with pytest.raises(ValueError, match="empty"):
        precision_recall(np.zeros(0), np.zeros(0, int))
    with pytest.raises(ValueError, match="integer database indices"):
        precision_recall(np.array([0.5, 0.2]), np.array([0.7, 1.9]))


def test_translate_refuses_fractional_words(fitted):
    acp, _ = fitted
    d = acp.dictionary_
    with pytest.raises(ValueError, match="integer word indices"):
        d.translate([0.7, 1.9])
    np.testing.assert_array_equal(d.translate([0.0, 1.0]).toarray(), d.translate([0, 1]).toarray())


@pytest.mark.parametrize("bad", [2, -1, 0.5])
def test_chow_liu_tree_needs_binary_observations(bad):
    Z = (np.random.default_rng(0).random((20, 4)) < 0.5).astype(float)
    Z[3, 2] = bad
    with pytest.raises(ValueError, match=f"binary observations.*{bad}"):
        ChowLiuTree().fit(Z)
    ChowLiuTree().fit(Z != 0)  # bool is fine


# ---------------------------------------------------- 10. SeqSLAM that cannot match
def test_seqslam_settings_that_cannot_match_fail_or_warn():
    S = _frames(12)
    with pytest.warns(UserWarning, match="ds=20 needs trajectories over 21 queries"):
        m = SeqSLAM(ds=20).fit(S).predict(S)
    assert (m.index == -1).all() and m.n_candidates == 0
    with pytest.raises(ValueError, match="at least 2 frames"):
        SeqSLAM(ds=2).fit(S[:1])
    with pytest.raises(InvalidParameterError, match="contrast_window"):
        SeqSLAM(contrast_window=1).fit(S)
    with pytest.raises(ValueError, match="match_window=12 excludes 13 frames"):
        SeqSLAM(ds=4, match_window=12).fit(S).predict(S)
    # 9 scoring starts and a window of 9: the query whose best is the middle start has no
    # second best (it scored ratio 0, the most confident, before stop 50): no match
    with pytest.warns(UserWarning, match="1 query has no second best.*match_window < 8"):
        m = SeqSLAM(ds=4, match_window=8).fit(S).predict(S)
    assert m.n_candidates == 7
    m = SeqSLAM(ds=4, match_window=7).fit(S).predict(S)  # below the bound: every query
    assert m.n_candidates == 8


# ------------------------------------------------ 11. the command line and the OS
def test_cli_file_system_errors_name_the_path(route_dir, models, tmp_path, capsys):
    a, _ = models
    src = str(route_dir / "spring")
    assert main(["predict", str(a), src, str(a), "--quiet"]) == 2
    assert f"OUT_DIR {a} is a file" in capsys.readouterr().err
    assert main(["predict", str(a), src, str(a / "sub"), "--quiet"]) == 2
    assert f"{a} is a file, not a folder" in capsys.readouterr().err
    assert _fit_cli(route_dir, a / "x.spacp") == 2
    assert f"{a} is a file, not a folder" in capsys.readouterr().err
    folder = tmp_path / "existing"
    folder.mkdir()
    assert main(["evaluate", "--database", str(route_dir / "winter"), "--queries", src,
                 "--matcher", "brief-gist", "--out", str(folder), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{folder} is a folder" in err and ".tmp" not in err
    png = route_dir / "spring" / "000.png"
    assert main(["extract-frames", str(png), str(tmp_path / "frames"), "--quiet"]) == 2
    assert "gave no frames" in capsys.readouterr().err


def test_cli_full_disk_is_a_clear_error_and_the_old_model_survives(route_dir, tmp_path):
    model = tmp_path / "m.spacp"
    model.write_bytes(b"the old model")
    limit = 40 * 1024  # ulimit -f 40

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.run(
        [sys.executable, "-m", "spacp", "fit", "--source", str(route_dir / "spring"),
         "--target", str(route_dir / "winter"), "-o", str(model), "--n-superpixels", "30",
         "--n-words", "16", "--quiet", "--cache", str(tmp_path / "c")],
        preexec_fn=small_files, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "File too large" in proc.stderr and "run the same command again" in proc.stderr
    assert model.read_bytes() == b"the old model"


# -------------------------------------------- 12. parameters that reached OpenCV
@pytest.mark.parametrize("size", [(0, 0), (-4, 8), (32,), (32, 64, 3), (32.5, 64)])
def test_seqslam_image_size_is_checked(size):
    with pytest.raises(ValueError, match="image_size"):
        SeqSLAM(image_size=size).fit(_frames(12))


def test_brief_gist_sizes_are_checked():
    with pytest.raises(ValueError, match="n_tiles=40 tiles a side, but image 0 is 64x32"):
        BriefGist(n_tiles=40).fit(_frames(3))
    with pytest.raises(InvalidParameterError, match="'size'"):
        BriefGist(size=100000).fit(_frames(3))


def test_patch_size_is_bounded(fitted):
    _, X = fitted
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=10, vocabulary__n_words=4, vocabulary__patch_size=3000)
    with pytest.raises(InvalidParameterError, match="'patch_size'"):
        acp.fit(X, X)


def test_memory_that_is_a_file_is_named(fitted, tmp_path):
    _, X = fitted
    f = tmp_path / "afile"
    f.write_text("x")
    acp = AppearanceChangePredictor(memory=str(f)).set_params(
        segmenter__n_segments=10, vocabulary__n_words=4)
    with pytest.raises(ValueError, match=f"memory='{f}' is a file"):
        acp.fit(X, X)


@pytest.mark.parametrize("make", [
    lambda: AppearanceChangePredictor(n_jobs=0),
    lambda: SeqSLAM(n_jobs=0),
    lambda: HierarchicalVocabulary(n_jobs=0),
    lambda: TranslationDictionary(n_jobs=0),
])
def test_n_jobs_zero_names_the_parameter(make, fitted):
    _, X = fitted
    est = make()
    with pytest.raises(InvalidParameterError, match="'n_jobs'"):
        if isinstance(est, AppearanceChangePredictor):
            est.fit(X, X)
        elif isinstance(est, SeqSLAM):
            est.fit(_frames(12))
        elif isinstance(est, HierarchicalVocabulary):
            est.fit(np.zeros((10, 3)))
        else:
            est._validate_params()


def test_a_none_stage_and_its_nested_parameter_in_one_call():
    acp = AppearanceChangePredictor().set_params(dictionary=None, dictionary__mass="wta")
    assert acp.dictionary.mass == "wta"
    assert acp.get_params()["dictionary__mass"] == "wta"


# -------------------------------------------------------- 13. misleading messages
def test_float_pixel_just_above_one_is_shown_exactly(fitted):
    acp, X = fitted
    f = (X[0] / 255.0).astype(np.float32)
    f[0, 0, 0] = np.float32(1.0000001)
    with pytest.raises(ValueError, match=r"values in \[0, 1\.00000011920928"):
        acp.predict(f)


def test_big_endian_images_are_accepted(fitted):
    acp, X = fitted
    native = X[0].astype(np.uint16) * 257
    big = native.astype(">u2")
    np.testing.assert_array_equal(acp.predict(big), acp.predict(native))


def test_huge_finite_descriptors_are_not_called_nan():
    X = np.random.default_rng(0).random((50, 4))
    X[1:] *= 1e30
    with pytest.raises(ValueError, match=r"values up to 9\.\d+e\+29.*float32"):
        HierarchicalVocabulary(n_words=4, depth=2).fit(X)


def test_cli_image_errors_name_the_file(models, tmp_path, capsys):
    a, _ = models
    src = tmp_path / "src"
    write_image(src / "tiny.png", np.zeros((1, 1, 3), np.uint8))
    assert main(["predict", str(a), str(src), str(tmp_path / "out"), "--quiet"]) == 2
    assert "tiny.png" in capsys.readouterr().err


def test_evaluate_help_shows_a_single_percent_sign():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["evaluate"]
    text = sub.format_help()
    assert "100% precision" in text and "%%" not in text


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_get_the_mode_the_umask_gives(tmp_path, umask):
    """mkstemp makes 0600 files; what spacp writes gets an ordinary file's mode."""
    from spacp._io import write_bytes_atomic

    old = os.umask(umask)
    try:
        write_bytes_atomic(tmp_path / "a.json", b"{}")
        write_image(tmp_path / "b.png", np.zeros((4, 4, 3), np.uint8))
    finally:
        os.umask(old)
    for name in ("a.json", "b.png"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~umask
