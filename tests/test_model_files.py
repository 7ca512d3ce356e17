"""Model files (issue 42): a real format version, files of the version before still load,
and a file edited by hand is refused in one line instead of loading with claims that are no
longer its own."""

import json
from pathlib import Path

import numpy as np
import pytest

import tdmp

FIXTURES = Path(__file__).with_name("fixtures")
METHODS = ("kr", "lwr", "task", "switching")


@pytest.fixture(scope="module")
def problem():
    return tdmp.load_problem("irregular")


@pytest.mark.parametrize("version", [1, 2, 4])
@pytest.mark.parametrize("method", METHODS)
def test_files_of_older_versions_still_load_and_generate_as_they_did(problem, method,
                                                                      version):
    """Written by tdmp before the digest (version 1), before task models recorded their
    search over N (version 2) and before the settings were spelt one way (version 4), kept
    in tests/fixtures: they load (migrated, without a warning about an old setting name),
    and their movements are the ones that tdmp generated from them (kept beside them)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        model = tdmp.load_model(FIXTURES / f"model_v{version}_{method}.npz")
    expected = np.load(FIXTURES / f"model_v{version}_generated.npz")
    generated = model.generate(expected["queries"], problem)
    np.testing.assert_allclose(generated.trajectories, expected[method], rtol=0, atol=1e-9)
    task_models = (model.models_ if method == "switching" else
                   [model] if method == "task" else [])
    assert all(local.kernel_search_ == {} for local in task_models)


def test_migration_leaves_current_files_alone_and_brings_version_2_to_5():
    from tdmp.models import migrated
    from tdmp.regression.model_file import MODEL_VERSION

    meta = json.loads(str(np.load(FIXTURES / "model_v2_switching.npz")["meta"]))
    assert meta["version"] == 2
    now = migrated(meta)
    assert now["version"] == MODEL_VERSION == 5 and "kernel_search" not in str(meta)
    assert all(entry["fitted"]["kernel_search"] == {} for entry in now["fitted"]["models"])
    # version 4: the end configuration as the local models were fitted (regressed)
    assert "end_configuration" not in str(meta)
    local = now["params"]["task_model"] or now["params"]["task_options"]
    assert local["end_configuration"] == "regressed"
    assert all(entry["params"]["end_configuration"] == "regressed"
               for entry in now["fitted"]["models"])
    assert migrated(now) is now
    task = migrated(json.loads(str(np.load(FIXTURES / "model_v2_task.npz")["meta"])))
    assert task["params"]["end_configuration"] == "regressed"
    # version 5: one spelling, in the settings, the DMP's settings and the fitted fields
    old = json.loads(str(np.load(FIXTURES / "model_v4_switching.npz")["meta"]))
    assert old["version"] == 4
    text, renamed = json.dumps(old), json.dumps(migrated(old))
    for us, uk in {"optimize_kernels": "optimise_kernels", "kernels_optimized":
                   "kernels_optimised", "regularization": "regularisation"}.items():
        assert f'"{us}"' in text and f'"{us}"' not in renamed and f'"{uk}"' in renamed
    assert task["params"]["optimise_kernels"] == "auto" and "optimize_kernels" not in task[
        "params"]
    lwr = migrated(json.loads(str(np.load(FIXTURES / "model_v4_lwr.npz")["meta"])))
    assert lwr["params"]["optimise"] is False and "optimize" not in lwr["params"]


def test_a_version_3_arm_model_generates_its_end_configuration_as_regressed(tmp_path):
    """A task model of an arm with goal=None written before version 4 (no
    end_configuration in it) was fitted and verified with the end configuration as
    regressed; loaded, it generates those movements, not ones moved onto task_goal."""
    from tdmp.regression.model_file import model_digest
    from tdmp.util.io import from_json, to_json

    approach = tdmp.scenarios.load_scenario("arm_approach")
    problem = approach["problem"]
    model = tdmp.TaskOrientedRegression(end_configuration="regressed").fit(problem)
    path = model.save(tmp_path / "v4.npz")

    def as_version_3(data):
        meta = from_json(json.loads(str(data["meta"])))
        meta["version"] = 3
        del meta["params"]["end_configuration"]
        del meta["digest"]
        meta["digest"] = model_digest(meta, {k: v for k, v in data.items() if k != "meta"})
        data["meta"] = np.array(json.dumps(to_json(meta)))

    old = tdmp.load_model(_edit(path, tmp_path / "v3.npz", as_version_3))
    assert old.end_configuration == "regressed"
    queries = approach["TEST_QUERIES"]
    expected = model.generate(queries)
    np.testing.assert_array_equal(old.generate(queries, problem).trajectories,
                                  expected.trajectories)
    assert expected.task_goal_error.max() > 1e-4


def _edit(path: Path, out: Path, change) -> Path:
    data = dict(np.load(path))
    change(data)
    np.savez(out, **data)
    return out


@pytest.mark.parametrize("edit", [
    "weights times 3", "weights times 1e300", "queries of another width", "field removed",
    "claim changed"])
def test_an_edited_file_is_refused_in_one_line(problem, tmp_path, edit):
    model = tdmp.TaskOrientedRegression().fit(problem)
    path = model.save(tmp_path / "task.npz")
    assert tdmp.load_model(path).verified_

    def change(data):
        meta = json.loads(str(data["meta"]))
        if edit == "weights times 3":
            data["fitted_output_weights"] = data["fitted_output_weights"] * 3
        elif edit == "weights times 1e300":
            data["fitted_output_weights"] = data["fitted_output_weights"] * 1e300
        elif edit == "queries of another width":
            data["fitted_queries"] = np.hstack([data["fitted_queries"]] * 2)
        elif edit == "field removed":
            del meta["fitted"]["verified_min_clearance"]
        else:
            meta["fitted"]["verified_min_clearance"] = 10.0
        data["meta"] = np.array(json.dumps(meta))

    edited = _edit(path, tmp_path / "edited.npz", change)
    with pytest.raises(tdmp.TdmpError) as refused:
        tdmp.load_model(edited)
    assert str(refused.value).count("\n") == 0
    assert "edited after it was written" in str(refused.value)


def test_a_version_1_file_whose_arrays_contradict_its_metadata_is_refused(tmp_path):
    """Version 1 has no digest; what can be checked still is: fitted queries of another
    width than the metadata's query dimension."""
    def change(data):
        data["fitted_queries"] = np.hstack([data["fitted_queries"]] * 2)

    edited = _edit(FIXTURES / "model_v1_kr.npz", tmp_path / "kr.npz", change)
    with pytest.raises(tdmp.TdmpError, match=r"its queries have shape \(\d+, 2\), the metadata "
                                              r"says 1-D queries"):
        tdmp.load_model(edited)


