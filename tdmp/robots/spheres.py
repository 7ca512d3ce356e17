"""A conservative sphere model of a link: every triangle of its geometry inside one sphere.

:func:`fit_link_spheres` clusters the triangles (k-means on their centroids) and gives each
cluster the smallest enclosing ball of its vertices (Bădoiu-Clarkson for the center, the exact
farthest vertex for the radius), so the union of the spheres contains the link: a sphere clear
of an obstacle by ``c`` means the link is too.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_link_spheres", "spheres_for", "subdivide"]


#: Bădoiu-Clarkson iterations for each sphere's center (the radius is then the exact
#: farthest vertex, so the sphere contains its triangles whatever the center).
_BALL_ITERATIONS = 400


_KMEANS_ITERATIONS = 30


# ----------------------------------------------------------------------------- spheres
def subdivide(triangles, max_edge: float) -> np.ndarray:
    """Split triangles at the midpoint of their longest edge until no edge exceeds
    ``max_edge``: the pieces cover exactly the same surface."""
    triangles = np.asarray(triangles, dtype=float)
    done = []
    while len(triangles):
        edges = np.linalg.norm(triangles - np.roll(triangles, -1, axis=1), axis=2)  # (m, 3)
        small = edges.max(axis=1) <= max_edge
        done.append(triangles[small])
        big, edges = triangles[~small], edges[~small]
        longest = np.argmax(edges, axis=1)                 # edge i joins vertex i and i+1
        index = np.arange(len(big))
        a = big[index, longest]
        b = big[index, (longest + 1) % 3]
        c = big[index, (longest + 2) % 3]
        middle = (a + b) / 2
        triangles = np.concatenate([np.stack([a, middle, c], axis=1),
                                    np.stack([middle, b, c], axis=1)])
    return np.concatenate(done)


def fit_link_spheres(triangles, n_spheres: int) -> tuple[np.ndarray, np.ndarray]:
    """Spheres whose union contains every triangle: the triangles clustered into
    ``n_spheres`` groups by their centroids (k-means from a farthest-point start, so the
    result is deterministic), each sphere the (near-)smallest ball around its group's
    vertices, enlarged to the farthest one.

    Returns
    -------
    centers : ndarray, shape (m, 3)
    radii : ndarray, shape (m,)
        ``m <= n_spheres`` (empty groups are dropped).
    """
    triangles = np.asarray(triangles, dtype=float)
    # Small pieces, so that a cluster's ball need not reach along a long sliver.
    span = np.ptp(triangles.reshape(-1, 3), axis=0).max()
    triangles = subdivide(triangles, span / (4 * max(1, int(n_spheres))))
    centroids = triangles.mean(axis=1)
    n_spheres = max(1, min(int(n_spheres), len(centroids)))
    seeds = [int(np.argmax(np.linalg.norm(centroids - centroids.mean(axis=0), axis=1)))]
    nearest = np.linalg.norm(centroids - centroids[seeds[0]], axis=1)
    while len(seeds) < n_spheres:
        seeds.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, np.linalg.norm(centroids - centroids[seeds[-1]], axis=1))
    means = centroids[seeds]
    for _ in range(_KMEANS_ITERATIONS):
        group = np.argmin(np.linalg.norm(centroids[:, None] - means[None], axis=2), axis=1)
        means = np.array([centroids[group == k].mean(axis=0) if np.any(group == k)
                          else means[k] for k in range(n_spheres)])
    centers, radii = [], []
    for k in range(n_spheres):
        points = triangles[group == k].reshape(-1, 3)
        if not len(points):
            continue
        center = points.mean(axis=0)
        for i in range(_BALL_ITERATIONS):
            far = points[np.argmax(np.linalg.norm(points - center, axis=1))]
            center = center + (far - center) / (i + 2)
        centers.append(center)
        radii.append(float(np.max(np.linalg.norm(points - center, axis=1))) * (1 + 1e-9))
    return np.array(centers), np.array(radii)



def spheres_for(triangles: np.ndarray, width: float) -> int:
    """Two spheres per width of the link's length (at least 1): each sphere then covers a
    slab half as long as the link is wide, within about 12 % of the width's half."""
    vertices = triangles.reshape(-1, 3)
    centered = vertices - vertices.mean(axis=0)
    spans = np.ptp(centered @ np.linalg.svd(centered, full_matrices=False)[2].T, axis=0)
    return max(1, int(round(2 * spans[0] / max(spans[1], width, 1e-12))))
