"""fetch_nordland and `spacp fetch nordland`, against a local HTTP server only.

The server (http.server on 127.0.0.1, in a thread) serves copies of the shared frames under
the source repository's names (``datasets/nordland_trimmed/summer/images-00180.png`` is the
shared ``summer/00017.png``), built in tmp_path from $SPACP_DATA/nordland_64x32; without the
shared folder these tests skip. No test reaches the internet.

The whole shared range (1,783 pairs) is fetched and compared byte for byte by default
(about 8 s); `spacp demo --data nordland` fetching and then running on all of it (2-5
2 minutes) only with SPACP_TEST_FULL_FETCH=1.
"""

import hashlib
import os
import shutil
import socket
import threading
import time
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from spacp.cli import main
from spacp.datasets import fetch_nordland, load_nordland
from spacp.datasets._fetch import N_SOURCE_FRAMES, NORDLAND_URL, TABLE_FRAMES, cache_folder, registry, source_name

pooch = pytest.importorskip("pooch")

FRAMES = range(17, 41)  # 24 pairs of the shared range: 48 files


@pytest.fixture(scope="module")
def shared64(shared_data):
    path = shared_data / "nordland_64x32"
    if not path.is_dir():
        pytest.skip(f"{path} not found")
    return path


def _serve_tree(shared64, root, frames):
    """The source repository's layout in ``root`` for ``frames``, copied from the shared
    folder."""
    for season in ("summer", "winter"):
        for k in frames:
            target = root / source_name(season, k)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shared64 / season / f"{k:05d}.png", target)
    return root


class _Handler(SimpleHTTPRequestHandler):
    """Files of the tree; ``server.lie`` paths are cut short after a full Content-Length;
    after ``server.die_after`` requests every connection is dropped without an answer."""

    def log_message(self, *args):
        pass

    def do_GET(self):
        server = self.server
        with server.lock:
            server.requests.append(self.path)
            count = len(server.requests)
        if server.delay:
            time.sleep(server.delay)
        if server.die_after is not None and count > server.die_after:
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)  # the server is gone for this request
            return
        if self.path.lstrip("/") in server.lie:
            data = (Path(self.directory) / self.path.lstrip("/")).read_bytes()
            self.send_response(200)
            self.send_header("Content-Type", "image/png")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data[: len(data) // 2])
            self.wfile.flush()
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        super().do_GET()


class Server:
    def __init__(self, directory, die_after=None, lie=(), delay=0.0):
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(_Handler, directory=str(directory)))
        self.httpd.lock = threading.Lock()
        self.httpd.requests = []
        self.httpd.die_after = die_after
        self.httpd.lie = set(lie)
        self.httpd.delay = delay  # seconds before each answer
        self.httpd.handle_error = lambda *args: None  # a client gone (killed, timed out)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/"

    @property
    def requests(self):
        return list(self.httpd.requests)

    def stop(self):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


@pytest.fixture
def server_factory():
    servers = []

    def make(directory, **kwargs):
        s = Server(directory, **kwargs)
        servers.append(s)
        return s

    yield make
    for s in servers:
        s.stop()


@pytest.fixture
def tree(shared64, tmp_path):
    return _serve_tree(shared64, tmp_path / "served", FRAMES)


def _files(root):
    return sorted(str(p.relative_to(root)) for p in Path(root).rglob("*") if p.is_file())


def _expected_files(frames):
    return sorted(f"nordland_64x32/{s}/{k:05d}.png" for s in ("summer", "winter") for k in frames)


