"""Place recognition: matchers that find the database frame a query shows.

Every matcher follows one API (:class:`PlaceMatcher`): ``fit(database_images)``,
``decision_function(queries)`` (similarities, higher = more similar), ``predict(queries)``
(:class:`Matches`: the best database index of every query and its score) and
``transform(images)`` (the features).
"""

from .base import Matches, PlaceMatcher
from .brief_gist import BriefGist
from .fabmap import ChowLiuTree, FabMap
from .online import OnlineMatches, OnlineSeqSLAM
from .seqslam import SeqSLAM

__all__ = ["BriefGist", "ChowLiuTree", "FabMap", "Matches", "OnlineMatches", "OnlineSeqSLAM",
           "PlaceMatcher", "SeqSLAM"]
