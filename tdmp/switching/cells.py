"""The query boxes of model switching: cells, member boxes and the query metric.

Each local model of :class:`tdmp.ModelSwitching` is fitted and checked on a box of the query
domain: in EM over its *member box* (:func:`member_box`), after EM over its *cell*
(:func:`model_cells`), the region where it owns the nearest training query in the movements'
own query metric (:func:`query_metric`). Queries here are normalised to [0, 1] over the
task's ``query_bounds`` (:func:`normalised`), as eq. 24's prior reads them.
"""

from __future__ import annotations

import numpy as np

from ..util.choices import TIE_TOLERANCE, nearest
from ..util.grid import query_grid

__all__ = ["interior", "member_box", "model_cells", "normalised", "query_metric",
           "widened_box"]


def normalised(queries, bounds: np.ndarray) -> np.ndarray:
    """``queries`` (n, k) mapped to [0, 1] over ``bounds`` (k, 2)."""
    return (np.atleast_2d(queries) - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])


def interior(z: np.ndarray) -> np.ndarray:
    """Which samples lie within the other samples' range in every query dimension.

    A sample on the others' boundary (a regular grid, an axis that does not vary) is inside.
    """
    inside = np.ones(len(z), dtype=bool)
    slack = TIE_TOLERANCE * max(1.0, float(np.abs(z).max()))
    for j in range(len(z)):
        others = np.delete(z, j, axis=0)
        inside[j] = np.all((z[j] >= others.min(axis=0) - slack)
                           & (z[j] <= others.max(axis=0) + slack))
    return inside


def widened_box(points: np.ndarray, bounds: np.ndarray, resolution: int) -> np.ndarray:
    """The box of query ``points`` widened by one step of a ``resolution``-point grid on
    every side, within ``bounds``: shape (k, 2)."""
    step = (bounds[:, 1] - bounds[:, 0]) / max(resolution - 1, 1)
    box = np.stack([points.min(axis=0) - step, points.max(axis=0) + step], axis=1)
    return np.clip(box, bounds[:, :1], bounds[:, 1:])


def model_cells(labels: np.ndarray, k: int, queries: np.ndarray, bounds: np.ndarray,
                resolution: int, scale: np.ndarray) -> list[np.ndarray]:
    """Per model, the query box it is fitted and checked on (its cell).

    The box of the grid queries whose nearest training query (in normalised queries weighed
    by the query metric ``scale``) the model owns, widened by one grid step on every side
    (within ``bounds``): boxes of neighbouring models then overlap, where the bare boxes
    left a strip one grid step wide between them that no model was checked on.

    Parameters
    ----------
    labels : ndarray of int, shape (M,)
        Each training sample's model (-1: none).
    k : int
        The number of models.
    queries : ndarray, shape (M, k_q)
        The training queries.
    bounds : ndarray, shape (k_q, 2)
        The query domain.
    resolution : int
        Grid points per query dimension.
    scale : ndarray, shape (k_q,)
        The query metric (:func:`query_metric`).
    """
    grid = query_grid(bounds, resolution)
    z_grid = normalised(grid, bounds) * scale
    owned = labels >= 0
    z_train = normalised(queries[owned], bounds) * scale
    # a grid query midway between two samples goes to the first, whatever the rounding
    closest = nearest(np.linalg.norm(z_grid[:, None] - z_train[None], axis=2),
                      scale=float(np.linalg.norm(scale)))
    owner = labels[owned][closest]
    cells = []
    for g in range(k):
        points = grid[owner == g]
        cells.append(widened_box(points, bounds, resolution) if len(points)
                     else bounds.copy())
    return cells


def member_box(members: np.ndarray, passing_labels: np.ndarray | None, queries: np.ndarray,
               bounds: np.ndarray, resolution: int) -> np.ndarray:
    """The box of an EM M-step's task model, shape (k, 2).

    The queries of every sample whose movement passes the obstacles the way the model's own
    samples do (in the same component ``passing_labels`` of the passing graph), widened by
    one grid step on every side (within ``bounds``); ``passing_labels=None``: the box of
    the members' own queries, widened.

    Not the model's cell (:func:`model_cells`): in 2-D that box can reach across a singular
    point (the other side's samples all at one end of the second query), and a model held to
    be feasible there bends its movements at its own samples, far beyond the demonstrations'
    task cost at a corner sample, which then leaves the model and splits its side in two
    (docs/switching.md). Not its own samples' box alone either: samples of its side outside
    that box, cut off in the neighbour graph, are then scored on an extrapolation and stay a
    model of their own.
    """
    if passing_labels is None:
        return widened_box(queries[members], bounds, resolution)
    own = set(passing_labels[members].tolist()) - {-1}
    side = np.flatnonzero(np.isin(passing_labels, sorted(own)))
    return widened_box(queries[np.union1d(members, side).astype(int)], bounds, resolution)


def query_metric(z: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per normalised query dimension, how much the movements change along it: shape (k,).

    The norms of the columns of the least-squares linear map from normalised queries ``z``
    (M, k) to the movements' ``weights`` (M, n_w), over the largest (at least 1e-3): a query
    dimension the movements hardly depend on (an obstacle's size beside a goal position) then
    separates the models' cells little. With plain normalised distances a model's cell
    reached across a singular point wherever the second query differed more than the goal
    did, and the model had to be feasible there too. Ones where the map is degenerate.
    """
    design = np.hstack([np.ones((len(z), 1)), z])
    slopes = np.linalg.lstsq(design, weights, rcond=None)[0][1:]
    norms = np.linalg.norm(slopes, axis=1)
    if not np.all(np.isfinite(norms)) or norms.max() <= 0:
        return np.ones(z.shape[1])
    return np.maximum(norms / norms.max(), 1e-3)