def _sha(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def test_the_registry_shipped_with_spacp_covers_every_frame_and_the_shared_files(shared64):
    table = registry()
    assert len(table) == 7153  # 3,576 frames a season and the source's ground-truth CSV
    for season in ("summer", "winter"):
        assert all(source_name(season, k) in table for k in range(N_SOURCE_FRAMES))
    assert source_name("summer", 17) == "datasets/nordland_trimmed/summer/images-00180.png"
    # the mapping k <-> images-{10(k+1)} is right: shared files hash as the registry says
    for season in ("summer", "winter"):
        for k in (17, 18, 900, 1799):
            assert _sha(shared64 / season / f"{k:05d}.png") == table[source_name(season, k)]
    assert NORDLAND_URL.endswith("/38311ace3bec3f4acec10c684fd81e28d02143fd/")


def test_fetch_a_range_verified_in_spacp_names_that_load_nordland_reads(tree, shared64, tmp_path,
                                                                        server_factory, capsys):
    server = server_factory(tree)
    home = tmp_path / "home"
    folder = fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, retries=0)
    assert folder == home / "nordland_64x32"
    assert _files(home) == _expected_files(FRAMES)  # nothing else: staging folder removed
    for name in _expected_files(FRAMES):
        season, file_name = name.split("/")[1:]
        assert (home / name).read_bytes() == (shared64 / season / file_name).read_bytes()
    assert len(server.requests) == 2 * len(FRAMES)
    assert "/datasets/nordland_trimmed/winter/images-00180.png" in server.requests
    err = capsys.readouterr().err
    assert str(folder) in err and "NRK" in err and "CC BY" in err
    assert f"fetch nordland_64x32: [{'#' * 24}] 48/48" in err  # the progress line
    data = load_nordland(data_home=home)
    assert data.n_frames == len(FRAMES) and data["summer"].names[0] == "00017.png"


def test_offline_once_fetched(tree, tmp_path, server_factory, monkeypatch, capsys):
    server = server_factory(tree)
    home = tmp_path / "home"
    fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, verbose=0)
    before = {name: (home / name).stat().st_mtime_ns for name in _files(home)}
    server.stop()

    def no_network(*args, **kwargs):
        raise AssertionError("fetch_nordland touched the network")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)
    assert fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES) == home / "nordland_64x32"
    assert "all 48 files present and verified" in capsys.readouterr().err
    assert {name: (home / name).stat().st_mtime_ns for name in _files(home)} == before


def _no_partial_files(home, frames, bad_name):
    """Nothing under ``bad_name``, every file under a frame's name verified, no temporary
    file anywhere outside spacp's staging folder."""
    table = registry()
    root = home / "nordland_64x32"
    assert not (root / bad_name).exists()
    assert not list(home.glob(".spacp-fetch-*"))  # no staging folder, no temporaries left
    for path in root.rglob("*"):
        if path.is_file():
            season, k = path.parent.name, int(path.stem)
            assert path.suffix == ".png" and _sha(path) == table[source_name(season, k)]


def test_corrupted_file_names_it_and_leaves_nothing_under_its_name(tree, tmp_path, server_factory):
    bad = tree / source_name("winter", 20)
    data = bytearray(bad.read_bytes())
    data[100] ^= 0xFF
    bad.write_bytes(bytes(data))
    server = server_factory(tree)
    home = tmp_path / "home"
    with pytest.raises(ValueError) as info:
        fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, retries=0, n_jobs=1,
                       verbose=0)
    message = str(info.value)
    assert "winter/00020.png" in message and "images-00210.png" in message
    assert "SHA-256" in message and "resume" in message
    _no_partial_files(home, FRAMES, "winter/00020.png")


def test_truncated_file_is_refused(tree, tmp_path, server_factory):
    bad = tree / source_name("summer", 30)
    bad.write_bytes(bad.read_bytes()[:300])  # a file cut short, served as it is
    server = server_factory(tree)
    home = tmp_path / "home"
    with pytest.raises(ValueError, match=r"summer/00030\.png.*does not match its SHA-256"):
        fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, retries=0,
                       verbose=0)
    _no_partial_files(home, FRAMES, "summer/00030.png")


def test_connection_cut_mid_file_is_refused(tree, tmp_path, server_factory):
    server = server_factory(tree, lie=[source_name("summer", 25)])  # half a file, then EOF
    home = tmp_path / "home"
    with pytest.raises(ConnectionError, match=r"summer/00025\.png .*images-00260\.png failed"):
        fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, retries=0,
                       verbose=0)
    _no_partial_files(home, FRAMES, "summer/00025.png")


