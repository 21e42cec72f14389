"""Shared fixtures: learned actors are learned once per session."""

import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

# The helper actors in tests/helper_actors.py are importable as MODULE:NAME.
sys.path.insert(0, str(Path(__file__).parent))

# A local Ray instance without tokens, set before anything imports Ray (Ray 2.61 reads it then).
os.environ.setdefault("RAY_AUTH_MODE", "disabled")

# A suite started in the background by a non-interactive shell (`make test &`) ignores SIGINT, and
# so would every robotom process the tests start (robotom respects an ignored SIGINT): the tests that
# send Ctrl-C need it handled, as in a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def learned_actor():
    """``learned_actor(env, seed=0)``: the actor ``learn_actor`` makes from ``default_rng(seed)``.

    Returns ``(controller, record)``; each (world, seed) is learned once per session.
    """
    from robotom.actor_learning import learn_actor
    from robotom.worlds import make_world

    cache = {}

    def get(env, seed=0):
        if (env, seed) not in cache:
            cache[env, seed] = learn_actor(make_world(env), np.random.default_rng(seed))
        return cache[env, seed]

    return get
