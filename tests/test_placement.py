"""Placements: what the observer may choose decodes inside the world's ranges."""

import numpy as np

from robotom.placement import decode, placement_dim, random_placements
from robotom.worlds import make_world


def test_placements_decode_inside_the_allowed_ranges():
    world = make_world("car-trap")
    u = np.random.default_rng(0).normal(0.5, 2.0, (500, 4))
    sc = decode(world, u)
    r = np.linalg.norm(sc.lights, axis=1)
    lo, hi = world.light_distance_range
    assert r.min() >= lo - 1e-9 and r.max() <= hi + 1e-9
    rt = np.linalg.norm(sc.traps, axis=1)
    assert rt.min() >= 0.5 * world.trap_distance - 1e-9 and rt.max() <= 1.5 * world.trap_distance + 1e-9


def test_random_placements_are_seeded_and_of_the_worlds_dimension():
    for name, d in (("car", 2), ("car-trap", 4), ("epuck", 2)):
        world = make_world(name)
        assert placement_dim(world) == d
        a = random_placements(world, 7, np.random.default_rng(3))
        np.testing.assert_array_equal(a, random_placements(world, 7, np.random.default_rng(3)))
        assert a.shape == (7, d)
