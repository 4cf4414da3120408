"""Download the public Nordland 64x32 frames, every file checked against its SHA-256.

The frames come file by file from a public repository at a fixed commit, in that
repository's own layout (``{base_url}datasets/nordland_trimmed/summer/images-00010.png``,
...), and land in the data home as ``nordland_64x32/{summer,winter}/NNNNN.png``: spacp's own
file names, frame ``k`` being the source's ``images-{10 * (k + 1):05d}.png``, the folder that
:func:`spacp.datasets.load_nordland` reads. The SHA-256 of every source file ships with spacp
(``spacp/datasets/data/nordland_64x32.sha256``, as ``sha256sum`` prints it).

The downloads go through pooch (the optional extra ``spacp[data]``): each file is streamed to
a temporary file, its hash checked, and only then moved. spacp has pooch write into a staging
folder of its own, one per fetch (``<data home>/.spacp-fetch-nordland_64x32-XXXXXXXX/``, so two
fetches into one data home at once do not share temporaries), and moves each verified file
from there onto its final name with one atomic rename, so the data folder never holds a
partial or unverified file under a frame's name. The staging folder is removed when the
fetch ends; one left by a killed fetch (its lock, held while a fetch runs, is free) is
removed by the next fetch into that data home. Fetched files get the permissions the umask
gives a new file (pooch's temporaries are private to their owner).
"""

import os
import shutil
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor, as_completed
from hashlib import sha256
from importlib import resources
from pathlib import Path
from urllib.parse import urlsplit

from .._progress import Progress

__all__ = ["fetch_nordland", "NORDLAND_URL"]

#: the raw-file address of the repository and commit that serve the 64x32 frames
NORDLAND_URL = ("https://raw.githubusercontent.com/TimQuelch/seqslam/"
                "38311ace3bec3f4acec10c684fd81e28d02143fd/")

#: the folder of the frames inside the source repository
_SOURCE_DIR = "datasets/nordland_trimmed"
#: frames a season in the source (k = 0 ... 3575)
N_SOURCE_FRAMES = 3576
_SEASONS = ("summer", "winter")
#: the frames every real-frame table of spacp's README and docs was measured on (1,783 pairs)
TABLE_FRAMES = range(17, 1800)
_REGISTRIES = {"nordland_64x32": "nordland_64x32.sha256"}

#: what every user of the frames must credit
NORDLAND_CREDIT = (
    'Nordland frames: NRK, "Nordlandsbanen - minute by minute, season by season" (2012), '
    "released by NRK under a Creative Commons licence (CC BY): credit NRK when you use or "
    "show them. Dataset use as in Suenderhauf, Neubert and Protzel, \"Are we there yet? "
    'Challenging SeqSLAM on a 3000 km journey across all four seasons" (2013).'
)

_PIP_HINT = 'pip install "spacp[data]" (or: pip install pooch)'


def source_name(season, k):
    """The source repository's path of frame ``k`` of ``season`` (``images-{10(k+1)}.png``)."""
    return f"{_SOURCE_DIR}/{season}/images-{10 * (k + 1):05d}.png"


def registry(name="nordland_64x32"):
    """``{source path: sha256 hex}`` of every file of the source, from the shipped registry."""
    if name not in _REGISTRIES:
        raise ValueError(f"no data set {name!r} to fetch; spacp can fetch: "
                         f"{', '.join(sorted(_REGISTRIES))}")
    text = (resources.files("spacp.datasets") / "data" / _REGISTRIES[name]).read_text("ascii")
    table = {}
    for line in text.splitlines():
        if line.strip():
            digest, path = line.split(None, 1)
            table[path.strip().lstrip("*")] = digest.lower()
    return table


def cache_folder():
    """The platform's cache folder for spacp (``pooch.os_cache("spacp")``, the same place
    with or without pooch): ``~/.cache/spacp`` on Linux (``$XDG_CACHE_HOME/spacp`` if set),
    ``~/Library/Caches/spacp`` on macOS, ``%LOCALAPPDATA%\\spacp\\spacp\\Cache`` on Windows."""
    try:
        import platformdirs  # pooch's own way of finding it
    except ImportError:
        platformdirs = None
    if platformdirs is not None:
        return Path(platformdirs.user_cache_dir("spacp"))
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return Path(base) / "spacp" / "spacp" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "spacp"
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    return Path(base if os.path.isabs(base) else Path.home() / ".cache") / "spacp"


