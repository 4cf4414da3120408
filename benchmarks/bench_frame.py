"""The cost of predicting one frame: 854x480, 2,500 superpixels, 10,000 words, one core.

Fits a predictor on the first 14 shared real frames (summer -> winter) and times
``predict`` of the others, one frame at a time, and the public stages on the same frames
(segmentation, description, words, painting), medians over ``--repeats`` passes, with
scikit-image's ``slic`` alone on the same frame as the yardstick.

    python benchmarks/bench_frame.py [--data DIR] [--repeats 5]
"""

import argparse
import os
import statistics
import time

import numpy as np


def _median_ms(function, items, repeats):
    times = []
    for _ in range(repeats):
        for item in items:
            t = time.perf_counter()
            function(item)
            times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000, min(times) * 1000, max(times) * 1000


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("SPACP_DATA"))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--segments", type=int, default=2500)
    args = parser.parse_args()
    if not args.data:
        parser.error("give --data (the folder holding nordland_854x480) or set SPACP_DATA")

    import cv2
    import numba
    from skimage.segmentation import slic

    from spacp import AppearanceChangePredictor
    from spacp.datasets import load_nordland
    from spacp.synthesis import paint

    cv2.setNumThreads(1)
    numba.set_num_threads(1)
    data = load_nordland("nordland_854x480", data_home=args.data)
    summer, winter = list(data["summer"]), list(data["winter"])
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=args.segments, vocabulary__n_words=10000)
    acp.fit(summer[:14], winter[:14])
    test = summer[14:]
    acp.predict(test[0])  # the mixed patches are computed once, the kernels compiled

    segs = acp.segmenter_.transform(test)
    feats = [acp.descriptor_.transform(s) for s in segs]
    words = [acp.vocabulary_source_.predict(f) for f in feats]
    patches = acp.vocabulary_target_.word_patches_  # the mixed patch of every source word
    mixed = (acp.dictionary_.translation_matrix() @ patches.reshape(len(patches), -1)
             ).astype(np.float32).reshape((-1,) + patches.shape[1:])
    rows = [
        ("predict (the whole frame)", _median_ms(acp.predict, test, args.repeats)),
        ("segment", _median_ms(acp.segmenter_.transform, test, args.repeats)),
        ("describe", _median_ms(acp.descriptor_.transform, segs, args.repeats)),
        ("words", _median_ms(acp.vocabulary_source_.predict, feats, args.repeats)),
        ("paint", _median_ms(lambda i: paint(segs[i], mixed[words[i]]), range(len(segs)),
                             args.repeats)),
        ("scikit-image slic alone", _median_ms(
            lambda im: slic(im, n_segments=args.segments, compactness=10, start_label=0),
            test, args.repeats)),
    ]
    print(f"| step ({args.segments} superpixels, 854x480, one core) | median ms | min-max |")
    print("|---|---|---|")
    for name, (med, lo, hi) in rows:
        print(f"| {name} | {med:.1f} | {lo:.1f}-{hi:.1f} |")
    print(f"\npredict / scikit-image slic: {rows[0][1][0] / rows[-1][1][0]:.2f}")


if __name__ == "__main__":
    main()
