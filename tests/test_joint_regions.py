"""Fig. 4's measures of where solutions lie in joint space, and the verdict built on them."""

from __future__ import annotations

import numpy as np
import pytest

from cablerepro import joint_regions as jr
from cablerepro import verdicts
from cablerepro.verdicts import DOES_NOT, HOLDS, UNDECIDED


def _spot(centre, n, rng, sd=1.0):
    return rng.normal(centre, sd, (n, 3)).clip(np.asarray(centre) - 4, np.asarray(centre) + 4)


@pytest.fixture
def rng():
    return np.random.default_rng(3)


def test_cubes_clip_to_the_range_and_bad_input_is_named():
    assert jr.cell_index(np.array([[-90.0, -90.0, -90.0]])) == 0
    inside = jr.cell_index(np.array([[89.9, 89.9, 89.9]]))
    assert jr.cell_index(np.array([[400.0, 95.0, 90.0]])) == inside  # far outside: its edge
    with pytest.raises(ValueError, match="end in 3 joints"):
        jr.cell_index(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        jr.cell_index(np.array([[0.0, np.nan, 0.0]]))


def test_crowding_is_one_for_a_spot_and_zero_for_runs_cubes_apart(rng):
    assert jr.crowding(_spot([5, 5, 5], 50, rng, sd=0.5)) == pytest.approx(1.0)
    apart = np.array([[-85 + 30 * i, 0, 0] for i in range(6)], float)
    assert jr.crowding(apart) == 0.0
    two = np.concatenate([_spot([-40, 0, 0], 30, rng), _spot([40, 0, 0], 30, rng)])
    assert jr.crowding(two) == pytest.approx(29 / 59, abs=0.02)
    with pytest.raises(ValueError, match="at least 2 runs"):
        jr.crowding(apart[:1])


def test_the_statistics_reduce_the_runs_axis_of_a_batch(rng):
    batch = rng.uniform(-90, 90, (5, 40, 3))
    for stat in (jr.crowding, jr.occupied_cells, jr.locations):
        assert np.allclose(stat(batch, axis=1), [stat(b) for b in batch])
    ik = rng.uniform(-30, 30, (100, 3))
    assert np.allclose(jr.ik_share(batch, ik, axis=1), [jr.ik_share(b, ik) for b in batch])


def test_locations_count_groups_of_touching_cubes_with_enough_runs(rng):
    two = np.concatenate([_spot([-40, 0, 0], 50, rng), _spot([40, 0, 0], 50, rng)])
    assert jr.locations(two) == 2
    stray = np.concatenate([two, [[0.0, 80.0, 80.0]]])  # 1 run of 101: under 5 %, no location
    assert jr.locations(stray) == 2
    assert jr.occupied_cells(stray) == jr.occupied_cells(two) + 1


def test_ik_share_is_the_share_of_the_ik_cubes_reached(rng):
    ik = np.array([[-45.0, 5.0, 5.0], [45.0, 5.0, 5.0]])  # two cubes
    assert jr.ik_share(_spot([-45, 5, 5], 20, rng, sd=0.5), ik) == 0.5
    assert jr.ik_share(_spot([0, -60, 0], 20, rng, sd=0.5), ik) == 0.0
    with pytest.raises(ValueError, match="IK region is empty"):
        jr.ik_share(ik, np.zeros((0, 3)))


def test_the_region_verdict_comes_out_each_way(rng):
    region = rng.uniform(-70, 70, (200, 3))
    spots = np.concatenate([_spot([-40, 10, 20], 100, rng), _spot([35, -20, 50], 100, rng)])
    crowd, several = verdicts.solutions_region_test(region, spots, seed=1)
    assert (crowd.verdict, several.verdict) == (HOLDS, HOLDS)
    assert crowd.a > crowd.b and several.a == 2
    crowd, several = verdicts.solutions_region_test(spots, region, seed=1)  # BBO the narrow one
    assert crowd.verdict == DOES_NOT and crowd.reason == "reverse"
    crowd, _ = verdicts.solutions_region_test(region, rng.uniform(-70, 70, (200, 3)), seed=1)
    assert crowd.verdict == DOES_NOT and crowd.reason == "no effect"
    _, one = verdicts.solutions_region_test(region, _spot([0, 0, 0], 200, rng, sd=0.5), seed=1)
    assert one.verdict == DOES_NOT and one.a == 1
    few = np.concatenate([_spot([-40, 0, 0], 3, rng), rng.uniform(-70, 70, (3, 3))])
    crowd, _ = verdicts.solutions_region_test(rng.uniform(-70, 70, (6, 3)), few, seed=1)
    assert crowd.verdict == UNDECIDED
    assert "start 2: " in verdicts.solutions_region_test(region, spots, start="start 2")[0].claim