def _frames(frames):
    """The frame numbers to fetch, validated, sorted, without repeats."""
    if frames is None:
        return list(range(N_SOURCE_FRAMES))
    if isinstance(frames, (str, bytes)):
        raise TypeError(f"frames must be frame numbers (a range or a list of ints), got "
                        f"{frames!r}")
    try:
        values = list(frames)
    except TypeError:
        raise TypeError(f"frames must be frame numbers (a range or a list of ints), got "
                        f"{frames!r}") from None
    out = set()
    for k in values:
        if isinstance(k, bool) or not hasattr(k, "__index__"):
            raise TypeError(f"frames must hold integers, got {k!r}")
        k = int(k)
        if not 0 <= k < N_SOURCE_FRAMES:
            raise ValueError(f"frame {k} does not exist: the source holds frames 0 to "
                             f"{N_SOURCE_FRAMES - 1} of each season")
        out.add(k)
    if not out:
        raise ValueError("frames is empty: nothing to fetch")
    return sorted(out)


def _home(data_home):
    if data_home is None:
        env = os.environ.get("SPACP_DATA", "")
        data_home = env if env.strip() else cache_folder()  # blank: unset
    elif not str(data_home).strip():
        raise ValueError(f"data_home is empty ({data_home!r}): pass a folder, or None for "
                         "$SPACP_DATA, else the platform's cache folder")
    return Path(data_home).expanduser()


def _check_base_url(base_url):
    """``base_url`` as a string ending in "/", or a ValueError naming what is wrong."""
    base_url = str(base_url)
    parts = urlsplit(base_url)
    if parts.scheme.lower() not in ("http", "https") or not parts.netloc \
            or parts.query or parts.fragment:
        raise ValueError(
            f"base_url must be an http:// or https:// address of the source repository's "
            f"root (the folder that holds datasets/nordland_trimmed/), without a query or "
            f"fragment, got {base_url!r}; e.g. {NORDLAND_URL}"
        )
    return base_url if base_url.endswith("/") else base_url + "/"


def _check_folders(home, root, conditions):
    """A clear error if the data home, or a folder the frames go into, is not a folder."""
    for path in (home, root, *(root / c for c in conditions)):
        if path.exists() and not path.is_dir():
            raise ValueError(f"{path} is a file, not a folder: the frames go into "
                             f"{root}/{{{','.join(conditions)}}}/; move it away, or pass "
                             "another data_home")


def _lock(fh):
    """Hold an exclusive lock on the open file ``fh``; False if another process holds it
    (or the platform has no such locks)."""
    try:
        import fcntl  # POSIX only
    except ImportError:  # not POSIX: no stale staging folder is ever removed
        return False
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def _new_staging(home, name):
    """A staging folder of this fetch's own (removed by it at the end), locked while it
    runs; staging folders of fetches that were killed (their lock free) are removed."""
    prefix = f".spacp-fetch-{name}-"
    for old in home.glob(prefix + "*"):
        marker = old / ".lock"
        if not old.is_dir() or old.is_symlink() or not marker.is_file():
            continue  # not one spacp made
        try:
            with open(marker, "a") as fh:
                stale = _lock(fh)
        except OSError:
            continue
        if stale:
            shutil.rmtree(old, ignore_errors=True)
    staging = Path(tempfile.mkdtemp(prefix=prefix, dir=home))
    fh = open(staging / ".lock-new", "w")  # noqa: SIM115 - held open: the lock, returned
    _lock(fh)
    os.replace(staging / ".lock-new", staging / ".lock")  # visible once already locked
    return staging, fh


