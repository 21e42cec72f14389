"""``restarts``: ES islands, and after each estimation phase an island whose
best is ``restart_ratio`` times worse than the best island's starts afresh."""

from __future__ import annotations

from .evolution import EvolutionStrategy


class RestartsStrategy(EvolutionStrategy):
    name = "restarts"
    description = "ES islands that restart when stalled"
    restarts = True