def test_server_dying_half_way_then_resumed(tree, tmp_path, server_factory, capsys):
    dying = server_factory(tree, die_after=20)
    home = tmp_path / "home"
    with pytest.raises(ConnectionError) as info:
        fetch_nordland(data_home=home, base_url=dying.url, frames=FRAMES, retries=0)
    assert "run the same command again to resume" in str(info.value)
    kept = [n for n in _files(home) if n.startswith("nordland_64x32/")]
    assert 0 < len(kept) <= 20 and f"{len(kept)} of 48 files are in" in str(info.value)
    _no_partial_files(home, FRAMES, "summer/nothing.png")
    dying.stop()
    capsys.readouterr()

    server = server_factory(tree)
    fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, retries=0)
    assert _files(home) == _expected_files(FRAMES)  # complete, staging folder gone
    assert len(server.requests) == 48 - len(kept)  # only what was missing
    assert f"{len(kept)} already there" in capsys.readouterr().err
    _no_partial_files(home, FRAMES, "summer/nothing.png")


def test_a_foreign_file_under_a_frame_name_is_never_replaced(tree, tmp_path, server_factory):
    server = server_factory(tree)
    home = tmp_path / "home"
    mine = home / "nordland_64x32" / "summer" / "00018.png"
    mine.parent.mkdir(parents=True)
    mine.write_bytes(b"my own file")
    with pytest.raises(ValueError, match=r"1 file\(s\) in .* differ .*00018\.png"):
        fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, verbose=0)
    assert mine.read_bytes() == b"my own file" and server.requests == []


