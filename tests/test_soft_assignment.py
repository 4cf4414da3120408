"""``AppearanceChangePredictor(n_neighbors=k)``: every superpixel painted with the
kernel-weighted mix of what its ``k`` nearest words paint (docs/sp_acp.md, "Soft
assignment"), and ``HierarchicalVocabulary.kneighbors``, the exact search it uses."""

import numpy as np
import pytest
import test_aligned_painting as _aligned
from joblib import Memory
from sklearn.base import clone
from sklearn.utils._param_validation import InvalidParameterError

import spacp
from spacp import AppearanceChangePredictor, HierarchicalVocabulary
from spacp._image_features import _features
from spacp._pixels import from_float
from spacp.predictor import soft_weights
from spacp.synthesis import paint

from helpers import with_params

P = _aligned.P
route, two = _aligned.route, _aligned.two  # fixtures


# ------------------------------------------------------------------------- kneighbors
def _brute(X, C, k):
    """The k nearest rows of C of every row of X, by a full sort of every distance."""
    d = np.sqrt(((np.asarray(X, np.float64)[:, None, :] - np.asarray(C, np.float64)[None]) ** 2)
                .sum(axis=2))
    order = np.argsort(d, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(d, order, axis=1), order


@pytest.mark.parametrize("k", [1, 4, 81])
def test_kneighbors_is_the_exact_search_of_every_word(k):
    rng = np.random.default_rng(0)
    X = rng.random((700, 12)).astype(np.float32)  # more rows than one block of the search
    voc = HierarchicalVocabulary(n_words=81, depth=2, random_state=0).fit(X)
    dist, words = voc.kneighbors(X, n_neighbors=k)
    ref_d, ref_w = _brute(X, voc.cluster_centers_, k)
    assert words.dtype == np.int32 and dist.shape == words.shape == (700, k)
    np.testing.assert_array_equal(words, ref_w)
    np.testing.assert_allclose(dist, ref_d, rtol=0, atol=1e-12)


def test_kneighbors_breaks_ties_towards_the_lower_word():
    X = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]] * 20, np.float32)
    voc = HierarchicalVocabulary(n_words=4, depth=1, random_state=0).fit(X)
    centre = voc.cluster_centers_.mean(axis=0, keepdims=True)  # as far from all four
    assert voc.kneighbors(centre, n_neighbors=4)[1].tolist() == [[0, 1, 2, 3]]


def test_kneighbors_of_features_splits_by_image_and_the_nearest_can_differ_from_the_descent(
        route, two):
    f = [_features(two.segmenter_, two.descriptor_, Memory(None, verbose=0), im)
         for im in route["summer"][:2]]
    voc = two.vocabulary_source_
    out = voc.kneighbors(f, n_neighbors=3)
    assert [w.shape for _, w in out] == [(x.segmentation.n_segments, 3) for x in f]
    single = voc.kneighbors(f[0], n_neighbors=3)
    np.testing.assert_array_equal(single[1], out[0][1])
    D = np.concatenate([x.descriptors for x in f])
    np.testing.assert_array_equal(np.concatenate([w for _, w in out]),
                                  _brute(D, voc.cluster_centers_, 3)[1])


@pytest.mark.parametrize("bad", [0, 82, 2.5, True, "3", None])
def test_kneighbors_refuses_a_count_it_cannot_give(bad):
    X = np.random.default_rng(1).random((300, 3)).astype(np.float32)
    voc = HierarchicalVocabulary(n_words=81, depth=2, random_state=0).fit(X)
    with pytest.raises(ValueError, match=r"n_neighbors must be an integer in \[1, n_words_=81\]"):
        voc.kneighbors(X, n_neighbors=bad)


def test_kneighbors_checks_its_descriptors():
    X = np.random.default_rng(1).random((300, 3)).astype(np.float32)
    voc = HierarchicalVocabulary(n_words=9, depth=2, random_state=0).fit(X)
    with pytest.raises(ValueError, match="NaN"):
        voc.kneighbors(np.full((2, 3), np.nan), n_neighbors=2)
    with pytest.raises(ValueError, match="3 features"):
        voc.kneighbors(np.zeros((2, 4)), n_neighbors=2)
    with pytest.raises(Exception, match="not fitted"):
        HierarchicalVocabulary().kneighbors(X)


