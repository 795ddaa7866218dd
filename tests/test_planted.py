"""The planted-error catalogues (tests/planted) still apply to the code: each plant's text is in its file
exactly once, and its tests exist. Running them is `python tests/run_planted.py` (slow: one pytest a plant)."""

from __future__ import annotations

import pytest

from planted import ROOT, catalogue

PLANTS = catalogue()


def test_plant_names_are_unique():
    names = [p.name for p in PLANTS]
    assert len(names) == len(set(names))


@pytest.mark.parametrize("plant", PLANTS, ids=[p.name for p in PLANTS])
def test_the_plant_applies_and_names_existing_tests(plant):
    text = (ROOT / plant.path).read_text()
    assert text.count(plant.old) == 1, f"{plant.path} holds the planted text {text.count(plant.old)} times"
    assert plant.old != plant.new and plant.tests
    for node in plant.tests:
        file, _, name = node.partition("::")
        source = (ROOT / file).read_text()
        assert not name or f"def {name.split('[')[0]}(" in source, f"{node} does not exist"
