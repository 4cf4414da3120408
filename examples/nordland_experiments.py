"""The paper's experiments on the Nordland frames
==============================================

The paper's experiments on aligned frames (by default the Nordland 64x32 frames of the docs'
tables): train on the first pairs, evaluate on the rest, print and save the tables.

    python examples/nordland_experiments.py [--data DIR] [--train 600] [--out results]
        [--frames N] [--only seqslam brief pairs sweep]

DIR holds one sub-folder per condition (or a nordland_64x32/ folder). Default: frames 17-1799
of nordland_64x32/ in the data home ($SPACP_DATA, else the cache folder), which one command
downloads: `spacp fetch nordland`.
"""

import argparse
from pathlib import Path

from spacp import experiments
from spacp._io import write_bytes_atomic
from spacp.datasets import load_aligned, load_nordland

RUNS = {
    "seqslam": experiments.seqslam_sequence_lengths,
    "brief": experiments.brief_gist_variants,
    "pairs": experiments.season_pairs,
    "sweep": experiments.parameter_sweep,
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--data", default=None)
    parser.add_argument("--train", type=int, default=600)
    parser.add_argument("--frames", type=int, default=None, help="use only the first frames")
    parser.add_argument("--out", default="results")
    parser.add_argument("--only", nargs="+", choices=sorted(RUNS), default=sorted(RUNS))
    parser.add_argument("--n-jobs", type=int, default=None)
    args = parser.parse_args(argv)
    if args.data:
        data = Path(args.data)
        if (data / "nordland_64x32").is_dir():
            data = data / "nordland_64x32"
        dataset = load_aligned(data)
    else:  # the 1,783 pairs of the docs' tables, from the data home (spacp fetch nordland)
        dataset = load_nordland(frames=range(17, 1800))
    if args.frames:
        dataset = dataset.subset(slice(0, args.frames))
    out = Path(args.out)
    for name in args.only:
        table = RUNS[name](dataset, train=args.train, memory=str(out / "cache"),
                           n_jobs=args.n_jobs)
        text = f"## {table.name}\n\n{table.to_markdown()}\n"
        print(text)
        write_bytes_atomic(out / f"{table.name}.md", text.encode())
        write_bytes_atomic(out / f"{table.name}.json", table.to_json(indent=1).encode())


if __name__ == "__main__":
    main()