def test_kneighbors_runs_blas_on_the_threads_n_jobs_gives_and_restores_them(monkeypatch):
    from threadpoolctl import threadpool_info

    import spacp.vocabulary as vocabulary

    def blas():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    seen = []
    search = vocabulary._nearest_words
    monkeypatch.setattr(vocabulary, "_nearest_words",
                        lambda *a: (seen.append(blas()), search(*a))[1])
    X = np.random.default_rng(4).random((400, 6)).astype(np.float32)
    voc = HierarchicalVocabulary(n_words=81, depth=2, random_state=0).fit(X)
    before = blas()
    want = voc.kneighbors(X, 4)
    for jobs, threads in [(None, 1), (1, 1), (2, 2)]:
        got = voc.set_params(n_jobs=jobs).kneighbors(X, 4)
        assert seen[-1] == {threads} and blas() == before
        np.testing.assert_array_equal(got[1], want[1])
        np.testing.assert_array_equal(got[0], want[0])


# ---------------------------------------------------------------------------- weights
def test_the_weights_take_their_width_from_the_images_median_nearest_distance():
    d = np.array([[1.0, 2.0, 3.0], [2.0, 2.0, 2.0], [0.0, 0.0, 5.0], [1.0, 1.5, 4.0]])
    w = soft_weights(d)
    h2 = 0.5 * np.median([1.0, 4.0, 0.0, 1.0])  # half the median of d_1^2: 0.5
    np.testing.assert_allclose(w.sum(axis=1), 1)
    assert (np.diff(w[0]) < 0).all()
    np.testing.assert_allclose(w[0, 1] / w[0, 0], np.exp(-(4 - 1) / h2))
    np.testing.assert_allclose(w[3, 1] / w[3, 0], np.exp(-(2.25 - 1) / h2))
    np.testing.assert_allclose(w[1], 1 / 3)  # every distance alike: every word alike
    np.testing.assert_allclose(w[2, :2], 0.5)
    # the scale of the descriptors does not change them
    np.testing.assert_allclose(soft_weights(7.0 * d), w)


def test_where_the_median_nearest_distance_is_0_the_nearest_words_share_the_weight():
    d = np.array([[0.0, 0.0, 1.0], [0.0, 2.0, 3.0], [1.0, 1.0, 2.0]])
    np.testing.assert_array_equal(soft_weights(d), [[0.5, 0.5, 0], [1, 0, 0], [0.5, 0.5, 0]])


# -------------------------------------------------------------------------- predictor
def _reference(acp, image, k):
    """The soft prediction in plain steps, superpixel by superpixel: each member's painting
    table (the translation at the model's mass), every superpixel's k nearest words by a full
    sort, their rows mixed with the kernel written out, painted, averaged, dithered."""
    f = _features(acp.segmenter_, acp.descriptor_, Memory(None, verbose=0), image)
    mass = acp.dictionary_.effective_mass(acp._mass())
    paintings = []
    for src, dst, d in acp._members():
        flat = dst.word_patches_.reshape(len(dst.word_patches_), -1).astype(np.float64)
        table = np.asarray(d.translation_matrix(mass) @ flat, np.float32).reshape(
            (-1,) + dst.word_patches_.shape[1:])
        dist, words = _brute(f.descriptors, src.cluster_centers_, k)
        h2 = 0.5 * np.median(dist[:, 0] ** 2)
        patches = np.empty((len(words),) + table.shape[1:], np.float32)
        for i in range(len(words)):
            d2 = dist[i] ** 2
            w = np.exp(-(d2 - d2[0]) / h2)
            w = (w / w.sum()).astype(np.float32)
            patches[i] = sum(w[j] * table[words[i, j]] for j in range(k))
        paintings.append(paint(f.segmentation, patches))
    mean = sum(paintings[1:], paintings[0]) / np.float32(len(paintings))
    return from_float(mean, like=image, dither=acp.dither)