def test_new_files_are_version_5_and_round_trip(problem, tmp_path):
    from tdmp.regression.model_file import MODEL_VERSION

    model = tdmp.RBFRegression().fit(problem)
    path = model.save(tmp_path / "lwr.npz")
    meta = json.loads(str(np.load(path)["meta"]))
    assert meta["version"] == MODEL_VERSION == 5 and len(meta["digest"]) == 64
    loaded = tdmp.load_model(path)
    np.testing.assert_array_equal(loaded.predict([[1.0]], problem).weights,
                                  model.predict([[1.0]]).weights)


@pytest.mark.parametrize(("search", "message"), [
    ({"abc": 1.0}, "kernel_search: 'abc' is not a kernel count"),
    ({"5.0": 1.0}, "kernel_search: '5.0' is not a kernel count"),
    ({"3": [1.0]}, r"kernel_search\[3\]: expected a final objective or a reason, got list"),
    ({"3": True}, r"kernel_search\[3\]: expected a final objective or a reason, got bool"),
    (None, "no kernel_search entry")])
def test_a_task_models_kernel_search_is_checked_when_read(problem, tmp_path, search, message):
    """A writer that got kernel_search wrong (its digest made to match): one line that names
    the entry."""
    from helpers import rewrite_model_file

    path = tdmp.TaskOrientedRegression().fit(problem).save(tmp_path / "task.npz")

    def change(meta, arrays):
        if search is None:
            del meta["fitted"]["kernel_search"]
        else:
            meta["fitted"]["kernel_search"] = search

    with pytest.raises(tdmp.TdmpError, match=message) as refused:
        tdmp.load_model(rewrite_model_file(path, tmp_path / "edited.npz", change))
    assert "\n" not in str(refused.value)
