"""Generators keyed by content (src/robotom/seeding.py): what the scene noise and the particles draw from."""

import numpy as np

from robotom.placement import scene_generator
from robotom.seeding import digest, keyed_generator
from robotom.worlds.base import Scene


def test_a_key_names_its_values_and_nothing_else():
    a = np.array([[1.0, 2.0], [np.nan, 4.0]])
    assert digest(a) == digest(a.copy()) == digest(a.astype(np.float32))
    assert digest(a) != digest(np.nan_to_num(a))  # a missing value is not a zero
    assert digest(a) != digest(a + 1e-12)
    assert digest(a[0], a[1]) == digest(a.ravel())  # the values in order, not how they are grouped
    assert len(digest(a)) == 16


def test_each_key_and_entropy_has_its_own_stream_and_keeps_it():
    k, other = digest(np.arange(3.0)), digest(np.arange(4.0))
    first = keyed_generator(7, k).random(5)
    np.testing.assert_array_equal(keyed_generator(7, k).random(5), first)
    assert not np.array_equal(keyed_generator(8, k).random(5), first)
    assert not np.array_equal(keyed_generator(7, other).random(5), first)


def test_a_scene_gets_the_same_noise_wherever_it_stands_in_a_bank():
    lights = np.array([[40.0, 0.0], [0.0, 40.0], [-30.0, 10.0]])
    scene = Scene.make(lights)
    alone = Scene.make(lights[2:])
    np.testing.assert_array_equal(scene_generator([1, 2], scene, 2).random(4), scene_generator([1, 2], alone, 0).random(4))
    assert not np.array_equal(scene_generator([1, 2], scene, 1).random(4), scene_generator([1, 2], scene, 2).random(4))
