import pytest

from helpers import shared_data_dir as _shared_data


@pytest.fixture(scope="session")
def shared_data():
    """The folder of real data sets, or skip the test."""
    path = _shared_data()
    if path is None:
        pytest.skip("real data not found: set SPACP_DATA or put shared/data beside the repo")
    return path


@pytest.fixture(scope="session")
def nordland_small(shared_data):
    path = shared_data / "nordland_64x32"
    if not path.is_dir():
        pytest.skip(f"{path} not found")
    from spacp.datasets import load_nordland

    return load_nordland("nordland_64x32", data_home=shared_data)


@pytest.fixture(scope="session")
def nordland_large(shared_data):
    path = shared_data / "nordland_854x480"
    if not path.is_dir():
        pytest.skip(f"{path} not found")
    from spacp.datasets import load_nordland

    return load_nordland("nordland_854x480", data_home=shared_data)


@pytest.fixture(scope="session")
def small_route():
    """A short built-in route at a small size, shared by many tests (read-only)."""
    from spacp.datasets import make_route

    return make_route(n_frames=60, image_size=(60, 107), random_state=0)


@pytest.fixture(scope="session")
def tiny_pairs():
    """Ten aligned pairs of a 40x71 built-in route, for fits of a few seconds (read-only)."""
    from spacp.datasets import make_route

    route = make_route(n_frames=12, image_size=(40, 71), random_state=0)
    return list(route["summer"][:10]), list(route["winter"][:10])


@pytest.fixture(scope="session")
def cli_route(tmp_path_factory):
    """A route folder written by ``spacp route`` (24 frames of 85x48, spring and winter),
    shared by the command-line tests (read-only: write outputs elsewhere)."""
    from spacp.cli import main

    root = tmp_path_factory.mktemp("cli_route")
    assert main(["route", "--out", str(root), "--n-frames", "24", "--size", "85x48",
                 "--conditions", "spring", "winter", "--quiet"]) == 0
    return root


@pytest.fixture(scope="session")
def cli_model(cli_route, tmp_path_factory):
    """A model file ``spacp fit`` wrote from :func:`cli_route` (spring -> winter, 60
    superpixels, 16 words), in a folder of its own (read-only)."""
    from spacp.cli import main

    path = tmp_path_factory.mktemp("cli_model") / "m.spacp"
    assert main(["fit", "--source", str(cli_route / "spring"), "--target",
                 str(cli_route / "winter"), "-o", str(path), "--n-superpixels", "60",
                 "--n-words", "16", "--quiet"]) == 0
    return path


@pytest.fixture(scope="module")
def model(cli_model):
    """:func:`cli_model` loaded, once a test module (a module may write into its arrays)."""
    import spacp

    return spacp.load(cli_model)


@pytest.fixture(scope="session")
def small_model_file(tmp_path_factory):
    """A small fitted predictor's model file (one member, 16 words of 8x8 patches) and a
    frame of its route, ``(path, frame)`` (read-only: copy the file to change it)."""
    import spacp
    from spacp.datasets import make_route

    r = make_route(n_frames=8, image_size=(48, 85), conditions=("summer", "winter"),
                   random_state=0)
    acp = spacp.AppearanceChangePredictor(random_state=0, n_vocabularies=1).set_params(
        segmenter__n_segments=40, vocabulary__n_words=16, vocabulary__depth=2,
        vocabulary__patch_size=8).fit(r["summer"], r["winter"])
    path = tmp_path_factory.mktemp("small_model") / "ok.spacp"
    spacp.save(acp, path)
    return path, r["summer"][0]
