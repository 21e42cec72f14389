"""``islands``: ``config.islands`` independent populations of the Section 3.1 ES on the same bank.

The ensemble is the best model of each island: genuinely different models,
where the top five of one population are near-copies.
"""

from __future__ import annotations

from .evolution import EvolutionStrategy


class IslandsStrategy(EvolutionStrategy):
    name = "islands"
    description = "five ES populations"
