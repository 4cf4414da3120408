"""Built-in route: render time per frame, and how hard its cross-season matching is.

Prints a table of medians. The matching rows are the share of queries whose patch-normalised
SAD nearest neighbour (64x32 grey thumbnails, OpenSeqSLAM's normalisation) lies within
+-2 frames of the truth: within one condition (a second traversal of the same route) and
across conditions; with ``--nordland`` the same on the real Nordland 64x32 frames.

    python benchmarks/bench_route.py [--frames 300] [--repeats 5] [--nordland DIR]
"""

import argparse
import statistics
import time

import numpy as np
from scipy.spatial.distance import cdist

from spacp.datasets import load_nordland, make_route
from spacp.place_recognition._preprocess import patch_normalise, thumbnail


def _features(seq):
    thumbs = np.stack([thumbnail(f, (32, 64)) for f in seq])
    return patch_normalise(thumbs).reshape(len(thumbs), -1).astype(np.float64)


def sad_nn_rate(database, queries, tolerance=2):
    d = cdist(_features(queries), _features(database), "cityblock")
    return float(np.mean(np.abs(d.argmin(1) - np.arange(len(queries))) <= tolerance))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--nordland", default=None, help="data home holding nordland_64x32/")
    args = parser.parse_args()

    print("| render | size | ms per frame, all 5 conditions | ms per image |")
    print("|---|---|---|---|")
    for size in ((120, 214), (240, 427), (480, 854)):
        n = 10
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            make_route(n_frames=n, image_size=size, random_state=0)
            times.append((time.perf_counter() - t) / n)
        med = statistics.median(times) * 1000
        print(f"| eager | {size[0]}x{size[1]} | {med:.1f} | {med / 5:.1f} |")
        times = []
        for r in range(args.repeats):
            route = make_route(n_frames=n, image_size=size, conditions=("winter",), lazy=True,
                               random_state=r)
            t = time.perf_counter()
            for i in range(n):
                route["winter"][i]
            times.append((time.perf_counter() - t) / n)
        med = statistics.median(times) * 1000
        print(f"| lazy, one condition | {size[0]}x{size[1]} | - | {med:.1f} |")

    print()
    print("| data | database | queries | SAD NN within +-2 frames |")
    print("|---|---|---|---|")
    for seed in (0, 1, 2):
        kw = dict(n_frames=args.frames, image_size=(120, 214), random_state=seed)
        a, b = make_route(**kw), make_route(traversal=1, **kw)
        for c in a.conditions:
            print(f"| route seed {seed} | {c} | {c} (2nd traversal) | {sad_nn_rate(a[c], b[c]):.3f} |")
        for db, q in (("summer", "winter"), ("winter", "summer"), ("summer", "fall"),
                      ("summer", "night"), ("spring", "winter")):
            print(f"| route seed {seed} | {db} | {q} | {sad_nn_rate(a[db], a[q]):.3f} |")
    if args.nordland:
        d = load_nordland("nordland_64x32", data_home=args.nordland, frames=range(17, 1800))
        for db, q in (("summer", "winter"), ("winter", "summer")):
            print(f"| Nordland 64x32 | {db} | {q} | {sad_nn_rate(d[db], d[q]):.3f} |")


if __name__ == "__main__":
    main()