def test_bad_arguments_are_named(tmp_path):
    with pytest.raises(ValueError, match="frame 3576 does not exist"):
        fetch_nordland(data_home=tmp_path, frames=[3576])
    with pytest.raises(TypeError, match="frames must hold integers"):
        fetch_nordland(data_home=tmp_path, frames=[1.5])
    with pytest.raises(ValueError, match="frames is empty"):
        fetch_nordland(data_home=tmp_path, frames=[])
    with pytest.raises(ValueError, match="no data set 'nordland_854x480' to fetch"):
        fetch_nordland("nordland_854x480", data_home=tmp_path)
    with pytest.raises(ValueError, match="no condition 'spring'"):
        fetch_nordland(data_home=tmp_path, conditions=["spring"])
    with pytest.raises(ValueError, match="n_jobs must be"):
        fetch_nordland(data_home=tmp_path, n_jobs=0)
    with pytest.raises(ValueError, match="timeout must be"):
        fetch_nordland(data_home=tmp_path, timeout=0)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_without_pooch_the_error_names_the_extra(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pooch(name, *args, **kwargs):
        if name == "pooch":
            raise ImportError("No module named 'pooch'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pooch)
    with pytest.raises(ImportError, match=r'pip install "spacp\[data\]"'):
        fetch_nordland(data_home=tmp_path, frames=[0], verbose=0)
    assert main(["fetch", "nordland", "--data-home", str(tmp_path), "--frames", "0:2"]) == 2


def test_data_home_default_is_spacp_data_then_the_cache_folder(tmp_path, monkeypatch):
    from spacp.datasets import _fetch, data_home

    try:
        import platformdirs
    except ImportError:
        platformdirs = None
    if platformdirs is not None:  # the same folder as pooch.os_cache("spacp")
        assert cache_folder() == Path(pooch.os_cache("spacp"))
        monkeypatch.setitem(__import__("sys").modules, "platformdirs", None)
        if __import__("sys").platform.startswith("linux"):
            monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
            assert cache_folder() == tmp_path / "xdg" / "spacp"
        monkeypatch.undo()
    monkeypatch.delenv("SPACP_DATA", raising=False)
    monkeypatch.setattr(_fetch, "cache_folder", lambda: tmp_path / "cache")
    with pytest.raises(FileNotFoundError, match="spacp fetch nordland"):
        data_home()
    (tmp_path / "cache").mkdir()
    assert data_home() == tmp_path / "cache"
    monkeypatch.setenv("SPACP_DATA", str(tmp_path))
    assert data_home() == tmp_path
    assert _fetch._home(None) == tmp_path
    monkeypatch.delenv("SPACP_DATA")
    assert _fetch._home(None) == tmp_path / "cache"


def test_load_nordland_frames_picks_by_number(tree, tmp_path, server_factory):
    server = server_factory(tree)
    home = tmp_path / "home"
    fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, verbose=0)
    data = load_nordland(data_home=home, frames=[20, 18])
    assert data["winter"].names == ("00020.png", "00018.png")
    assert list(data.places) == [0, 1]
    with pytest.raises(ValueError, match=r"\(frame 00041\); fetch them with .spacp fetch nordland"):
        load_nordland(data_home=home, frames=range(30, 42))


def test_cli_fetch_then_the_demo_on_the_fetched_folder(shared64, tmp_path, server_factory,
                                                       capsys):
    frames = range(617, 667)  # 50 pairs: enough for the demo's matchers
    tree = _serve_tree(shared64, tmp_path / "served", frames)
    server = server_factory(tree)
    home = tmp_path / "home"
    assert main(["fetch", "nordland", "--data-home", str(home), "--base-url", server.url,
                 "--frames", "617:667"]) == 0
    captured = capsys.readouterr()
    assert str(home / "nordland_64x32") in captured.out and "CC BY" in captured.err
    assert _files(home) == _expected_files(frames)
    assert main(["demo", "--data", str(home / "nordland_64x32"), "--out", str(tmp_path / "rep"),
                 "--quiet"]) == 0
    assert "| SeqSLAM | 10 |" in capsys.readouterr().out
    server.stop()
    assert main(["fetch", "nordland", "--data-home", str(home), "--base-url", server.url,
                 "--frames", "617:667", "--quiet"]) == 0  # offline: all there


def test_cli_fetch_reports_a_dead_server_without_a_traceback(tmp_path, capsys):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["fetch", "nordland", "--data-home", str(tmp_path), "--base-url",
                 f"http://127.0.0.1:{port}/", "--frames", "0:3", "--retries", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spacp fetch: error: downloading ") and "resume" in err
    assert "Traceback" not in err
    assert not any(p.is_file() for p in tmp_path.rglob("*.png"))


def test_demo_data_nordland_fetches_the_tables_frames_then_runs_on_them(shared64, tmp_path,
                                                                        monkeypatch, capsys):
    """`--data nordland` with every frame already in the data home (copied from the shared
    folder, which the registry verifies): no network, and the demo gets the 1,783 pairs of
    the docs' tables, frame i being shared frame 17 + i."""
    import spacp.demo

    home = tmp_path / "home"
    shutil.copytree(shared64, home / "nordland_64x32")
    seen = {}

    def fake_run_demo(data, **kwargs):
        seen["data"] = data
        return {"summary": "s", "table": "t", "metrics_table": "m", "warnings": [],
                "timings_seconds": {"total": 0.0}}

    monkeypatch.setattr(spacp.demo, "run_demo", fake_run_demo)
    monkeypatch.setattr(socket, "create_connection", lambda *a, **k: 1 / 0)
    assert main(["demo", "--data", "nordland", "--data-home", str(home), "--out",
                 str(tmp_path / "rep")]) == 0
    data = seen["data"]
    assert data.n_frames == len(TABLE_FRAMES) == 1783
    assert data["summer"].names[0] == "00017.png" and data["winter"].names[-1] == "01799.png"
    assert "frames 00017-01799" in data.name
    assert "all 3566 files present and verified" in capsys.readouterr().err


def test_full_shared_range_is_byte_identical_to_the_shared_folder(shared64, tmp_path,
                                                                  server_factory, capsys):
    """Done-when of issue 25: `spacp fetch nordland` against a local server serving the
    source's layout gives a folder byte-identical to the shared one (every shared file
    compared). 3,566 files: about 8 s on the 2-core machine."""
    tree = _serve_tree(shared64, tmp_path / "served", TABLE_FRAMES)
    server = server_factory(tree)
    home = tmp_path / "home"
    assert main(["fetch", "nordland", "--data-home", str(home), "--base-url", server.url,
                 "--frames", "17:1800", "--quiet"]) == 0
    assert len(server.requests) == 2 * 1783
    for season in ("summer", "winter"):
        shared = sorted(p.name for p in (shared64 / season).iterdir())
        assert len(shared) == 1783
        assert sorted(p.name for p in (home / "nordland_64x32" / season).iterdir()) == shared
        for name in shared:  # every shared file, byte for byte
            assert (home / "nordland_64x32" / season / name).read_bytes() == \
                (shared64 / season / name).read_bytes()
    assert _files(home) == _expected_files(TABLE_FRAMES)  # and nothing else


@pytest.mark.skipif(os.environ.get("SPACP_TEST_FULL_FETCH") != "1",
                    reason="the demo on all 1,783 fetched pairs takes 2-5 minutes on the "
                    "2-core machine: set SPACP_TEST_FULL_FETCH=1")
def test_demo_data_nordland_fetches_then_runs_on_the_whole_shared_range(shared64, tmp_path,
                                                                        server_factory, capsys):
    tree = _serve_tree(shared64, tmp_path / "served", TABLE_FRAMES)
    server = server_factory(tree)
    home = tmp_path / "home"
    assert main(["demo", "--data", "nordland", "--data-home", str(home), "--base-url",
                 server.url, "--out", str(tmp_path / "rep"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "trained summer -> winter" in out and "| SeqSLAM | 10 |" in out
    assert len(server.requests) == 2 * 1783
    for season in ("summer", "winter"):
        for name in ("00017.png", "01799.png"):
            assert (home / "nordland_64x32" / season / name).read_bytes() == \
                (shared64 / season / name).read_bytes()


# --- a hostile user's cases (each failed before its fix) ------------------------------------

def test_two_fetches_into_one_data_home_at_once_both_complete(tree, tmp_path, server_factory):
    """Each fetch stages in a folder of its own: the first to finish used to remove the
    shared staging folder under the other's downloads ("No such file or directory")."""
    server = server_factory(tree, delay=0.05)
    home = tmp_path / "home"
    errors = []

    def run(frames):
        try:
            fetch_nordland(data_home=home, base_url=server.url, frames=frames, n_jobs=2,
                           retries=0, verbose=0)
        except Exception as exc:
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(f,)) for f in (FRAMES[:4], FRAMES)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert errors == []
    assert _files(home) == _expected_files(FRAMES)
    _no_partial_files(home, FRAMES, "summer/nothing.png")


def test_fetched_files_get_the_umasks_permissions_not_private_ones(tree, tmp_path,
                                                                    server_factory):
    """pooch's temporaries are 0600: a data home shared by a lab was unreadable to others."""
    server = server_factory(tree)
    home = tmp_path / "home"
    old = os.umask(0o022)
    try:
        fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES[:2], verbose=0)
    finally:
        os.umask(old)
    modes = {(home / n).stat().st_mode & 0o777 for n in _files(home)}
    assert modes == {0o644}


def test_a_killed_fetch_resumes_and_its_staging_folder_is_removed_user_files_kept(
        tree, tmp_path, server_factory):
    """SIGKILL in the middle (a real process), then the same command: complete, verified,
    the killed fetch's staging folder gone, and nothing of the user's touched."""
    import signal
    import subprocess
    import sys

    server = server_factory(tree, delay=0.1)
    home = tmp_path / "home"
    mine = {home / "notes.txt": b"mine", home / "nordland_64x32" / "summer" / "README": b"r",
            home / ".spacp-fetch-nordland_64x32-mine" / "x.png": b"not spacp's"}
    for path, data in mine.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    command = [sys.executable, "-m", "spacp", "fetch", "nordland", "--data-home", str(home),
               "--base-url", server.url, "--frames", f"{FRAMES.start}:{FRAMES.stop}",
               "--n-jobs", "2", "--quiet"]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        # four frames in place (not counting the staging folder's, which may not have been
        # moved yet when the kill comes)
        while time.monotonic() < deadline and len(
                list((home / "nordland_64x32").rglob("0*.png"))) < 4:
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    staged = list(home.glob(".spacp-fetch-nordland_64x32-*"))
    assert len(staged) == 2  # the killed fetch's, and the user's own look-alike
    kept = [n for n in _files(home) if n.startswith("nordland_64x32/") and n.endswith(".png")]
    assert 4 <= len(kept) < 48
    server.httpd.delay = 0.0
    fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, verbose=0)
    assert [n for n in _files(home) if n.endswith(".png") and n.startswith("nordland")] == \
        _expected_files(FRAMES)
    table = registry()
    for k in FRAMES:  # every file verified
        for season in ("summer", "winter"):
            path = home / "nordland_64x32" / season / f"{k:05d}.png"
            assert _sha(path) == table[source_name(season, k)]
    assert sorted(home.glob(".spacp-fetch-nordland_64x32-*")) == \
        [home / ".spacp-fetch-nordland_64x32-mine"]  # no .lock: not spacp's, kept
    for path, data in mine.items():
        assert path.read_bytes() == data


def test_bad_base_urls_are_refused_before_anything_is_written(tmp_path):
    for url in ("file:///tmp/mirror/", "garbage", "", "http://", "ftp://host/x/",
                "http://host/?token=1", "127.0.0.1:8000/"):
        with pytest.raises(ValueError, match="base_url must be an http:// or https://"):
            fetch_nordland(data_home=tmp_path, base_url=url, frames=[17], verbose=0)
    assert list(tmp_path.iterdir()) == []
    assert main(["fetch", "nordland", "--data-home", str(tmp_path), "--base-url", "garbage",
                 "--frames", "17:18"]) == 2


def test_a_404_says_base_url_is_wrong_not_to_run_again(tree, tmp_path, server_factory):
    server = server_factory(tree)
    with pytest.raises(ConnectionError) as info:
        fetch_nordland(data_home=tmp_path, base_url=server.url + "mirror/", frames=[17],
                       retries=0, verbose=0)
    message = str(info.value)
    assert "answered 404" in message and "does not serve the source repository" in message
    assert "resume" not in message


def test_a_silent_server_times_out_as_the_command_line_says(tree, tmp_path, server_factory,
                                                          capsys):
    server = server_factory(tree, delay=5)
    home = tmp_path / "home"
    start = time.monotonic()
    assert main(["fetch", "nordland", "--data-home", str(home), "--base-url", server.url,
                 "--frames", "17:18", "--retries", "0", "--timeout", "0.3", "--n-jobs", "2",
                 "--quiet"]) == 2
    assert time.monotonic() - start < 4
    err = capsys.readouterr().err
    assert "timed out" in err.lower() and "resume" in err
    assert not list(home.rglob("*.png"))


def test_data_homes_that_are_files_or_blank_are_named(tmp_path, monkeypatch):
    from spacp.datasets import _fetch, data_home

    a_file = tmp_path / "afile"
    a_file.write_bytes(b"x")
    with pytest.raises(ValueError, match=r"afile is a file, not a folder"):
        fetch_nordland(data_home=a_file, frames=[17], verbose=0)
    (tmp_path / "h" / "nordland_64x32").mkdir(parents=True)
    (tmp_path / "h" / "nordland_64x32" / "winter").write_bytes(b"y")
    with pytest.raises(ValueError, match=r"winter is a file, not a folder"):
        fetch_nordland(data_home=tmp_path / "h", frames=[17], verbose=0)
    assert a_file.read_bytes() == b"x"
    assert (tmp_path / "h" / "nordland_64x32" / "winter").read_bytes() == b"y"
    with pytest.raises(ValueError, match="data_home is empty"):
        fetch_nordland(data_home="", frames=[17], verbose=0)
    with pytest.raises(FileNotFoundError, match="is a file, not a folder"):
        data_home(a_file)
    monkeypatch.setenv("SPACP_DATA", "  ")  # blank: as unset, not a folder named "  "
    monkeypatch.setattr(_fetch, "cache_folder", lambda: tmp_path / "cache")
    assert _fetch._home(None) == tmp_path / "cache"
    with pytest.raises(FileNotFoundError, match="spacp fetch nordland"):
        data_home()


def test_repeated_conditions_are_fetched_once(tree, tmp_path, server_factory, capsys):
    server = server_factory(tree)
    fetch_nordland(data_home=tmp_path, base_url=server.url, frames=[17],
                   conditions=["summer", "summer"])
    assert len(server.requests) == 1
    assert "downloading 1 file (" in capsys.readouterr().err


def test_load_nordland_refuses_seasons_holding_different_frames(tree, tmp_path,
                                                                server_factory):
    """A partial fetch (summer 17-21, winter 18-22: five files each) used to load as five
    'pairs', each summer frame beside the winter frame of the next place."""
    server = server_factory(tree)
    home = tmp_path / "home"
    fetch_nordland(data_home=home, base_url=server.url, frames=range(17, 22),
                   conditions=["summer"], verbose=0)
    fetch_nordland(data_home=home, base_url=server.url, frames=range(18, 23),
                   conditions=["winter"], verbose=0)
    with pytest.raises(ValueError, match=r"summer/ lacks 1 \(00022\); winter/ lacks 1 "
                                         r"\(00017\).*spacp fetch nordland"):
        load_nordland(data_home=home)
    data = load_nordland(data_home=home, frames=range(18, 22))  # the frames both hold
    assert data["summer"].names == data["winter"].names == \
        ("00018.png", "00019.png", "00020.png", "00021.png")


def test_a_users_own_images_in_the_folder_are_kept_and_named_never_paired(tree, tmp_path,
                                                                          server_factory):
    """A stray image of the user's (summer/cover.png) used to break loading by number
    ("aligned conditions must hold the same number of images") and, with a winter one too,
    to shift every pair after it; fetch leaves it alone, frames= ignores it, and loading
    every frame names it."""
    server = server_factory(tree)
    home = tmp_path / "home"
    fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, verbose=0)
    root = home / "nordland_64x32"
    for season in ("summer", "winter"):  # equal counts: position pairing would not notice
        shutil.copyfile(root / season / "00040.png", root / season / "cover.png")
    (root / "summer" / "notes.txt").write_text("mine")
    data = load_nordland(data_home=home, frames=FRAMES)
    assert data["summer"].names == data["winter"].names == \
        tuple(f"{k:05d}.png" for k in FRAMES)
    with pytest.raises(ValueError, match=r"summer holds numbered frames .* \(cover\.png\)"):
        load_nordland(data_home=home)
    assert fetch_nordland(data_home=home, base_url=server.url, frames=FRAMES, verbose=0) == root
    assert (root / "summer" / "cover.png").is_file() and (root / "summer" / "notes.txt").is_file()
    (root / "winter" / "cover.png").unlink()  # one season's stray: `demo --data nordland`
    assert load_nordland(data_home=home, frames=FRAMES[:3])["winter"].names[-1] == "00019.png"


def test_cli_frames_odd_values(tmp_path, capsys):
    """Reversed, negative, out of range, non-numeric: one line naming the value, exit 2,
    nothing written; START: means to the last frame (it used to be refused)."""
    from spacp.cli import _frame_range

    for text, message, by_argparse in (
            ("5:3", "holds no frame", True), ("abc", "expected START:STOP", True),
            ("1:2:3", "expected START:STOP", True), ("x:", "expected START:STOP", True),
            ("-5", "frame -5 does not exist", False),
            ("0:99999", "frame 3576 does not exist", False)):
        argv = ["fetch", "nordland", "--data-home", str(tmp_path), "--frames=" + text, "--quiet",
                "--base-url", "http://127.0.0.1:9/"]  # never the internet, whatever happens
        if by_argparse:
            with pytest.raises(SystemExit) as info:
                main(argv)
            assert info.value.code == 2
        else:
            assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (text, err)
    assert list(tmp_path.iterdir()) == []
    assert _frame_range("3570:") == range(3570, N_SOURCE_FRAMES)
