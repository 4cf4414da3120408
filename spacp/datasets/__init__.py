"""Datasets: the built-in route, image folders and the Nordland videos.

- :func:`make_route` renders the built-in route (the default data of the demo, the
  examples and the tests).
- :func:`load_sequence` and :func:`load_aligned` read frames from folders, lazily.
- :func:`extract_frames` and :func:`nordland_splits` reproduce the paper's Nordland protocol;
  :func:`load_nordland` and :func:`data_home` find the real frames;
  :func:`fetch_nordland` downloads them (verified) from their public source.
- :func:`load_vpr_bench`, :func:`load_vpr_tutorial` and :func:`load_with_positions` read
  the field's dataset layouts with their ground truth (a
  :class:`~spacp.metrics.GroundTruth`); :func:`read_vpr_bench_ground_truth` reads
  VPR-Bench's pickled ``ground_truth_new.npy`` without running code from it.
- :func:`still_frames` finds the frames where the camera stands still (a stop at a
  station, a dark tunnel), which no matcher can place to within a few frames.
"""

from .._sequence import AlignedDataset, ImageSequence
from ._fetch import N_SOURCE_FRAMES as N_SOURCE_FRAMES  # the source's frame count (the CLI)
from ._fetch import TABLE_FRAMES as TABLE_FRAMES  # the frames of the docs' tables (the CLI)
from ._fetch import fetch_nordland
from .benchmarks import load_vpr_bench, load_vpr_tutorial, load_with_positions, read_vpr_bench_ground_truth
from .folders import load_aligned, load_sequence
from .nordland import NordlandSplits, data_home, extract_frames, load_nordland, nordland_splits
from .route import CONDITIONS, make_route
from .still import still_frames

__all__ = [
    "AlignedDataset",
    "CONDITIONS",
    "ImageSequence",
    "NordlandSplits",
    "data_home",
    "extract_frames",
    "fetch_nordland",
    "load_aligned",
    "load_nordland",
    "load_sequence",
    "load_vpr_bench",
    "load_vpr_tutorial",
    "load_with_positions",
    "make_route",
    "nordland_splits",
    "read_vpr_bench_ground_truth",
    "still_frames",
]
