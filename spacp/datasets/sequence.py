"""The image sequence types, where they were first public.

They live in :mod:`spacp._sequence`, in the bottom layer with the other data types
(docs/architecture.md), since every stage uses them; ``spacp.datasets.ImageSequence`` and
``spacp.datasets.sequence.ImageSequence`` keep working.
"""

from .._sequence import AlignedDataset, ImageSequence

__all__ = ["ImageSequence", "AlignedDataset"]