@pytest.mark.parametrize("k", [2, 5])
def test_a_soft_prediction_is_the_kernel_mix_of_the_nearest_words_paintings(route, two, k):
    acp = with_params(two, n_neighbors=k)
    queries = list(route["summer"][:2])
    for image, got in zip(queries, acp.predict(queries)):
        ref = _reference(acp, image, k)
        # the mix sums in another order than the reference's: a level at the most
        assert np.abs(got.astype(int) - ref).max() <= 1
        assert np.mean(got != ref) < 0.01
    floats = [im.astype(np.float32) / 255 for im in queries]
    for image, got in zip(floats, acp.predict(floats)):  # no dither: the floats themselves
        np.testing.assert_allclose(got, _reference(acp, image, k), atol=2e-6)


def test_one_neighbour_is_the_papers_prediction_and_more_change_it(route, two):
    queries = list(route["summer"][:3])
    hard = two.predict(queries)
    np.testing.assert_array_equal(with_params(two, n_neighbors=1).predict(queries), hard)
    soft = with_params(two, n_neighbors=4).predict(queries)
    assert any(np.any(a != b) for a, b in zip(soft, hard))


def test_the_mix_is_every_superpixels_weighted_sum_of_its_words_rows():
    import spacp.predictor as predictor

    rng = np.random.default_rng(3)
    for shape in [(50, 4, 4, 3), (50, 4, 4), (50,)]:
        table = rng.random(shape, dtype=np.float32)
        words = np.array([rng.permutation(50)[:5] for _ in range(70)])
        distances = np.sort(rng.random((70, 5)), axis=1)
        w = soft_weights(distances)
        ref = np.array([sum(w[i, j] * table[words[i, j]].astype(np.float64) for j in range(5))
                        for i in range(70)])
        got = predictor._soft_mix(table, distances, words)
        assert got.dtype == np.float32 and got.shape == (70,) + shape[1:]
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6)
    assert predictor._soft_mix(table, np.empty((0, 5)), np.empty((0, 5), int)).shape == (0,)


def test_soft_word_images_are_the_soft_prediction_at_source_share_1(route, two):
    acp = with_params(two, n_neighbors=3, source_share=1.0)
    queries = list(route["summer"][:2])
    for a, b in zip(acp.predict(queries), acp.word_images(queries)):
        np.testing.assert_array_equal(a, b)


def test_n_neighbors_is_read_at_prediction_time_and_kept_by_clone_save_and_inverse(
        route, two, tmp_path):
    acp = with_params(two, n_neighbors=1)
    image = route["summer"][0]
    hard = acp.predict(image)
    acp.set_params(n_neighbors=3)
    soft = acp.predict(image)
    assert np.any(soft != hard)
    assert clone(acp).get_params()["n_neighbors"] == 3
    assert acp.inverse().n_neighbors == 3
    spacp.save(acp, tmp_path / "m.spacp")
    back = spacp.load(tmp_path / "m.spacp")
    assert back.n_neighbors == 3
    np.testing.assert_array_equal(back.predict(image), soft)
    assert two.n_neighbors == 1  # the fixture untouched


@pytest.mark.parametrize("bad", [0, 65, 2.5, True, "3", None])
def test_a_bad_n_neighbors_is_refused_by_fit_and_by_predict(route, two, bad):
    with pytest.raises(InvalidParameterError, match="n_neighbors"):
        AppearanceChangePredictor(n_neighbors=bad).fit(route["summer"][:2], route["winter"][:2])
    with pytest.raises(InvalidParameterError, match="n_neighbors"):
        with_params(two, n_neighbors=1).set_params(n_neighbors=bad).predict(route["summer"][0])


