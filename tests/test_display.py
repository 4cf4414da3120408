"""Rich display for notebooks: valid PNG and HTML, computed only when displayed, and
progress that fits where it runs."""

import io
import subprocess
import sys
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

from spacp import AppearanceChangePredictor, SuperpixelSegmenter
from spacp.datasets import make_route
from spacp.place_recognition import Matches


@pytest.fixture(scope="module")
def route():
    return make_route(n_frames=12, image_size=(32, 64), conditions=("summer", "winter"),
                      random_state=0)


def _png(data, min_shape):
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[0] >= min_shape[0] and image.shape[1] >= min_shape[1]
    return image


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.open, self.seen = [], []

    def handle_starttag(self, tag, attrs):
        self.seen.append(tag)
        if tag not in ("img", "br"):
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open.pop() == tag, f"unbalanced </{tag}>"


def _html(text):
    parser = _Tags()
    parser.feed(text)
    parser.close()
    assert not parser.open, f"unclosed {parser.open}"
    return parser.seen


def test_segmentation_and_word_map_pictures(route):
    from spacp.vocabulary import WordMap

    seg = SuperpixelSegmenter(n_segments=30).transform(route["summer"][0])
    image = _png(seg._repr_png_(), (160, 320))  # a 32x64 frame enlarged five times
    assert image.shape[:2] == (160, 320)
    # the boundaries are drawn (yellow, RGB 255, 220, 0: BGR 0, 220, 255)
    assert (np.all(image == (0, 220, 255), axis=-1)).sum() > 500
    words = WordMap(seg, np.arange(seg.n_segments) % 5, 5)
    picture = _png(words._repr_png_(), (160, 320))
    assert len(np.unique(picture.reshape(-1, 3), axis=0)) >= 5  # a colour a word, and edges


def test_dataset_and_sequence_pictures(route):
    grid = _png(route._repr_png_(), (4 * 160, 2 * 320))  # 4 places x 2 conditions
    strip = _png(route["winter"]._repr_png_(), (160, 4 * 320))
    assert grid.shape[0] > strip.shape[0]


def test_matches_and_result_table_html(route):
    from spacp.experiments import ResultTable
    from spacp.metrics import precision_recall

    m = Matches(np.array([3, -1, 5]), np.array([0.9, np.nan, 0.4]))
    tags = _html(m._repr_html_())
    assert "table" in tags and "3 queries, 2 with a candidate" in m._repr_html_()
    c = precision_recall(np.eye(4))
    t = ResultTable("t", [{"ds": 4, "input": "predicted", "max_f": 0.5},
                          {"ds": 4, "input": "real", "max_f": 0.25}], [c, c])
    text = t._repr_html_()
    assert _html(text).count("tr") == 3 and "0.500" in text
    assert "data:image/png;base64," in text  # the curves, matplotlib being installed
    import base64

    _png(base64.b64decode(text.split("base64,")[1].split('"')[0]), (100, 100))


def test_pictures_are_computed_only_when_displayed(route, monkeypatch):
    import spacp._display as display
    import spacp._sequence
    import spacp.types

    calls = []
    for module in (display, spacp.types, spacp._sequence):  # wherever a picture is encoded
        monkeypatch.setattr(module, "encode_png", lambda *a: calls.append(a) or b"")
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=20, vocabulary__n_words=16).fit(route["summer"], route["winter"])
    seg = acp.segmenter_.transform(route["summer"][0])
    make_route(n_frames=3, image_size=(32, 64), random_state=1)
    assert calls == []
    seg._repr_png_()
    assert len(calls) == 1


def test_pictures_do_not_load_matplotlib(route):
    code = ("import sys, numpy as np; from spacp.datasets import make_route; "
            "from spacp import SuperpixelSegmenter; "
            "r = make_route(n_frames=3, image_size=(32, 64), random_state=0); "
            "r._repr_png_(); SuperpixelSegmenter(n_segments=9).transform(r['summer'][0])._repr_png_(); "
            "assert 'matplotlib' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_progress_in_a_log_is_a_handful_of_lines_and_in_a_terminal_one_line():
    from spacp._progress import Progress

    log = io.StringIO()
    with Progress(1000, "stage", stream=log) as bar:
        for _ in range(1000):
            bar.update()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and len(lines) == 4
    assert [ln.split()[-2] for ln in lines] == ["250/1000", "500/1000", "750/1000", "1000/1000"]

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term = Terminal()
    with Progress(3, "stage", stream=term, interval=0.0) as bar:
        for _ in range(3):
            bar.update()
    assert term.getvalue().count("\r") == 3 and term.getvalue().endswith("\n")
    quiet = io.StringIO()
    with Progress(3, "stage", stream=quiet, enabled=False) as bar:
        bar.update(3)
    assert quiet.getvalue() == ""
