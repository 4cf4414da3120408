"""What made the files of an output folder: a manifest that proves them spacp's.

Every command that writes many files into a folder (``predict``, ``route``,
``extract-frames``) keeps a manifest there: the *identity* of the run (what decides the
files' content: a model's hash and mass, a route's size and seed, a video and the
extraction settings) and an entry for every output. An entry becomes *done*, with the
SHA-256 of the output's bytes, only after its file has been written (atomically); before a
batch of files is written its entries are recorded as *pending*, with the hash of the
file each replaces (None: there was none). So, under the folder's lock
(:func:`spacp._io.folder_lock`), every existing output is one of:

- ``"keep"``: its hash is that of a done entry of this identity: made by this very run
  (or an equal one) and untouched since;
- ``"redo"``: pending under this identity (an interrupted batch of this very command,
  which was going to write it anyway);
- ``"ours"``: spacp can prove it made it, but not under this identity (or not from the
  same input): its hash is that of a done entry, or it appeared where a pending entry of
  another identity recorded no file;
- ``"foreign"``: nothing proves it spacp's (the user's file, a file changed since, a
  file an interrupted run may not have replaced yet).

Callers decide what "ours" and "foreign" files mean (refuse, or redo).
"""

import hashlib
import json
from pathlib import Path

from ._io import write_bytes_atomic


def file_sha256(path, block=1 << 20):
    """The SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(block), b""):
            digest.update(chunk)
    return digest.hexdigest()


class OutputRecord:
    """The manifest ``folder/name`` of the outputs of runs of one ``identity`` (a dict of
    JSON values). ``before``: identity keys added after manifests were written that lack
    them, with the value those manifests' runs had (a predictions folder written before
    ``painting`` existed was painted "translation"). Use under the folder's lock."""

    def __init__(self, folder, name, identity, kind, before=None):
        self.folder = Path(folder)
        self.path = self.folder / name
        self.identity = dict(identity)
        self.kind = kind
        old = self._read()
        self.existed = old is not None
        before = before or {}
        self.same = old is not None and all(
            (old[k] if k in old else before.get(k)) == v for k, v in self.identity.items())
        self.old = old["outputs"] if old is not None else {}
        # this run's entries: those of an earlier run of the same identity are carried over
        self.outputs = dict(self.old) if self.same else {}

    def _read(self):
        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            raise ValueError(f"{self.path} is not a spacp {self.kind} manifest (it is "
                             f"{'a symbolic link' if self.path.is_symlink() else 'a folder'}, "
                             "not a file spacp wrote); remove it, or write into another folder")
        if not self.path.is_file():
            return None
        try:
            manifest = json.loads(self.path.read_text())
            if not isinstance(manifest, dict) or not isinstance(manifest.get("outputs"), dict):
                raise ValueError("no outputs")
            if not all(isinstance(e, dict) for e in manifest["outputs"].values()):
                raise ValueError("an entry is not an object")
            return manifest
        except RecursionError:
            raise ValueError(f"{self.path} is not a readable spacp {self.kind} manifest "
                             "(nested too deeply); remove it, or write into another "
                             "folder") from None
        except (OSError, ValueError) as exc:
            raise ValueError(f"{self.path} is not a readable spacp {self.kind} manifest ({exc}); "
                             "remove it, or write into another folder") from None

    def status(self, path, extra=None):
        """``"missing"``, ``"keep"``, ``"redo"``, ``"ours"`` or ``"foreign"`` (see the
        module; ``"redo"``: pending under this identity, an interrupted batch of this very
        command); ``extra``: what a done entry must also hold to be kept (the input a
        prediction came from)."""
        path = Path(path)
        if not path.exists() and not path.is_symlink():
            return "missing"
        if path.is_dir() and not path.is_symlink():  # nothing replaces a folder
            raise ValueError(f"{path} is a folder where spacp is to write a file (an output); "
                             "move it away, or write into another folder")
        if path.is_symlink() or not path.is_file():
            return "foreign"
        entry = self.old.get(path.name)
        if entry is None:
            return "foreign"
        done = entry.get("sha256")
        if done is not None:
            if done != file_sha256(path):
                return "foreign"  # changed since spacp wrote it
            same_extra = extra is None or all(entry.get(k) == v for k, v in extra.items())
            return "keep" if self.same and same_extra else "ours"
        if self.same:
            return "redo"  # this identity's interrupted batch: it was to be written anyway
        if entry.get("replaces") is None:
            return "ours"  # there was no file: the one there now is the interrupted run's
        return "foreign"  # the file it was to replace, or one changed since: unproven

    def removable(self, path):
        """Whether spacp may delete ``path`` (a file of another identity that this run does
        not write): only a file whose bytes are those a done entry recorded. A pending entry
        proves nothing about the file found in its place (a hand-edited manifest could name
        any file of the user's), so it is enough to replace such a file, never to delete
        it."""
        path = Path(path)
        entry = self.old.get(path.name)
        return (entry is not None and entry.get("sha256") is not None
                and self.status(path) == "ours")

    def forget_other_identity(self):
        """Start this identity's manifest afresh (the old entries are not carried over)."""
        self.outputs = {}

    def pending(self, paths, extras=None):
        """Record ``paths`` as about to be written (one manifest write)."""
        for k, path in enumerate(paths):
            path = Path(path)
            replaces = file_sha256(path) if path.is_file() else None
            entry = {"replaces": replaces}
            if extras is not None:
                entry.update(extras[k])
            self.outputs[path.name] = entry
        self.save()

    def done(self, path, digest, extra=None):
        """Record ``path`` as written with the bytes of hash ``digest`` (saved by
        :meth:`save`)."""
        entry = {"sha256": digest}
        if extra is not None:
            entry.update(extra)
        self.outputs[Path(path).name] = entry

    def drop(self, name):
        self.outputs.pop(name, None)

    def save(self):
        write_bytes_atomic(self.path, json.dumps(
            dict(self.identity, outputs=self.outputs), indent=1).encode())
