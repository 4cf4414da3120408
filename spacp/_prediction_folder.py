"""Predicting a folder of images into another, resumably and with provenance.

The output folder keeps a manifest (``.spacp-predictions.json``): the content hash of the
model file, the translation mass, and for every prediction the input file it came from
(name and content hash). A rerun keeps an existing prediction only if the manifest says
that this model, at this mass, made it from this very input; a file it cannot vouch for
(another model's prediction, somebody else's image) is refused with an error naming it,
or replaced when the caller asks to overwrite. The run's entries are recorded (once) before
any image is written, and images are written atomically: an entry whose image exists is
done, one without is redone, so a killed run resumes exactly.
"""

import hashlib
import json
import sys
from collections import defaultdict
from pathlib import Path

from ._io import check_folder_path, remove_stale_temporaries, write_bytes_atomic, write_image
from ._progress import Progress

MANIFEST = ".spacp-predictions.json"


def file_sha256(path, block=1 << 20):
    """The SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(block), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _read_manifest(out_dir):
    path = out_dir / MANIFEST
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text())
        if not isinstance(manifest.get("outputs"), dict):
            raise ValueError("no outputs")
        return manifest
    except (OSError, ValueError, AttributeError) as exc:
        raise ValueError(f"{path} is not a readable spacp prediction manifest ({exc}); "
                         "remove it, or predict into another folder") from None


def _check_out_dir(out_dir, in_dir):
    check_folder_path(out_dir, "OUT_DIR")
    if out_dir.resolve() == Path(in_dir).resolve():
        raise ValueError(f"OUT_DIR {out_dir} is IN_DIR: predictions would replace the inputs")


def _targets(images, in_dir, out_dir):
    """The output path of every input (its stem, as PNG); two inputs of one stem fail."""
    by_stem = defaultdict(list)
    for name in images.names:
        by_stem[Path(name).stem].append(name)
    clashes = [names for names in by_stem.values() if len(names) > 1]
    if clashes:
        pairs = "; ".join(" and ".join(str(Path(in_dir) / n) for n in names) for names in clashes)
        raise ValueError(f"inputs with the same name would overwrite each other's prediction "
                         f"(OUT_DIR/<name>.png): {pairs}; rename or move one of them")
    return [out_dir / (Path(name).stem + ".png") for name in images.names]


def predict_folder(model, model_path, in_dir, out_dir, mass=None, n_jobs=None, quiet=False,
                   batch=16, on_error="raise", overwrite=False):
    """Predict every image of ``in_dir`` into ``out_dir`` (same stems, PNG).

    Predictions this model already made from the same inputs are kept (an interrupted run
    resumes); outputs of anything else are refused, or replaced with ``overwrite``.

    Returns
    -------
    written, kept : int
    targets : list of Path
        The prediction of every input, in the inputs' order.
    """
    from .datasets import load_sequence

    out_dir = Path(out_dir)
    _check_out_dir(out_dir, in_dir)
    images = load_sequence(in_dir, on_error=on_error)
    for path, reason in images.skipped:
        print(f"skipped {path}: {reason}", file=sys.stderr)
    targets = _targets(images, in_dir, out_dir)
    model.set_params(n_jobs=n_jobs, verbose=0)
    if mass is not None:
        model.set_params(dictionary__mass=mass)
    effective_mass = model.get_params()["dictionary__mass"]
    provenance = {"model": file_sha256(model_path), "mass": effective_mass}
    inputs = [Path(in_dir) / name for name in images.names]
    entries = [{"input": p.name, "input_sha256": file_sha256(p)} for p in inputs]

    manifest = _read_manifest(out_dir) if out_dir.is_dir() else None
    same_model = manifest is not None and all(manifest.get(k) == v for k, v in provenance.items())
    known = manifest["outputs"] if same_model else {}
    todo, foreign = [], []
    for i, target in enumerate(targets):
        if not target.exists():
            todo.append(i)
        elif known.get(target.name) == entries[i]:
            continue  # this model made it from this input: resume
        elif overwrite:
            todo.append(i)
        else:
            foreign.append(target)
    if foreign:
        why = ("made by another model or mass" if manifest is not None and not same_model
               else "not predicted by spacp from these inputs")
        raise ValueError(f"OUT_DIR {out_dir} already holds {len(foreign)} of the outputs "
                         f"({foreign[0].name}{', ...' if len(foreign) > 1 else ''}), {why}; "
                         "use --overwrite to replace them, or another folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out_dir)  # spacp's own, left by a killed run
    outputs = dict(known)
    for i in todo:  # recorded first, once: an image on disk is always vouched for, and an
        outputs[targets[i].name] = entries[i]  # entry without its image is simply redone
    write_bytes_atomic(out_dir / MANIFEST, json.dumps(
        dict(provenance, outputs=outputs), indent=1).encode())
    with Progress(len(images), "predict", enabled=not quiet) as bar:
        bar.update(len(images) - len(todo))
        for b in range(0, len(todo), batch):
            idx = todo[b:b + batch]
            for i, image in zip(idx, model.predict(images[idx])):  # errors name the file
                write_image(targets[i], image)
            bar.update(len(idx))
    return len(todo), len(images) - len(todo), targets
