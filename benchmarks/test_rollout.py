"""Batched DMP rollouts and imitation.

1000 rollouts x 1000 steps, 2-D, 25 basis functions, against the bare numpy product the
affine rollout reduces to (the weights times the basis map, what BLAS does at best). Imitation
of one 1000-step demonstration with the rollout map cached (a DMP that has rolled out these
times before) and on a new DMP (the map built first).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import describe

import tdmp

ROLLOUTS, STEPS, BASIS, DIM = 1000, 1000, 25, 2
PRODUCT = "bare numpy product W (2000x25) @ R.T (25x1000)"


@pytest.fixture(scope="module")
def movements():
    rng = np.random.default_rng(0)
    times = np.linspace(0.0, 1.0, STEPS)
    dmp = tdmp.DMP(n_basis=BASIS)
    weights = rng.normal(size=(ROLLOUTS, DIM, BASIS)) * 50
    start, goal = rng.normal(size=(ROLLOUTS, DIM)), rng.normal(size=(ROLLOUTS, DIM))
    matrix = np.ascontiguousarray(dmp.rollout_map(times).basis[0])
    return dmp, weights, start, goal, times, matrix


def test_bare_product(benchmark, movements):
    _, weights, _, _, _, matrix = movements
    flat = weights.reshape(ROLLOUTS * DIM, BASIS)
    describe(benchmark, PRODUCT)
    benchmark.pedantic(lambda: flat @ matrix.T, rounds=21, warmup_rounds=1)


def test_rollout(benchmark, movements):
    dmp, weights, start, goal, times, _ = movements
    describe(benchmark, "tdmp.DMP.rollout, 1000 movements (a (1000, 1000, 2) view)",
             baseline=PRODUCT)
    result = benchmark.pedantic(dmp.rollout, (weights, start, goal, times), rounds=21,
                                warmup_rounds=1)
    assert result.shape == (ROLLOUTS, STEPS, DIM)


def test_rollout_contiguous(benchmark, movements):
    dmp, weights, start, goal, times, _ = movements
    describe(benchmark, "the same, copied to a C-contiguous array", baseline=PRODUCT)
    benchmark.pedantic(lambda: np.ascontiguousarray(dmp.rollout(weights, start, goal, times)),
                       rounds=21, warmup_rounds=1)


def test_map_build(benchmark, movements):
    times = movements[4]
    describe(benchmark, "rollout map of a new DMP (once per times and settings)")
    benchmark.pedantic(lambda: tdmp.DMP(n_basis=BASIS).rollout_map(times), rounds=21,
                       warmup_rounds=1)


def _demonstration(times):
    return np.stack([times, np.sin(np.pi * times)], axis=1)


def test_imitate_cached(benchmark, movements):
    dmp, times = movements[0], movements[4]
    demo = _demonstration(times)
    describe(benchmark, "imitation of one 1000-step demonstration, rollout map cached")
    benchmark.pedantic(dmp.imitate, (times, demo), rounds=21, warmup_rounds=1)


def test_imitate_new(benchmark, movements):
    times = movements[4]
    demo = _demonstration(times)
    describe(benchmark, "the same on a new DMP (its map built first)")
    benchmark.pedantic(lambda: tdmp.DMP(n_basis=BASIS).imitate(times, demo), rounds=21,
                       warmup_rounds=1)
