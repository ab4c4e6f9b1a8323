"""Every shipped grid reads: known fields only, and the number of configurations docs/learning.md gives."""

import pytest

from lab.learning.train import GRIDS, read_grid

SIZES = {"capacity": 12, "default": 64, "bundle": 16, "full": 8, "light": 4, "tiny": 2, "wide": 16}


@pytest.mark.parametrize("name", sorted(SIZES))
def test_each_grid_reads_with_its_documented_size(name):
    configs = read_grid(GRIDS / f"{name}.yaml")
    assert len(configs) == SIZES[name]
    assert len({c.name for c in configs}) == len(configs), "two configurations share a run name"


def test_every_grid_file_is_listed():
    assert {p.stem for p in GRIDS.glob("*.yaml")} == set(SIZES)


def test_the_wide_grid_is_the_32_unit_cross_entropy_half_of_the_default():
    default = {c.name for c in read_grid(GRIDS / "default.yaml")}
    wide = read_grid(GRIDS / "wide.yaml")
    assert all(c.hidden == 32 and c.loss == "ce" for c in wide)
    assert {c.name for c in wide} <= default
