"""examples/tutorial.ipynb, executed in a real Jupyter kernel (nbclient, ipykernel): every
cell must run, the rich displays must show, and progress must be one output a stage."""

import os
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "tutorial.ipynb"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), \
        "outputs are not committed"
    env_dir = tmp_path_factory.mktemp("notebook")
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(env_dir)}})
    client.execute()  # raises CellExecutionError, failing the suite, when a cell fails
    return nb


def _cell(nb, text):
    return next(c for c in nb.cells if c.cell_type == "code" and text in c.source)


def test_every_cell_ran_without_error(executed):
    for cell in executed.cells:
        if cell.cell_type == "code":
            assert not [o for o in cell.outputs if o.output_type == "error"], cell.source


def test_rich_displays_show_pictures_and_tables(executed):
    route = _cell(executed, "route   #")
    assert any("image/png" in o.get("data", {}) for o in route.outputs)
    seg = _cell(executed, "segmentation = acp.segmenter_")
    assert any("image/png" in o.get("data", {}) for o in seg.outputs)
    words = _cell(executed, "acp.vocabulary_source_.transform(features)")
    assert any("image/png" in o.get("data", {}) for o in words.outputs)
    table = _cell(executed, 'ResultTable("SeqSLAM ds=10 on the route"')
    html = "".join(o.get("data", {}).get("text/html", "") for o in table.outputs)
    assert "<table>" in html and "data:image/png;base64," in html
    matches = _cell(executed, "the matches themselves")
    assert any("Matches" in o.get("data", {}).get("text/html", "") for o in matches.outputs)


def test_progress_is_one_output_a_stage(executed):
    fit = _cell(executed, "acp.fit(route")
    progress = [o for o in fit.outputs if o.output_type == "display_data"]
    texts = [o["data"]["text/plain"] for o in progress]
    # each condition described and its vocabulary's levels, then the second pass (words,
    # patches and counts): one output each, updated in place to its end (before: a stderr
    # output for every redraw)
    assert [t.split(":")[0].split(" (")[0] for t in texts] == [
        "describe source", "vocabulary", "describe target", "vocabulary",
        "words, patches and counts"], texts
    assert all(t.split()[-2].split("/")[0] == t.split()[-2].split("/")[1] for t in texts), \
        "every stage's output shows it finished"
    assert not [o for o in fit.outputs if o.output_type == "stream" and "\r" in o.text]


def test_real_frames_section(executed):
    cell = _cell(executed, "data_home")
    text = "".join(o.get("text", "") for o in cell.outputs)
    if os.environ.get("SPACP_DATA"):
        assert any("text/html" in o.get("data", {}) for o in cell.outputs)
    else:
        assert "skipped" in text
