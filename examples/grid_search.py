"""Grid search scored by place recognition
=======================================

Grid search over SP-ACP's parameters, scored by place recognition (SeqSLAM's max F-score),
with a cache so that settings sharing a superpixel count segment every image once.

    python examples/grid_search.py [--frames 160] [--size 60 107] [--cache spacp-cache]
"""

import argparse

from sklearn.model_selection import GridSearchCV, KFold

from spacp import AppearanceChangePredictor
from spacp.datasets import make_route
from spacp.metrics import PlaceRecognitionScorer
from spacp.place_recognition import SeqSLAM


def main(argv=None):
    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--frames", type=int, default=160)
    parser.add_argument("--size", type=int, nargs=2, default=(60, 107))
    parser.add_argument("--cache", default="spacp-cache")
    parser.add_argument("--n-jobs", type=int, default=None)
    args = parser.parse_args(argv)
    route = make_route(n_frames=args.frames, image_size=tuple(args.size),
                       conditions=("spring", "winter"), random_state=0)
    search = GridSearchCV(
        AppearanceChangePredictor(memory=args.cache, random_state=0),
        {"segmenter__n_segments": [60, 120], "vocabulary__n_words": [81, 256],
         "dictionary__mass": ["wta", 0.5, 1.0]},
        scoring=PlaceRecognitionScorer(SeqSLAM(ds=4)),
        cv=KFold(2, shuffle=False), n_jobs=args.n_jobs,
    )
    search.fit(list(route["spring"]), list(route["winter"]))
    ranked = sorted(zip(search.cv_results_["rank_test_score"], search.cv_results_["params"],
                        search.cv_results_["mean_test_score"]), key=lambda r: r[0])
    print("| rank | superpixels | words | mass | SeqSLAM ds=4 max F |")
    print("|---|---|---|---|---|")
    for rank, params, score in ranked:
        print(f"| {rank} | {params['segmenter__n_segments']} | {params['vocabulary__n_words']} "
              f"| {params['dictionary__mass']} | {score:.3f} |")
    print(f"best: {search.best_params_} (cache in {args.cache}/)")


if __name__ == "__main__":
    main()
