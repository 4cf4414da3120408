"""The paper's Fig. 9 on real frames
=================================

The paper's Fig. 9 on real frames: train SP-ACP summer -> winter on the first pairs of the
shared 854x480 Nordland frames, predict the others, and save a montage of
query | its word image | WTA prediction | full prediction | target's word image | target.

    python examples/nordland_fig9.py [--data DIR] [--train 14] [--out fig9.png]

DIR holds nordland_854x480/ (default: $SPACP_DATA).
"""

import argparse

import cv2

from spacp import AppearanceChangePredictor
from spacp._imaging import image_grid
from spacp._io import write_image
from spacp.datasets import load_nordland


def main(argv=None):
    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--data", default=None)
    parser.add_argument("--name", default="nordland_854x480")
    parser.add_argument("--train", type=int, default=14)
    parser.add_argument("--rows", type=int, default=3)
    parser.add_argument("--n-superpixels", type=int, default=1000)
    parser.add_argument("--n-words", type=int, default=10000)
    parser.add_argument("--out", default="fig9.png")
    args = parser.parse_args(argv)
    data = load_nordland(args.name, data_home=args.data)
    summer, winter = list(data["summer"]), list(data["winter"])
    acp = AppearanceChangePredictor(random_state=0).set_params(
        segmenter__n_segments=args.n_superpixels, vocabulary__n_words=args.n_words)
    acp.fit(summer[:args.train], winter[:args.train])
    queries = summer[args.train:][: args.rows]
    targets = winter[args.train:][: args.rows]
    full = acp.predict(queries)
    acp.set_params(dictionary__mass="wta")
    wta = acp.predict(queries)
    own = acp.word_images(queries)
    target_words = acp.word_images(targets, condition="target")
    small = lambda im: cv2.resize(im, (im.shape[1] // 2, im.shape[0] // 2), interpolation=cv2.INTER_AREA)
    rows = [[small(x) for x in r] for r in zip(queries, own, wta, full, target_words, targets)]
    grid = image_grid(rows, col_labels=["query (summer)", "word image", "WTA prediction",
                                        "full prediction", "winter word image", "real winter"])
    write_image(args.out, grid)
    print(f"wrote {args.out} (trained on {args.train} pairs, {acp.vocabulary_source_.n_words_} "
          f"summer words, {acp.vocabulary_target_.n_words_} winter words)")


if __name__ == "__main__":
    main()
