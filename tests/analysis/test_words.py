"""GloVe word vectors of class names."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.words import word_vector, word_vectors, words_of
from trainables.errors import UserError


def cos(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))


def test_known_relations():
    cow, sheep, guitar, violin = word_vectors(["cow", "sheep", "guitar", "violin"])
    assert cos(cow, sheep) > cos(cow, guitar) + 0.3
    assert cos(guitar, violin) > cos(guitar, sheep)
    assert word_vectors(["cow", "sheep"]).shape == (2, 50)


def test_compound_names():
    assert words_of("car_(sedan)") == ["car", "sedan"]
    assert words_of("hot-air_balloon") == ["hot", "air", "balloon"]
    car = word_vector("car_(sedan)")
    assert car.shape == (50,) and car.dtype == np.float32
    assert np.allclose(car, (word_vector("car") + word_vector("sedan")) / 2)
    truck = word_vector("pickup_truck")
    assert np.allclose(truck, word_vector("Pickup Truck"))
    assert cos(car, truck) > cos(car, word_vector("penguin"))


def test_unknown_name():
    with pytest.raises(UserError, match="'xqzzv_blorpt' has no word in GloVe"):
        word_vector("xqzzv_blorpt")
    # a name with one known word uses that word alone
    assert np.allclose(word_vector("xqzzv_swan"), word_vector("swan"))
