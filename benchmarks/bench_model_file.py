"""The full-size model file: bytes on disk and load time, joblib pickle against spacp's format.

The model is the paper's full size (10,000 words a condition, 159-dimensional
descriptors, 16x16 RGB word patches as the vocabulary stores them, a dictionary of
``--nnz`` stored counts). It is built quickly and faithfully to what ``fit`` makes: a
predictor is fitted through the public path on a few small built-in frames (so every
stage, parameter and attribute is the real one), then each vocabulary's arrays are
replaced by those of a complete 10-ary tree of depth 4 laid out as ``fit`` lays it out
(breadth-first, children contiguous, leaves numbered depth-first: 11,111 nodes), with
random centres and random patches in [0, 1], and the dictionary by random heavy-tailed
pixel counts (lognormal, up to millions, so 32 bits a count) of ``--nnz`` distinct
(source, target) pairs with every word seen. The model is checked by
loading it from spacp's format (every schema check) and predicting a frame.

"before": ``joblib.dump({"format", "spacp_version", "model"}, compress=0)`` and
``joblib.load``, what ``spacp.save``/``spacp.load`` did before the format; "after":
``spacp.save`` and ``spacp.load`` (and ``mmap_mode="r"``). Medians of ``--repeats`` loads
each, the file in the page cache (warm), in this process.

    python benchmarks/bench_model_file.py [--repeats 5] [--nnz 3000000] [--dir DIR]
"""

import argparse
import os
import statistics
import tempfile
import time

import numpy as np


def full_size_model(nnz, seed=0):
    from scipy import sparse

    import spacp
    from spacp.datasets import make_route
    from spacp.vocabulary import _number_leaves

    route = make_route(n_frames=4, image_size=(48, 85), conditions=("summer", "winter"),
                       random_state=seed)
    acp = spacp.AppearanceChangePredictor(random_state=seed).set_params(
        segmenter__n_segments=60, vocabulary__n_words=16)
    acp.fit(list(route["summer"]), list(route["winter"]))
    rng = np.random.default_rng(seed)
    b, depth = 10, 4
    n_nodes = sum(b ** k for k in range(depth + 1))  # 11,111
    first = np.zeros(n_nodes, np.int64)
    count = np.zeros(n_nodes, np.int64)
    inner = sum(b ** k for k in range(depth))  # breadth-first: the first 1,111 are inner
    first[:inner] = 1 + b * np.arange(inner)
    count[:inner] = b
    word = _number_leaves(first, count)
    leaves = np.flatnonzero(word >= 0)
    d = acp.vocabulary_source_.n_features_in_
    for voc in (acp.vocabulary_source_, acp.vocabulary_target_):
        voc.set_params(n_words=10000)
        voc.branching_, voc.n_words_ = b, 10000
        voc.node_centers_ = rng.random((n_nodes, d), dtype=np.float32)
        voc.node_first_child_, voc.node_n_children_, voc.node_word_ = first, count, word
        voc.cluster_centers_ = voc.node_centers_[leaves[np.argsort(word[leaves])]]
        voc.word_counts_ = rng.integers(1, 1000, 10000).astype(np.int64)
        voc.word_patches_ = rng.random((10000, voc.patch_size, voc.patch_size, 3),
                                       dtype=np.float32)
    keys = rng.choice(10000 * 10000, nnz - 10000, replace=False)
    rows = np.concatenate([np.arange(10000), keys // 10000])  # every source word seen
    cols = np.concatenate([rng.integers(0, 10000, 10000), keys % 10000])
    # pixel counts: heavy-tailed (most pairs share a few hundred pixels, some millions)
    values = np.ceil(rng.lognormal(4.0, 2.0, len(rows))).astype(np.int64)
    counts = sparse.csr_matrix((values, (rows, cols)),
                               shape=(10000, 10000), dtype=np.int64)
    counts.sum_duplicates()
    dic = acp.dictionary_
    dic._from_counts(counts, acp.vocabulary_source_.cluster_centers_,
                     acp.vocabulary_target_.cluster_centers_)
    acp.__dict__.pop("_patch_cache", None)
    return acp, route


def _median(function, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        function()
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times), max(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--nnz", type=int, default=3_000_000,
                        help="stored counts of the dictionary (default: 3,000,000, as "
                        "docs/sp_acp.md records for a fitted 10,000-word model)")
    parser.add_argument("--dir", default=None, help="where to write the files (default: a "
                        "temporary folder, removed afterwards)")
    args = parser.parse_args()

    import joblib

    import spacp

    t = time.perf_counter()
    acp, route = full_size_model(args.nnz)
    print(f"built the model in {time.perf_counter() - t:.1f} s: 2 x 10,000 words, "
          f"{acp.dictionary_.counts_.nnz:,} dictionary counts")
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        old, new = os.path.join(tmp, "old.spacp"), os.path.join(tmp, "new.spacp")
        t_old = _median(lambda: joblib.dump({"format": "spacp-model", "spacp_version":
                                             spacp.__version__, "model": acp}, old),
                        args.repeats)
        t_new = _median(lambda: spacp.save(acp, new), args.repeats)
        frame = [route["summer"][0]]
        expected = acp.predict(frame)[0]
        for path, kw in ((new, {}), (new, {"mmap_mode": "r"}), (old, {"trust_pickle": True})):
            np.testing.assert_array_equal(spacp.load(path, **kw).predict(frame)[0], expected)
        rows = [("before: joblib pickle", os.path.getsize(old), t_old,
                 _median(lambda: joblib.load(old), args.repeats)),
                ("after: spacp format", os.path.getsize(new), t_new,
                 _median(lambda: spacp.load(new), args.repeats)),
                ("after: spacp format, mmap_mode='r'", os.path.getsize(new), None,
                 _median(lambda: spacp.load(new, mmap_mode="r"), args.repeats))]
        arrays = sum((e["shape"] and int(np.prod(e["shape"])) * np.dtype(e["dtype"]).itemsize)
                     or 0 for e in spacp.persistence.read_manifest(new)["arrays"].values())
    print(f"array data: {arrays:,} bytes; medians of {args.repeats} (min-max), warm cache")
    print("| file | bytes | save s | load s |")
    print("|---|---|---|---|")
    for name, size, save_t, load_t in rows:
        save_text = "-" if save_t is None else f"{save_t[0]:.3f} ({save_t[1]:.3f}-{save_t[2]:.3f})"
        print(f"| {name} | {size:,} | {save_text} | "
              f"{load_t[0]:.3f} ({load_t[1]:.3f}-{load_t[2]:.3f}) |")


if __name__ == "__main__":
    main()