def test_more_neighbours_than_a_members_words_mixes_all_of_them(route, two):
    n = two.vocabulary_source_.n_words_
    assert all(m[0].n_words_ == n for m in two._members())
    queries = list(route["summer"][:2])
    every = with_params(two, n_neighbors=n).predict(queries)
    for got in (with_params(two, n_neighbors=n + 1).predict(queries),
                with_params(two, n_neighbors=64).predict(queries)):
        for a, b in zip(got, every):
            np.testing.assert_array_equal(a, b)
    # and that is the kernel mix of every word, written out
    for image, got in zip(queries, every):
        assert np.abs(got.astype(int) - _reference(with_params(two, n_neighbors=n), image, n)).max() <= 1


def test_a_vocabulary_without_kneighbors_is_refused_by_a_soft_prediction(route):
    class Descent(HierarchicalVocabulary):
        kneighbors = None  # a vocabulary of your own, searching by its tree only

    acp = _aligned._acp(vocabulary=Descent(n_words=8, patch_size=P)).fit(
        list(route["summer"]), list(route["winter"]))
    acp.predict(route["summer"][0])  # the descent: fine
    with pytest.raises(ValueError, match="has no kneighbors method; use n_neighbors=1"):
        acp.set_params(n_neighbors=2).predict(route["summer"][0])


def test_a_predictions_folder_of_another_n_neighbors_is_refused(route, two, tmp_path):
    from spacp._io import write_image
    from spacp._prediction_folder import predict_folder

    src = tmp_path / "in"
    src.mkdir()
    for i, im in enumerate(route["summer"][:2]):
        write_image(src / f"{i}.png", im)
    model = tmp_path / "m.spacp"
    spacp.save(with_params(two, n_neighbors=1), model)
    out = tmp_path / "out"
    predict_folder(spacp.load(model), model, src, out, quiet=True)
    soft = spacp.load(model).set_params(n_neighbors=3)
    with pytest.raises(ValueError, match="source share or n_neighbors"):
        predict_folder(soft, model, src, out, quiet=True)
    assert predict_folder(spacp.load(model), model, src, out, quiet=True)[:2] == (0, 2)


def test_a_model_file_from_before_the_parameter_predicts_with_the_descent(route, two, tmp_path):
    from test_model_format import tampered

    path = spacp.save(with_params(two, n_neighbors=1), tmp_path / "m.spacp")

    def drop(manifest, arrays):
        manifest["model"]["params"].pop("n_neighbors")

    old = spacp.load(tampered(path, tmp_path / "old.spacp", drop))
    assert old.n_neighbors == 1
    np.testing.assert_array_equal(old.predict(route["summer"][0]), two.predict(route["summer"][0]))


@pytest.mark.parametrize("bad", [0, 65, 2.5, True])
def test_a_model_file_with_a_bad_count_is_refused_naming_it(two, tmp_path, bad):
    from test_model_format import tampered

    path = spacp.save(with_params(two, n_neighbors=1), tmp_path / "m.spacp")

    def put(manifest, arrays):
        manifest["model"]["params"]["n_neighbors"] = bad

    with pytest.raises(ValueError, match="n_neighbors"):
        spacp.load(tampered(path, tmp_path / "bad.spacp", put))
    with pytest.raises(ValueError, match="n_neighbors"):
        spacp.save(with_params(two, n_neighbors=1).set_params(n_neighbors=bad),
                   tmp_path / "never.spacp")
    assert not (tmp_path / "never.spacp").exists()


@pytest.mark.parametrize("bad", [65, "3", 2.5])
def test_a_refused_n_neighbors_leaves_no_predictions_folder_and_keeps_a_folders_manifest(
        route, two, tmp_path, bad):
    """Before: ``predict_folder`` (``spacp predict``, ``evaluate``, ``map``) checked
    ``n_neighbors`` only inside the first batch, after it had made the folder and written a
    manifest of pending entries under its own identity (``int("3")``, ``int(2.5)``): the
    refused run left a folder behind, or rewrote a folder's manifest."""
    from spacp._io import write_image
    from spacp._prediction_folder import predict_folder

    src = tmp_path / "in"
    src.mkdir()
    for i, im in enumerate(route["summer"][:2]):
        write_image(src / f"{i}.png", im)
    model = tmp_path / "m.spacp"
    spacp.save(with_params(two, n_neighbors=1), model)
    refused = spacp.load(model)
    refused.n_neighbors = bad
    with pytest.raises(ValueError, match="n_neighbors"):
        predict_folder(refused, model, src, tmp_path / "new", quiet=True)
    assert not (tmp_path / "new").exists()
    out = tmp_path / "out"
    predict_folder(spacp.load(model), model, src, out, quiet=True)
    manifest = (out / ".spacp-predictions.json").read_text()
    with pytest.raises(ValueError, match="n_neighbors"):
        predict_folder(refused, model, src, out, quiet=True, overwrite=True)
    assert (out / ".spacp-predictions.json").read_text() == manifest


