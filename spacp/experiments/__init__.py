"""The paper's experiments as functions of any aligned dataset.

Each takes an :class:`~spacp.datasets.AlignedDataset` (the built-in route, the
Nordland frames of ``spacp fetch nordland``, your own extraction of the Nordland videos) and returns a
:class:`ResultTable`: tidy rows (setting, max F-score, recall at 100% precision) with the
precision-recall curve of every row, ready to print (``to_markdown``), save (``to_json``)
or plot (``plot``).

- :func:`brief_gist_variants`: Fig. 10 (a-d);
- :func:`seqslam_sequence_lengths`: Fig. 11 and 15;
- :func:`parameter_sweep`: Fig. 12 (words, superpixels, translation mass);
- :func:`season_pairs`: Fig. 13;
- :func:`compare_ways`: one test split matched every way a prediction can be used
  (translated database, translated queries), beside both direct baselines and the controls
  (word images without translation, a blur), which the functions above all report;
- :class:`ExperimentRun`: the protocol of one split (fit, predict, word images, every way),
  which the functions above and ``spacp demo`` share.
"""

from ._protocol import ExperimentRun, blur_images, compare_ways, default_predictor, seqslam_matchers, way_summary

# not public (not in __all__): spacp.demo checks its predictor= with it before any work
from ._protocol import check_predictor as check_predictor
from ._table import ResultTable
from .studies import brief_gist_variants, parameter_sweep, season_pairs, seqslam_sequence_lengths

__all__ = [
    "ExperimentRun", "ResultTable", "blur_images", "brief_gist_variants", "compare_ways", "default_predictor",
    "parameter_sweep", "season_pairs", "seqslam_matchers", "seqslam_sequence_lengths",
    "way_summary",
]
