"""Predicting a folder of images into another, resumably and with provenance.

The output folder keeps a manifest (``.spacp-predictions.json``, an
:class:`~spacp._provenance.OutputRecord`): the content hash of the model file, the
painting, the source share and, for the translation and calibrated paintings (the ones that
read it), the translation mass, and for every prediction the input file it came from (name and content
hash) and, once the image is written, the SHA-256 of the image itself. A rerun keeps an
existing prediction only if the manifest proves that this model, painting, source share
(and mass) made it from this very input and that the file is still what was written (a
manifest from before the painting or the source share was recorded: "translation", 0); a
file it cannot vouch for (another model's prediction, somebody else's image, one an
interrupted ``--overwrite`` run had not replaced yet) is refused with an error naming it,
or replaced when the caller asks to overwrite. The whole
run holds the folder's lock, so two runs never write into one folder at once.
"""

import sys
from collections import defaultdict
from pathlib import Path

from ._io import IMAGE_SUFFIXES, check_folder_path, folder_lock, remove_stale_temporaries, write_image_hashed
from ._progress import Progress
from ._provenance import OutputRecord, file_sha256
from .datasets import load_sequence

__all__ = ["predict_folder", "file_sha256"]

MANIFEST = ".spacp-predictions.json"


def _check_out_dir(out_dir, in_dir, label):
    check_folder_path(out_dir, label)
    if out_dir.resolve() == Path(in_dir).resolve():
        raise ValueError(f"{label} {out_dir} is IN_DIR: predictions would replace the inputs")


def _targets(images, in_dir, out_dir, label):
    """The output path of every input (its stem, as PNG); two inputs of one stem fail."""
    by_stem = defaultdict(list)
    for name in images.names:
        by_stem[Path(name).stem].append(name)
    clashes = [names for names in by_stem.values() if len(names) > 1]
    if clashes:
        pairs = "; ".join(" and ".join(str(Path(in_dir) / n) for n in names) for names in clashes)
        raise ValueError(f"inputs with the same name would overwrite each other's prediction "
                         f"({label}/<name>.png): {pairs}; rename or move one of them")
    return [out_dir / (Path(name).stem + ".png") for name in images.names]


def check_only_predictions(folder, names, label):
    """Refuse a ``folder`` holding images (not hidden files) other than ``names``: a
    predictions folder is read back as a sequence, so any other image would be matched.
    ``label`` names the folder in the message."""
    others = sorted(p.name for p in Path(folder).iterdir()
                    if p.is_file() and not p.name.startswith(".")
                    and p.suffix.lower() in IMAGE_SUFFIXES and p.name not in names)
    if others:
        raise ValueError(f"{label} holds images that are not predictions of the inputs "
                         f"({others[0]}{', ...' if len(others) > 1 else ''}); the predictions "
                         "are read back as a folder: give an empty or new folder")


def predict_folder(model, model_path, in_dir, out_dir, mass=None, n_jobs=None, quiet=False,
                   batch=16, on_error="raise", overwrite=False, only_outputs=False,
                   painting=None, label="OUT_DIR", source_share=None, n_neighbors=None):
    """Predict every image of ``in_dir`` into ``out_dir`` (same stems, PNG).

    ``mass``, ``painting``, ``source_share`` and ``n_neighbors``, when given, override the
    model's (its ``dictionary__mass``, ``painting``, ``source_share`` and ``n_neighbors``).

    Predictions this model already made from the same inputs are kept (an interrupted run
    resumes); outputs of anything else are refused, or replaced with ``overwrite``.
    ``only_outputs``: refuse an ``out_dir`` holding images other than the outputs (a
    folder that is read back as a sequence). ``label``: how the messages name ``out_dir``
    (the option of the command that gave it: ``--predictions`` of evaluate and map).

    Returns
    -------
    written, kept : int
    targets : list of Path
        The prediction of every input, in the inputs' order.
    """
    out_dir = Path(out_dir)
    _check_out_dir(out_dir, in_dir, label)
    images = load_sequence(in_dir, on_error=on_error)
    for path, reason in images.skipped:
        print(f"skipped {path}: {reason}", file=sys.stderr)
    targets = _targets(images, in_dir, out_dir, label)
    model.set_params(n_jobs=n_jobs, verbose=0)
    if mass is not None:
        model.set_params(dictionary__mass=mass)
    if painting is not None:
        model.set_params(painting=painting)
    if source_share is not None:
        model.set_params(source_share=source_share)
    if n_neighbors is not None:
        model.set_params(n_neighbors=n_neighbors)
    # what predicting would refuse (painting="aligned" with no aligned patches), refused
    # before the folder is made or a manifest written
    model._painting_tables()
    record = model._painting_record()
    provenance = {"model": file_sha256(model_path), "painting": record["painting"],
                  "source_share": record["source_share"], "n_neighbors": record["n_neighbors"]}
    if record["mass"] is not None:  # the aligned painting reads no mass: not part of what
        # made the folder, so resuming it with another --mass keeps its predictions
        provenance["mass"] = record["mass"]
    inputs = [Path(in_dir) / name for name in images.names]
    entries = [{"input": p.name, "input_sha256": file_sha256(p)} for p in inputs]

    created = not out_dir.exists()
    try:
        with folder_lock(out_dir, label):
            return _predict_locked(model, images, targets, entries, provenance, out_dir,
                                   quiet, batch, overwrite, only_outputs, label)
    except BaseException:
        if created:  # refused or failed before anything was written: leave no folder
            _remove_if_empty(out_dir)
        raise


def _remove_if_empty(folder):
    try:
        folder.rmdir()
    except OSError:
        pass


def _predict_locked(model, images, targets, entries, provenance, out_dir, quiet, batch,
                    overwrite, only_outputs, label):
    # a folder predicted before the painting was recorded was painted the paper's way
    record = OutputRecord(out_dir, MANIFEST, provenance, "prediction",
                          before={"painting": "translation", "source_share": 0.0,
                                  "n_neighbors": 1})
    if only_outputs:
        check_only_predictions(out_dir, {t.name for t in targets}, f"{label} {out_dir}")
    todo, foreign = [], []
    for i, target in enumerate(targets):
        state = record.status(target, entries[i])
        if state == "keep":
            continue  # this model made it from this input, and it is unchanged: resume
        if state in ("missing", "redo") or overwrite:
            todo.append(i)
        else:
            foreign.append(target)
    if foreign:
        why = ("made by another model, mass, painting, source share or n_neighbors"
               if record.existed and not record.same
               else "not predicted by spacp from these inputs")
        raise ValueError(f"{label} {out_dir} already holds {len(foreign)} of the outputs "
                         f"({foreign[0].name}{', ...' if len(foreign) > 1 else ''}), {why}; "
                         "use --overwrite to replace them, or another folder")
    remove_stale_temporaries(out_dir)  # spacp's own, left by a killed run (none is running)
    with Progress(len(images), "predict", enabled=not quiet) as bar:
        bar.update(len(images) - len(todo))
        for b in range(0, len(todo), batch):
            idx = todo[b:b + batch]
            record.pending([targets[i] for i in idx], [entries[i] for i in idx])
            try:
                for i, image in zip(idx, model.predict(images[idx])):  # errors name the file
                    record.done(targets[i], write_image_hashed(targets[i], image), entries[i])
            finally:  # (interrupted too: the images written so far are vouched for)
                record.save()  # only now are these images vouched for
            bar.update(len(idx))
    if not todo and not record.path.exists():
        record.save()
    return len(todo), len(images) - len(todo), targets