@pytest.mark.parametrize("k", [1, 9, 40])
def test_the_float32_screen_gives_the_exact_searchs_answer_bit_for_bit(k):
    """The screened search against the float64 one it falls back on, on descriptors far
    from every word, next to one (within float32 rounding of it: near-ties the screen
    cannot order) and on copies of words (exact ties)."""
    from spacp.vocabulary import _nearest_words, _nearest_words_exact

    rng = np.random.default_rng(3)
    C = rng.random((600, 40)).astype(np.float32)
    X = np.concatenate([
        rng.random((300, 40)),
        C[rng.integers(0, 600, 300)] + 1e-6 * rng.standard_normal((300, 40)),
        np.repeat(C[:4], 5, axis=0),
        (C[:50] + C[50:100]) / 2,  # halfway between two words: a tie in exact arithmetic
    ]).astype(np.float32)
    C[100:110] = C[110:120]  # words that are copies of others
    got, want = _nearest_words(X, C, k), _nearest_words_exact(X, C, k)
    np.testing.assert_array_equal(got[1], want[1])
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], _brute(X, C, k)[1])


# ----------------------------------------------------------------------- command line
def test_the_command_line_takes_the_count_and_predict_overrides_it(cli_route, cli_model,
                                                                  tmp_path, capsys):
    import json

    from spacp.cli import _predictor_params, build_parser, main
    from spacp.datasets import load_sequence

    parser = build_parser()
    for command in _aligned.PREDICTOR_COMMANDS:
        args = parser.parse_args(command + ["--neighbors", "9"])
        assert _predictor_params(args) == {"n_neighbors": 9}, command
        assert "n_neighbors" not in _predictor_params(parser.parse_args(command))
        for bad in ("0", "65", "2.5", "nine"):
            with pytest.raises(SystemExit):
                parser.parse_args(command + ["--neighbors", bad])
    capsys.readouterr()
    out = tmp_path / "soft.spacp"
    assert main(["fit", "--source", str(cli_route / "spring"), "--target",
                 str(cli_route / "winter"), "-o", str(out), "--n-superpixels", "60",
                 "--n-words", "16", "--neighbors", "3", "--quiet"]) == 0
    assert spacp.load(out).n_neighbors == 3
    # spacp predict --neighbors overrides the model's; the folder records the count
    spring = load_sequence(cli_route / "spring")
    expected = spacp.load(cli_model).set_params(n_neighbors=4).predict(spring[:2])
    folder = tmp_path / "pred"
    args = ["predict", str(cli_model), str(cli_route / "spring"), str(folder), "--quiet"]
    assert main(args + ["--neighbors", "4"]) == 0
    for a, b in zip(load_sequence(folder)[:2], expected):
        np.testing.assert_array_equal(a, b)
    manifest = folder / ".spacp-predictions.json"
    assert json.loads(manifest.read_text())["n_neighbors"] == 4
    assert main(args + ["--neighbors", "4"]) == 0
    assert "(24 already there" in capsys.readouterr().out
    assert main(args) == 2  # the model's own descent did not make them: refused
    assert "source share or n_neighbors" in capsys.readouterr().err
    assert main(args + ["--neighbors", "17"]) == 2  # another count, though the model's 16
    assert "source share or n_neighbors" in capsys.readouterr().err  # words are all it mixes
    assert json.loads(manifest.read_text())["n_neighbors"] == 4  # left as it was
