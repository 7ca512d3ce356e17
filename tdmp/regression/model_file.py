"""The model file format: an ``.npz`` archive of the fitted arrays beside a JSON string
``meta`` (format name and version, method, settings, DMP settings, dimensions, the content's
digest), so that it loads with ``allow_pickle=False``; :func:`tdmp.models.load_model` reads
it back (it sits above every generaliser, as :func:`tdmp.models.make_estimator` does)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..util.io import from_json, to_json, write_npz

__all__ = ["MODEL_FORMAT", "MODEL_VERSION", "READABLE_VERSIONS", "model_digest", "write_model_file"]


MODEL_FORMAT = "tdmp-model"
#: 2: with the content's digest (``meta["digest"]``), checked when the file is read; files
#: of version 1 (before the digest) still load, as they were written.
#: 3: task models (model switching's local ones too) record ``kernel_search``
#: (``TaskOrientedRegression(parameters="kernels")``); :func:`tdmp.models.migrated` brings
#: older files to it.
#: 4: task models (model switching's local ones too) record ``end_configuration``; files
#: of version 3 or before get ``"regressed"``, how they were fitted.
#: 5: settings and fitted fields spelt one way (``optimise_kernels``, ``kernels_optimised``,
#: ``optimise``, ``regularisation``); older files' US spellings are renamed when read.
MODEL_VERSION = 5
#: Model file versions this tdmp reads.
READABLE_VERSIONS = (1, 2, 3, 4, 5)


def model_digest(meta: dict, arrays: dict) -> str:
    """SHA-256 of a model file's content: its metadata (as JSON, keys sorted, without the
    digest) and every array (name, dtype, shape and bytes, by name). A file edited after it
    was written (weights scaled, an array of another shape, a field removed) no longer has
    it, and its claims (a verified or certified clearance) are not trusted."""
    import hashlib

    digest = hashlib.sha256()
    plain = {key: value for key, value in meta.items() if key != "digest"}
    digest.update(json.dumps(to_json(plain), sort_keys=True, allow_nan=False).encode())
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def write_model_file(model, path) -> Path:
    """Write the fitted ``model`` to an ``.npz`` model file at ``path`` (atomically): its
    metadata as JSON (with the digest of the whole content, :func:`model_digest`) beside
    its fitted arrays."""
    meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "method": model.method,
            "params": model.model_params(), "dmp": model.dmp_.get_params(),
            "query_dim": model.query_dim_, "dim": model.dim_,
            "goal_regressed": model.goal_regressed_, "fitted": model.fitted_info()}
    arrays = {f"fitted_{key}": value for key, value in model.fitted_arrays().items()}
    if model.is_pose:
        meta["orientation"], orientation = model.orientation_.to_file()
        arrays |= {f"orientation_{key}": value for key, value in orientation.items()}
    arrays = {key: np.asarray(value) for key, value in arrays.items()} | {
        "times": np.asarray(model.times_)}
    # the digest of what is written, JSON as it will be read back
    meta = from_json(json.loads(json.dumps(to_json(meta), allow_nan=False)))
    meta["digest"] = model_digest(meta, arrays)
    return write_npz(path, meta=np.array(json.dumps(to_json(meta), allow_nan=False)),
                     **arrays)
