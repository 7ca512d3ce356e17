"""Estimator conventions: get_params rebuilds an equal object, set_params checks and returns it,
and the command line's --param reaches every setting."""

import json

import numpy as np
import pytest

import tdmp
from tdmp.app.cli import main
from tdmp.util.params import parse_settings

#: Per class: settings that differ from the defaults, a setting to change with set_params,
#: and a value its constructor refuses.
CASES = {
    tdmp.KernelRegression: ({"bandwidth": [0.7], "outside": "error"},
                            ("bandwidth_factor", 3.0), ("outside", "wrap")),
    tdmp.RBFRegression: ({"n_kernels": 4, "criterion": "trajectory"}, ("ridge", 1e-6),
                         ("n_kernels", 0)),
    tdmp.TaskOrientedRegression: ({"beta": 0.3, "steps": ["feasibility", "free"],
                                   "optimise_kernels": True},
                                  ("max_rounds", 3), ("steps", ["nonsense"])),
    tdmp.ModelSwitching: ({"m_step": "lwr",
                           "task_model": tdmp.TaskOrientedRegression(max_rounds=2),
                           "steps": ["cells"]}, ("p_min", 0.3), ("sigma", -1.0)),
    tdmp.QPRefinement: ({"beta": 0.2, "osqp": {"max_iter": 500}}, ("penalty", 10.0),
                        ("beta", 2.0)),
    tdmp.PI2: ({"variant": "pibb", "n_updates": 7, "random_state": 3}, ("exploration", 0.2),
               ("n_updates", 0)),
    tdmp.DMP: ({"n_basis": 9, "goal_scaling": True}, ("stiffness", 50.0), ("n_basis", -2)),
}


def _plain(value):
    """JSON of a setting: an estimator (a meta-estimator's) by its settings."""
    if hasattr(value, "get_params"):
        return [type(value).__name__, value.get_params()]
    return np.asarray(value).tolist()


def same(a, b) -> bool:
    return json.dumps(a, sort_keys=True, default=_plain) == \
        json.dumps(b, sort_keys=True, default=_plain)


@pytest.mark.parametrize("cls", list(CASES), ids=lambda c: c.__name__)
def test_get_params_rebuilds_an_equal_object(cls):
    settings, _, _ = CASES[cls]
    for obj in (cls(), cls(**settings)):
        params = obj.get_params()
        assert same(type(obj)(**params).get_params(), params)
    # what was asked is what is stored (validated, in the same units)
    stored = cls(**settings).get_params()
    assert same({name: stored[name] for name in settings}, settings)


@pytest.mark.parametrize("cls", list(CASES), ids=lambda c: c.__name__)
def test_set_params_checks_like_the_constructor_and_returns_the_object(cls):
    _, (name, value), (bad_name, bad_value) = CASES[cls]
    obj = cls()
    assert obj.set_params(**{name: value}) is obj
    assert same(obj.get_params()[name], value)
    before = obj.get_params()
    with pytest.raises(tdmp.TdmpError) as refused:
        obj.set_params(**{bad_name: bad_value})
    # the constructor's own message, and nothing changed
    with pytest.raises(tdmp.TdmpError) as constructed:
        cls(**{bad_name: bad_value})
    assert str(refused.value) == str(constructed.value)
    assert same(obj.get_params(), before)
    with pytest.raises(tdmp.TdmpError, match="unknown setting.*bogus"):
        obj.set_params(bogus=1)


@pytest.mark.parametrize("text, expected", [
    (["n_kernels=5"], {"n_kernels": 5}), (["m_step=lwr"], {"m_step": "lwr"}),
    (["optimise_kernels=true", "beta=0.25"], {"optimise_kernels": True, "beta": 0.25}),
    (['steps=["feasibility"]'], {"steps": ["feasibility"]}), (["n_kernels=null"],
                                                                {"n_kernels": None}),
    (['osqp={"max_iter": 5}'], {"osqp": {"max_iter": 5}}), (["name=a=b"], {"name": "a=b"}),
])
def test_parse_settings(text, expected):
    assert parse_settings(text) == expected


@pytest.mark.parametrize("text, message", [
    (["n_kernels"], "expected NAME=VALUE"), (["=3"], "expected NAME=VALUE"),
    (["a b=3"], "expected NAME=VALUE"), (["x=1", "x=2"], "given twice")])