def _umask():
    """The process's umask: read where the system shows it (Linux), as setting it to read it
    back would briefly change it for every thread."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _digest(path):
    with open(path, "rb") as fh:
        return sha256(fh.read()).hexdigest()


def _say(verbose, text):
    if verbose:
        print(text, file=sys.stderr, flush=True)


def fetch_nordland(name="nordland_64x32", data_home=None, base_url=None, *, frames=None,
                   conditions=("summer", "winter"), n_jobs=4, timeout=60, retries=2,
                   verbose=1):
    """Download the public Nordland 64x32 frames (3,576 summer/winter pairs), verified.

    Each frame is fetched from ``base_url`` in the source repository's layout
    (``{base_url}datasets/nordland_trimmed/summer/images-00010.png`` is frame 0) and stored
    as ``<data home>/nordland_64x32/{summer,winter}/NNNNN.png``, frame ``k`` of every season
    showing the same place, the folder :func:`~spacp.datasets.load_nordland` reads. Every
    file is checked against the SHA-256 that ships with spacp before it gets its final name
    (it is downloaded to a temporary file in a staging folder and moved atomically), so an
    interrupted or failed fetch leaves only complete, verified frames; the next call skips
    the frames already there (after checking their hashes) and fetches the rest. When every
    frame asked for is there, no network access is made (and pooch is not needed).

    The frames are NRK's, under a Creative Commons licence (CC BY): credit NRK
    ("Nordlandsbanen - minute by minute, season by season", 2012) when you use them.

    Parameters
    ----------
    name : str, default="nordland_64x32"
        The data set (the only one spacp fetches).
    data_home : str or path, optional
        Where to put ``nordland_64x32/``; default ``$SPACP_DATA``, else the platform's cache
        folder (``~/.cache/spacp`` on Linux, as ``pooch.os_cache("spacp")``), which
        :func:`~spacp.datasets.data_home` also falls back to. Created if missing.
    base_url : str, optional
        The address that serves the source repository's files (a mirror, a local server);
        default: the raw files of the repository ``TimQuelch/seqslam`` at commit
        ``38311ace3bec3f4acec10c684fd81e28d02143fd``.
    frames : iterable of int, optional
        The frame numbers ``k`` (0 to 3575) to fetch, e.g. ``range(17, 1800)``; default all.
    conditions : sequence of {"summer", "winter"}, default=("summer", "winter")
    n_jobs : int, default=4
        Files downloaded at a time (threads).
    timeout : float, default=60
        Seconds to wait for the server to connect or to send more of a file.
    retries : int, default=2
        Further attempts at a file whose download failed or did not match its hash.
    verbose : int, default=1
        Progress and the closing message (where the files are, their licence) on stderr;
        0 for silence.

    Returns
    -------
    pathlib.Path
        The folder ``<data home>/nordland_64x32``.

    Raises
    ------
    ValueError
        A downloaded file does not match its SHA-256 (the message names it and its address),
        or a file already under a frame's name differs from the registry (spacp never
        replaces a file it did not write); ``base_url`` is not an http(s) address; the data
        home (or a folder the frames go into) is a file.
    ConnectionError
        The server could not be reached or broke off (the frames fetched so far are kept,
        and running the same call again resumes), or it answered a file with an HTTP 4xx
        error (``base_url`` does not serve the source repository's files).
    ImportError
        A download is needed and pooch is not installed (``pip install "spacp[data]"``).

    Examples
    --------
    ``fetch_nordland()`` downloads all 7,152 frames (about 18 MB) into the data home, or checks
    them and returns at once, offline, when they are there (``spacp fetch nordland`` on the
    command line). A file under a frame's name that is not the source's frame is refused,
    never replaced:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from spacp.datasets import fetch_nordland
    >>> home = Path(tempfile.mkdtemp())
    >>> (home / "nordland_64x32" / "summer").mkdir(parents=True)
    >>> _ = (home / "nordland_64x32" / "summer" / "00000.png").write_bytes(b"mine")
    >>> fetch_nordland(data_home=home, frames=[0], conditions=["summer"], verbose=0)
    Traceback (most recent call last):
    ...
    ValueError: 1 file(s) in ... differ from the SHA-256 registry of nordland_64x32 ...
    """
    table = registry(name)
    if isinstance(conditions, str):
        conditions = (conditions,)
    conditions = tuple(dict.fromkeys(conditions))  # in order, without repeats
    for c in conditions:
        if c not in _SEASONS:
            raise ValueError(f"no condition {c!r} in {name}; it has {list(_SEASONS)}")
    if not conditions:
        raise ValueError("conditions is empty: nothing to fetch")
    ks = _frames(frames)
    for label, value, low in (("n_jobs", n_jobs, 1), ("retries", retries, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{label} must be an integer >= {low}, got {value!r}")
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) \
            or not 0 < timeout < float("inf"):
        raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
    base_url = _check_base_url(NORDLAND_URL if base_url is None else base_url)
    home = _home(data_home)
    root = home / name
    _check_folders(home, root, conditions)

    wanted = [(c, k) for c in conditions for k in ks]
    missing, differ = [], []
    for c, k in wanted:
        final = root / c / f"{k:05d}.png"
        if final.is_file():
            if _digest(final) != table[source_name(c, k)]:
                differ.append(final)
        elif final.exists():
            differ.append(final)
        else:
            missing.append((c, k))
    if differ:
        shown = ", ".join(str(p) for p in differ[:5]) + (" ..." if len(differ) > 5 else "")
        raise ValueError(
            f"{len(differ)} file(s) in {root} differ from the SHA-256 registry of {name} "
            f"({shown}): spacp does not replace files it did not write (it writes only "
            "verified ones); move them away, or pass another data_home"
        )
    there = len(wanted) - len(missing)
    if not missing:
        _say(verbose, f"{name}: all {len(wanted)} files present and verified in {root} "
                      f"({'/, '.join(conditions)}/; nothing downloaded)\n{NORDLAND_CREDIT}")
        return root

    try:
        import pooch  # optional: the data extra
    except ImportError:
        raise ImportError(
            f"fetching {name} needs pooch, which is not installed: {_PIP_HINT}; "
            f"{len(missing)} of {len(wanted)} files are still to be downloaded into {root}"
        ) from None
    import requests  # optional: comes with the data extra (pooch)

    keys = {f"{c}/{k:05d}.png": (c, k) for c, k in missing}
    for c in conditions:
        (root / c).mkdir(parents=True, exist_ok=True)
    mode = 0o666 & ~_umask()  # a new file's permissions (pooch's temporaries are 0600)
    staging, lock = _new_staging(home, name)
    try:
        fetcher = pooch.create(
            path=staging, base_url=base_url,
            registry={key: f"sha256:{table[source_name(c, k)]}"
                      for key, (c, k) in keys.items()},
            urls={key: base_url + source_name(c, k) for key, (c, k) in keys.items()},
            retry_if_failed=retries,
        )
        for c in conditions:  # made here: pooch's own makedirs races between threads
            (staging / c).mkdir(parents=True, exist_ok=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        lock.close()
        raise
    downloader = pooch.HTTPDownloader(timeout=timeout, progressbar=False)

    def one(key):
        path = fetcher.fetch(key, downloader=downloader)  # verified, or raises
        os.chmod(path, mode)
        os.replace(path, root / key)  # atomic: the final name gets the complete file only
        return key

    _say(verbose, f"{name}: downloading {len(missing)} file{'s' * (len(missing) != 1)} "
                  f"({there} already there) from "
                  f"{base_url} into {root}")
    logger = pooch.get_logger()
    level = logger.level
    logger.setLevel("WARNING")  # not one line per file

    done, failure = 0, None
    try:
        with ThreadPoolExecutor(max_workers=n_jobs) as pool, \
                Progress(len(missing), f"fetch {name}", enabled=bool(verbose)) as bar:
            futures = {pool.submit(one, key): key for key in keys}
            counted = set()
            try:
                for future in as_completed(futures):
                    counted.add(future)
                    exc = future.exception()
                    if exc is not None:
                        failure = (futures[future], exc)
                        break
                    done += 1
                    bar.update()
            finally:  # on a failure or Ctrl-C: nothing new starts, running files finish
                for future in futures:
                    future.cancel()
                for future in futures:
                    if future not in counted and not future.cancelled() \
                            and future.exception() is None:
                        done += 1
    finally:
        logger.setLevel(level)
        # this fetch's own staging folder: temporaries pooch left (a failure), or nothing
        shutil.rmtree(staging, ignore_errors=True)
        lock.close()
    if failure is not None:
        key, exc = failure
        c, k = keys[key]
        url = base_url + source_name(c, k)
        kept = (f"{there + done} of {len(wanted)} files are in {root} (all verified); run the "
                "same command again to resume")
        if isinstance(exc, ValueError) and "hash" in str(exc).lower():
            raise ValueError(
                f"{key} (frame {k}), downloaded from {url}, does not match its SHA-256 in "
                f"spacp's registry: {exc} Nothing was written under {root / key}; {kept}, "
                "or check that base_url serves the source repository's files"
            ) from None
        status = getattr(getattr(exc, "response", None), "status_code", None)
        if isinstance(exc, requests.exceptions.HTTPError) and status is not None \
                and 400 <= status < 500:  # running again will not help
            raise ConnectionError(
                f"the server answered {status} for {key} (frame {k}) at {url}: base_url "
                f"({base_url}) does not serve the source repository's files (it must be the "
                f"repository's root, holding {_SOURCE_DIR}/); {there + done} of "
                f"{len(wanted)} files are in {root} (all verified)"
            ) from None
        if isinstance(exc, requests.exceptions.RequestException):
            raise ConnectionError(
                f"downloading {key} (frame {k}) from {url} failed: {exc}; {kept}"
            ) from None
        raise exc
    _say(verbose, f"{name}: fetched {done} files ({there} already there, verified) into "
                  f"{root}/{{{','.join(conditions)}}}/NNNNN.png; load them with "
                  f"spacp.datasets.load_nordland({name!r}, data_home={str(home)!r})\n"
                  f"{NORDLAND_CREDIT}")
    return root
