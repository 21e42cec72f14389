"""``paper``: Sections 3.1-3.3 as published.

One population of 20 evolved by the Section 3.1 ES with initial step size
0.05 and weights from U[-0.2, 0.2]; the ensemble is its top five with equal
votes (no fitness gate). Measured on the car world, that single population
stalls in about half of the runs and its top five are near-copies of one
model (README, "Choosing the default").
"""

from __future__ import annotations

from typing import Any

from ..es import ESConfig
from .evolution import EvolutionStrategy


class PaperStrategy(EvolutionStrategy):
    name = "paper"
    description = "the published single-population ES"

    def preset(self) -> dict[str, Any]:
        return {"strategy": self.name, "es": ESConfig(), "ensemble_tolerance": None}

    def n_islands(self, config: Any) -> int:
        return 1