def test_parse_settings_refuses(text, message):
    with pytest.raises(tdmp.TdmpError, match=message):
        parse_settings(text)


def test_fit_param_reaches_the_estimator_and_its_model_file(tmp_path, capsys):
    path = str(tdmp.scenarios.scenario_path("boundary"))
    out = tmp_path / "model.npz"
    assert main(["fit", path, "--method", "lwr", "--param", "n_kernels=2", "--param",
                 "criterion=trajectory", "--out", str(out)]) == 0
    model = tdmp.load_model(out)
    assert model.n_kernels_ == 2
    assert model.get_params()["criterion"] == "trajectory"
    assert main(["fit", path, "--method", "lwr", "--param", "kernels=2", "--out",
                 str(tmp_path / "other.npz")]) == 2
    assert "unknown setting(s) kernels" in capsys.readouterr().err
    assert not (tmp_path / "other.npz").exists()


def test_refine_param_reaches_the_refiner(tmp_path, capsys):
    path = str(tdmp.scenarios.scenario_path("boundary"))
    assert main(["refine", path, "--method", "pibb", "--param", "n_updates=3", "--out",
                 str(tmp_path / "r.npz")]) == 0
    # 3 updates of the default 10 rollouts per demonstration, plus the first evaluation
    assert "rollouts" in capsys.readouterr().out
    # one name for one thing: the Python spelling PI2(variant="pibb") works too, and gives
    # the same file as the command line's name for it
    assert main(["refine", path, "--method", "pi2", "--param", "variant=pibb", "--param",
                 "n_updates=3", "--out", str(tmp_path / "t.npz")]) == 0
    with np.load(tmp_path / "r.npz") as short, np.load(tmp_path / "t.npz") as spelled:
        assert str(spelled["method"]) == "pibb"
        assert np.array_equal(short["weights"], spelled["weights"])
    assert main(["refine", path, "--method", "pibb", "--param", "variant=pi2", "--out",
                 str(tmp_path / "s.npz")]) == 2
    assert "pibb: is PI2(variant='pibb'), but variant='pi2' was given too" in \
        capsys.readouterr().err
    assert not (tmp_path / "s.npz").exists()


from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from tdmp.util.io import from_json, to_json  # noqa: E402

JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.text(max_size=6), inner, max_size=4).filter(lambda d: list(d) != ["$float"]),
    max_leaves=20)


