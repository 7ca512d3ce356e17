import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def smooth_demo(rng, times, d=2, n_modes=3):
    """A random smooth rest-to-rest movement: minimum-jerk base plus sine bumps that vanish
    with their first derivative at both ends."""
    u = (times - times[0]) / (times[-1] - times[0])
    s = u**3 * (10 - 15 * u + 6 * u**2)
    start, goal = rng.normal(size=d) * 2, rng.normal(size=d) * 2
    path = start + s[:, None] * (goal - start)
    for k in range(1, n_modes + 1):
        path += rng.normal(size=d) * np.sin(np.pi * k * s)[:, None] ** 2 / k
    return path


def pytest_collection_modifyitems(items):
    """Tests skipped without the robots extra carry the ``robots`` marker too, so that CI can
    run them alone once the extra is installed (``pytest -m robots``)."""
    for item in items:
        if any(mark.kwargs.get("reason", "").startswith("needs the robots extra")
               for mark in item.iter_markers("skipif")):
            item.add_marker(pytest.mark.robots)
