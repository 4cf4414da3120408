"""How close predictions come to the real target images (issue 4, point 6).

Trains summer -> winter on the first part of the built-in route (and, with --data, on the
first 14 pairs of the shared 854x480 Nordland frames) and reports, on the held-out frames,
the mean absolute difference to the real winter frames in Lab and after OpenSeqSLAM-style
patch normalisation (64x32 thumbnails), for the summer input itself, the full-distribution
prediction, the WTA prediction and the winter word image; and the mean colour step across
superpixel boundaries (seams).

    python benchmarks/bench_prediction_quality.py [--data DIR]
"""

import argparse
import os

import cv2
import numpy as np

from spacp import AppearanceChangePredictor
from spacp.datasets import load_nordland, make_route
from spacp.place_recognition._preprocess import patch_normalise, thumbnail


def lab_mad(a, b):
    la = cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2Lab).astype(float)
    lb = cv2.cvtColor(np.ascontiguousarray(b), cv2.COLOR_RGB2Lab).astype(float)
    return np.abs(la - lb).mean()


def pn_mad(a, b):
    pa = patch_normalise(thumbnail(a, (32, 64))).astype(float)
    pb = patch_normalise(thumbnail(b, (32, 64))).astype(float)
    return np.abs(pa - pb).mean()


def seams(image, labels):
    im = image.astype(float)
    r = labels[:, 1:] != labels[:, :-1]
    d = labels[1:] != labels[:-1]
    return np.concatenate([np.abs(im[:, 1:] - im[:, :-1])[r].ravel(),
                           np.abs(im[1:] - im[:-1])[d].ravel()]).mean()


def evaluate(name, train_x, train_y, test_x, test_y, n_segments, n_words):
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=n_segments, vocabulary__n_words=n_words)
    acp.fit(train_x, train_y)
    rows = {"summer input": list(test_x)}
    rows["prediction, mass 1.0"] = acp.predict(test_x)
    acp.set_params(dictionary__mass=0.5)
    rows["prediction, mass 0.5"] = acp.predict(test_x)
    acp.set_params(dictionary__mass="wta")
    rows["prediction, WTA"] = acp.predict(test_x)
    rows["winter word image"] = acp.word_images(test_y, condition="target")
    labels = [acp.segmenter_.transform(x).labels for x in test_x]
    print(f"\n{name}: trained on {len(train_x)} pairs, tested on {len(test_x)}; "
          f"{n_segments} superpixels, {acp.vocabulary_source_.n_words_} / "
          f"{acp.vocabulary_target_.n_words_} words")
    print("| images vs real winter | Lab MAD | patch-normalised MAD | seam step |")
    print("|---|---|---|---|")
    for label, images in rows.items():
        lab = np.mean([lab_mad(p, t) for p, t in zip(images, test_y)])
        pn = np.mean([pn_mad(p, t) for p, t in zip(images, test_y)])
        seam = np.mean([seams(p, l) for p, l in zip(images, labels)]) if "word" not in label else float("nan")
        print(f"| {label} | {lab:.2f} | {pn:.3f} | {seam:.2f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("SPACP_DATA"))
    args = parser.parse_args()
    route = make_route(n_frames=200, image_size=(120, 214), conditions=("summer", "winter"),
                       random_state=0)
    evaluate("built-in route 120x214", list(route["summer"][:150]), list(route["winter"][:150]),
             list(route["summer"][150:]), list(route["winter"][150:]), 300, 625)
    if args.data:
        d = load_nordland("nordland_854x480", data_home=args.data)
        s, w = list(d["summer"]), list(d["winter"])
        evaluate("Nordland 854x480", s[:14], w[:14], s[14:], w[14:], 1000, 10000)


if __name__ == "__main__":
    main()