def _identical(a, b) -> bool:
    """Equal, with NaN equal to NaN and floats kept apart from ints."""
    if isinstance(a, float) and isinstance(b, float):
        return (np.isnan(a) and np.isnan(b)) or a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_identical(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(map(_identical, a, b))
    return type(a) is type(b) and a == b


@given(JSON_VALUES)
def test_to_json_is_standard_json_and_exact(value):
    text = json.dumps(to_json(value), allow_nan=False)   # raises on NaN or Infinity
    assert _identical(from_json(json.loads(text)), value)


def test_to_json_refuses_the_reserved_object():
    with pytest.raises(tdmp.TdmpError, match="reserved"):
        to_json({"a": [{"$float": "nan"}]})
    assert to_json({"$float": "nan", "b": 1}) == {"$float": "nan", "b": 1}   # not alone


def test_model_files_keep_non_finite_numbers(tmp_path):
    """NaN stays NaN and infinities keep their sign, in a model file of standard JSON."""
    from helpers import planar_problem

    problem = planar_problem(np.linspace(0, 3, 5), None)   # no obstacles: clearance +inf
    model = tdmp.TaskOrientedRegression(n_kernels=2).fit(problem)
    assert model.verified_min_clearance_ == np.inf
    model.rounds_[0]["objective"] = float("nan")
    model.rounds_[0]["grid_min_clearance"] = -np.inf
    model.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as data:
        json.loads(str(data["meta"]), parse_constant=lambda token: pytest.fail(token))
    loaded = tdmp.load_model(tmp_path / "m.npz")
    assert loaded.verified_min_clearance_ == np.inf
    assert np.isnan(loaded.rounds_[0]["objective"])
    assert loaded.rounds_[0]["grid_min_clearance"] == -np.inf


def test_set_params_rebuilds_what_the_constructor_derives():
    """A DMP's basis and caches follow its new settings, and critical damping stays critical:
    the changed object rolls out as a new one with those settings does."""
    times = np.linspace(0.0, 1.0, 50)
    weights = np.random.default_rng(0).normal(size=(2, 10))
    dmp = tdmp.DMP(n_basis=5)
    dmp.rollout(np.zeros((2, 5)), np.zeros(2), np.ones(2), times)      # fills its caches
    dmp.set_params(n_basis=10, stiffness=400.0)
    fresh = tdmp.DMP(n_basis=10, stiffness=400.0)
    assert dmp.resolved_damping == 40.0 and dmp.damping is None
    np.testing.assert_array_equal(dmp.rollout(weights, np.zeros(2), np.ones(2), times),
                                  fresh.rollout(weights, np.zeros(2), np.ones(2), times))
    assert dmp.same_system(tdmp.DMP(n_basis=10, stiffness=400.0, damping=40.0))
    assert not dmp.same_system(tdmp.DMP(n_basis=10, stiffness=400.0, damping=30.0))


def test_random_state_comes_from_the_seed_option(tmp_path, capsys):
    path = str(tdmp.scenarios.scenario_path("boundary"))
    assert main(["fit", path, "--method", "switching", "--param", "random_state=3", "--out",
                 str(tmp_path / "m.npz")]) == 2
    assert "--param random_state: give it as --seed" in capsys.readouterr().err


@pytest.mark.parametrize(("make", "old", "new", "value"), [
    (lambda **kw: tdmp.TaskOrientedRegression(**kw), "optimize_kernels", "optimise_kernels",
     False),
    (lambda **kw: tdmp.RBFRegression(**kw), "optimize", "optimise", True),
    (lambda **kw: tdmp.DMP(**kw), "regularization", "regularisation", 1e-6),
    (lambda **kw: tdmp.QuaternionDMP(**kw), "regularization", "regularisation", 1e-6),
    (lambda **kw: tdmp.CartesianDMP(**kw), "regularization", "regularisation", 1e-6)])
def test_a_renamed_setting_is_still_taken_by_its_old_name_with_a_warning(make, old, new,
                                                                         value):
    """One spelling (issue 42): the US names of settings still work, everywhere a setting
    is given (constructor, set_params, attribute), each with a FutureWarning naming the new
    one; get_params knows the new name only; both names at once are refused."""
    with pytest.warns(FutureWarning, match=f"{old}: renamed {new}"):
        obj = make(**{old: value})
    assert getattr(obj, new) == value
    assert new in obj.get_params() and old not in obj.get_params()
    fresh = make()
    with pytest.warns(FutureWarning, match=f"{old}: renamed {new}"):
        assert fresh.set_params(**{old: value}) is fresh
    assert getattr(fresh, new) == value
    with pytest.warns(FutureWarning, match=f"{old}: renamed {new}"):
        assert getattr(fresh, old) == value
    assigned = make()
    with pytest.warns(FutureWarning, match=f"{old}: renamed {new}") as caught:
        setattr(assigned, old, value)
    assert getattr(assigned, new) == value and old not in vars(assigned)
    assert caught[0].filename == __file__   # the user's line, not tdmp's
    with pytest.raises(tdmp.TdmpError, match=f"{old} is the old name of {new}; give {new} "
                                             f"only"):
        make(**{old: value, new: value})
    with pytest.raises(AttributeError, match="no attribute 'not_a_setting'"):
        fresh.not_a_setting  # noqa: B018


def test_renamed_public_names_and_the_command_line_take_the_old_spelling(tmp_path, capsys):
    import tdmp.models
    import tdmp.util.names

    for module, old, new in [(tdmp, "Generalizer", "Generaliser"),
                             (tdmp.regression.base, "Generalizer", "Generaliser"),
                             (tdmp.models, "GENERALIZERS", "GENERALISERS"),
                             (tdmp.models, "generalizer_class", "generaliser_class"),
                             (tdmp.util.names, "GENERALIZER_NAMES", "GENERALISER_NAMES")]:
        with pytest.warns(FutureWarning, match=f"{old}: renamed .*{new}"):
            assert getattr(module, old) is getattr(module, new)
    with pytest.raises(AttributeError):
        tdmp.models.NOT_A_NAME  # noqa: B018
    path = str(tdmp.scenarios.scenario_path("boundary"))
    capsys.readouterr()
    assert main(["fit", path, "--method", "lwr", "--param", "optimize=false", "--out",
                 str(tmp_path / "m.npz")]) == 0
    assert "tdmp: warning: RBFRegression optimize: renamed optimise" in capsys.readouterr().err
    assert tdmp.load_model(tmp_path / "m.npz").get_params()["optimise"] is False


@pytest.mark.parametrize(("estimator", "settings_module"), [
    ("TaskOrientedRegression", "tdmp.task.settings"),
    ("ModelSwitching", "tdmp.switching.settings"),
    ("PI2", "tdmp.refine.pi2_settings")])
def test_each_solvers_settings_are_one_dataclass_grouped_with_the_defaults_written_once(
        estimator, settings_module):
    """The constructor takes exactly the dataclass's settings, with its defaults; every
    setting stands in one group, the groups in the dataclass's order; ``.settings`` gives
    the checked values, set_params included; the dataclass refuses as the estimator does."""
    import dataclasses
    import importlib
    import inspect

    module = importlib.import_module(settings_module)
    cls = getattr(tdmp, estimator)
    settings_class = type(module.DEFAULTS)
    signature = inspect.signature(cls.__init__).parameters
    assert set(signature) - {"self"} == set(settings_class.names())
    for name in settings_class.names():
        assert signature[name].default == getattr(module.DEFAULTS, name), name
    grouped = [name for names in module.SETTING_GROUPS.values() for name in names]
    assert grouped == list(settings_class.names())
    assert not any(field.init is False and field.name in grouped
                   for field in dataclasses.fields(settings_class))
    model = cls()
    assert model.settings == module.DEFAULTS
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.settings.beta = 0.3
    assert model.set_params(beta=0.25).settings.beta == 0.25
    with pytest.raises(tdmp.TdmpError, match=f"{estimator} beta") as direct:
        settings_class(beta=1.5)
    with pytest.raises(tdmp.TdmpError, match=f"{estimator} beta") as through:
        cls(beta=1.5)
    assert str(direct.value) == str(through.value)


def test_old_names_inside_the_local_models_settings_and_fitted_names_that_are_not_settings(
        tmp_path, capsys):
    """An old setting name in ModelSwitching's task_model dict warns at the user's line and
    reaches the local models; an old *fitted* attribute's name is no setting (one line, exit
    2); reading ``.settings`` does not warn again."""
    import warnings

    with pytest.warns(FutureWarning, match="optimize_kernels: renamed optimise_kernels") as w:
        switching = tdmp.ModelSwitching(task_model={"optimize_kernels": False})
    assert w[0].filename == __file__
    assert switching.local_settings()["optimise_kernels"] is False
    with pytest.warns(FutureWarning):
        older = tdmp.ModelSwitching(task_options={"optimize_kernels": False})
    assert older.task_options == {"optimise_kernels": False}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert older.settings.local["optimise_kernels"] is False
        assert older.settings == older.settings
    with pytest.raises(tdmp.TdmpError, match="unknown setting.*kernels_optimized_"):
        tdmp.ModelSwitching(task_model={"kernels_optimized_": True})
    with pytest.raises(tdmp.TdmpError, match="unknown setting.*kernels_optimized_"):
        tdmp.TaskOrientedRegression().set_params(kernels_optimized_=True)
    path = str(tdmp.scenarios.scenario_path("boundary"))
    assert main(["fit", path, "--method", "task", "--param", "kernels_optimized_=true",
                 "--out", str(tmp_path / "m.npz")]) == 2
    assert "unknown setting(s) kernels_optimized_" in capsys.readouterr().err
    assert not (tmp_path / "m.npz").exists()


def test_a_subclass_keeps_its_parents_renamed_names():
    class Mine(tdmp.RBFRegression):
        renamed = {"kernel_count": "n_kernels"}

    with pytest.warns(FutureWarning, match="optimize: renamed optimise"):
        mine = Mine(optimize=True)
    with pytest.warns(FutureWarning, match="kernel_count: renamed n_kernels"):
        mine.set_params(kernel_count=3)
    assert mine.optimise is True and mine.n_kernels == 3


def test_a_pickle_from_before_a_rename_loads_under_the_new_names():
    import pickle

    model = tdmp.TaskOrientedRegression(optimise_kernels=False)
    old = pickle.dumps(model).replace(b"optimise_kernels", b"optimize_kernels")
    assert b"optimise_kernels" not in old
    loaded = pickle.loads(old)
    assert loaded.optimise_kernels is False and "optimize_kernels" not in vars(loaded)
    assert loaded.get_params() == model.get_params()
