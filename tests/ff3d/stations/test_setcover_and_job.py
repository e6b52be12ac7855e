"""The stations' set cover against brute force, its LP bound and greedy fallback, and the
job's route against every order."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from ff3d.stations.job import job_summary, route_length, station_order
from ff3d.stations.setcover import greedy_cover, solve_set_cover


def _brute_force(reach: np.ndarray) -> int:
    """The fewest rows that together cover every coverable column, by trying them all."""
    need = reach.any(axis=0)
    for n in range(1, len(reach) + 1):
        for rows in itertools.combinations(range(len(reach)), n):
            if reach[list(rows)].any(axis=0)[need].all():
                return n
    return 0


@pytest.mark.parametrize("seed", range(12))
def test_the_set_cover_is_the_fewest_bases_brute_force_finds(seed: int) -> None:
    rng = np.random.default_rng(seed)
    C, N = int(rng.integers(3, 9)), int(rng.integers(4, 14))
    reach = rng.random((C, N)) < rng.uniform(0.2, 0.5)
    score = rng.random(C)
    sc = solve_set_cover(reach, score, time_limit_s=10.0)
    best = _brute_force(reach)
    assert sc.count == best and sc.optimal and sc.method == "integer program"
    covered = reach[list(sc.chosen)].any(axis=0) if sc.chosen else np.zeros(N, bool)
    assert covered[reach.any(axis=0)].all()
    # the LP relaxation bounds the count from below, and its ceiling is the bound
    assert sc.lp_bound <= best + 1e-9
    assert sc.lower_bound == math.ceil(sc.lp_bound - 1e-6) <= best
    assert len(greedy_cover(reach)) >= best


def test_the_lp_bound_is_fractional_where_the_cover_is_not() -> None:
    # three bases each reaching two of three targets: any two cover, the LP takes 1/2 each
    reach = np.array([[1, 1, 0], [0, 1, 1], [1, 0, 1]], dtype=bool)
    sc = solve_set_cover(reach)
    assert sc.count == 2 and sc.lp_bound == pytest.approx(1.5)
    assert sc.lower_bound == 2 and sc.gap == pytest.approx(2 / 1.5 - 1)


def test_ties_go_to_the_better_scored_bases() -> None:
    reach = np.array([[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1]], dtype=bool)
    sc = solve_set_cover(reach, np.array([0.2, 0.9, 0.8, 0.1]))
    assert sorted(sc.chosen) == [1, 2]


def test_targets_nobody_reaches_are_left_out_of_the_program() -> None:
    reach = np.array([[1, 0, 0], [0, 1, 0]], dtype=bool)  # the last target: nobody
    sc = solve_set_cover(reach)
    assert sc.count == 2 and sc.optimal
    assert solve_set_cover(np.zeros((3, 4), dtype=bool)).count == 0


def test_past_the_time_limit_the_cover_still_covers() -> None:
    rng = np.random.default_rng(7)
    reach = rng.random((60, 300)) < 0.06
    sc = solve_set_cover(reach, time_limit_s=1e-6)
    assert reach[list(sc.chosen)].any(axis=0)[reach.any(axis=0)].all()
    assert sc.count >= sc.lower_bound
    if not sc.optimal:
        assert "time limit" in sc.method


@pytest.mark.parametrize("seed", range(6))
def test_the_route_is_the_shortest_through_every_station(seed: int) -> None:
    rng = np.random.default_rng(seed)
    P = np.c_[rng.uniform(0, 10, (7, 2)), np.zeros(7)]
    order = station_order(P)
    assert sorted(order) == list(range(7))
    best = min(route_length(P, list(p)) for p in itertools.permutations(range(7)))
    assert route_length(P, order) == pytest.approx(best, abs=1e-9)


def test_the_job_adds_cycles_moves_and_set_ups() -> None:
    P = np.array([[0.0, 0, 0], [3.0, 0, 0], [1.0, 0, 0]])
    job = job_summary(
        P, [100.0, 200.0, 50.0], [1.0, 2.0, 0.5], 6.0, move_speed_mps=0.5, setup_s=60.0
    )
    assert job["order"] in ([0, 2, 1], [1, 2, 0])
    assert job["route_m"] == pytest.approx(3.0)
    assert job["move_time_s"] == pytest.approx(6.0)
    assert job["total_time_s"] == pytest.approx(350.0 + 6.0 + 180.0)
    assert job["paint_l"] == pytest.approx(3.5)
    assert job["m2_per_h"] == pytest.approx(6.0 / job["total_time_s"] * 3600)
    assert [m["distance_m"] for m in job["moves"]] == pytest.approx(
        [1.0, 2.0] if job["order"][0] == 0 else [2.0, 1.0]
    )
