"""``get_params`` and ``set_params`` derived from the constructor's signature (scikit-learn's
convention), and ``NAME=VALUE`` settings from the command line.

Every setting a constructor accepts is stored under its own name, so the settings can be read
back from the signature instead of from a hand-written list that drifts when a parameter is
added. The constructor is the one place a setting is validated: ``set_params`` builds a new
object from the changed settings (so the same checks run, with the same messages) and copies
its settings over.

A class renames a setting or a fitted attribute by listing it in ``renamed`` (old name ->
new name): the constructor, ``set_params``, :func:`check_setting_names` and attribute
access (a property under the old name) then take the old name too, with a
:class:`FutureWarning` that names the new one; ``get_params`` and the model files know the
new names only.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import inspect
import json
import sys
import warnings

from .validation import TdmpError

__all__ = ["Parameterised", "Settings", "check_setting_names", "old_module_names",
           "parse_settings", "renamed_names", "renamed_settings", "user_stacklevel",
           "warn_renamed", "with_new_names"]


def renamed_names(cls) -> dict:
    """Old name -> new name of the settings and fitted attributes ``cls`` renamed."""
    return getattr(cls, "renamed", {})


def renamed_settings(cls) -> dict:
    """Old name -> new name of the settings (constructor keywords) ``cls`` renamed; its
    renamed fitted attributes are not settings."""
    known = set(cls._param_names()) if hasattr(cls, "_param_names") else set(
        inspect.signature(cls).parameters)
    return {old: new for old, new in renamed_names(cls).items() if new in known}


def user_stacklevel() -> int:
    """The ``stacklevel`` at which :func:`warnings.warn`, called by the function that calls
    this one, names the first frame outside tdmp: the user's line, however deep inside
    tdmp the warning is raised."""
    frame = inspect.currentframe().f_back
    level = 1
    while frame is not None and frame.f_globals.get("__name__", "").split(".")[0] == "tdmp":
        frame = frame.f_back
        level += 1
    return level


def warn_renamed(owner: str, old: str, new: str) -> None:
    """The FutureWarning of an old name, pointing at the user's line."""
    warnings.warn(f"{owner} {old}: renamed {new} (one spelling throughout tdmp); the old "
                  f"name will be removed in a later release", FutureWarning,
                  stacklevel=user_stacklevel())


def with_new_names(cls, settings: dict, where: str) -> dict:
    """``settings`` (keyword arguments of ``cls``) with every old name of a renamed setting
    replaced by its new one, each with a FutureWarning; both names at once are refused."""
    if settings.keys().isdisjoint(renamed_names(cls)):
        # every constructor call passes here: no signature is read unless an old name came
        return settings
    settings = dict(settings)
    for old, new in renamed_settings(cls).items():
        if old in settings:
            if new in settings:
                raise TdmpError(f"{where}: {old} is the old name of {new}; give {new} only")
            warn_renamed(where, old, new)
            settings[new] = settings.pop(old)
    return settings


def _old_name(old: str, new: str) -> property:
    """A class's attribute under its old name: reading or setting it warns and reads or sets
    the new one (a property, so that no other attribute access pays for it)."""

    def read(self):
        warn_renamed(type(self).__name__, old, new)
        return getattr(self, new)

    def write(self, value):
        warn_renamed(type(self).__name__, old, new)
        setattr(self, new, value)

    return property(read, write, doc=f"Old name of ``{new}`` (a FutureWarning).")


@dataclasses.dataclass(frozen=True)
class Settings:
    """Base of a solver's settings dataclass (frozen): subclasses list every setting as a
    field with its default, grouped by what it controls, and check them in
    ``__post_init__``, storing the checked values with :meth:`_store`. The solver's
    constructor takes the same names as keyword arguments, their defaults read from an
    instance of defaults (so they are written once), and hands them over with
    :meth:`from_arguments`."""

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The settings' names, in the order the dataclass lists them (fields it derives,
        ``init=False``, are not settings)."""
        return tuple(field.name for field in dataclasses.fields(cls) if field.init)

    @classmethod
    def from_arguments(cls, arguments: dict):
        """The settings checked from a constructor's ``locals()`` (other names ignored)."""
        return cls(**{name: arguments[name] for name in cls.names()})

    def as_dict(self) -> dict:
        """Setting -> checked value (the solver's keyword arguments)."""
        return {name: getattr(self, name) for name in self.names()}

    def _store(self, values: dict) -> None:
        """Replace fields by their checked values (the dataclass is frozen)."""
        for name, value in values.items():
            object.__setattr__(self, name, value)


def old_module_names(module: str, renamed: dict):
    """A module's ``__getattr__`` (PEP 562) that serves the old names of its renamed public
    names (old -> new), each with a FutureWarning that names the new one."""
    namespace = sys.modules[module]

    def __getattr__(name: str):
        if name not in renamed:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        warn_renamed(module, name, renamed[name])
        return getattr(namespace, renamed[name])

    return __getattr__


class Parameterised:
    """Mixin: :meth:`get_params` lists the keyword arguments of ``__init__``.

    Attributes
    ----------
    renamed : dict
        Class attribute: old name -> new name of renamed settings (constructor keywords) and
        fitted attributes (trailing underscore), still accepted with a FutureWarning.
    """

    renamed: dict = {}
    #: The settings dataclass (a :class:`Settings`) of a solver whose constructor hands its
    #: keyword arguments to :meth:`store_settings`; None for the others.
    settings_class = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "renamed" in cls.__dict__:
            # a subclass's renames add to its parents'
            inherited = {old: new for base in reversed(cls.__mro__[1:])
                         for old, new in getattr(base, "renamed", {}).items()}
            cls.renamed = inherited | cls.__dict__["renamed"]
            for old, new in cls.__dict__["renamed"].items():
                setattr(cls, old, _old_name(old, new))
            init = cls.__init__

            @functools.wraps(init)
            def accepting_old_names(self, *args, **settings):
                init(self, *args, **with_new_names(type(self), settings, type(self).__name__))

            cls.__init__ = accepting_old_names

    def __setstate__(self, state: dict):
        # a pickle written before a rename holds the old names
        renamed = type(self).renamed
        self.__dict__.update({renamed.get(name, name): value for name, value in state.items()})

    @classmethod
    def _param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        return [name for name, parameter in signature.parameters.items()
                if name != "self" and parameter.kind not in (parameter.VAR_POSITIONAL,
                                                             parameter.VAR_KEYWORD)]

    def store_settings(self, arguments: dict):
        """Check the constructor's ``locals()`` with :attr:`settings_class` and store the
        checked values under their names (the one place a solver's settings are checked);
        returns the settings dataclass, with what it derived from them."""
        settings = self.settings_class.from_arguments(arguments)
        self.__dict__.update(settings.as_dict())
        return settings

    @property
    def settings(self):
        """The settings, checked and grouped by what they control (:attr:`settings_class`)."""
        if self.settings_class is None:
            raise AttributeError(f"{type(self).__name__} has no settings dataclass")
        with warnings.catch_warnings():
            # an older spelling among the values warned when they were given, not now
            warnings.simplefilter("ignore", FutureWarning)
            return self.settings_class(**{name: getattr(self, name)
                                          for name in self.settings_class.names()})

    def get_params(self) -> dict:
        """The settings, as keyword arguments that rebuild an equal object (copies)."""
        return {name: copy.deepcopy(getattr(self, name)) for name in self._param_names()}

    def set_params(self, **params):
        """Change settings, checked as the constructor checks them; returns ``self``.

        Raises
        ------
        TdmpError
            For a name the constructor does not take, or a value it refuses.
        """
        params = with_new_names(type(self), params, type(self).__name__)
        check_setting_names(type(self), params, type(self).__name__)
        checked = type(self)(**(self.get_params() | params))
        # Everything the constructor set (settings and what it derived from them: a DMP's
        # basis, empty caches); fitted attributes stay, as in scikit-learn.
        self.__dict__.update(checked.__dict__)
        return self


def check_setting_names(cls, settings: dict, where: str) -> None:
    """Refuse settings that ``cls``'s constructor does not take, naming the ones it does
    (the old names of renamed settings pass: the constructor takes them, with a warning)."""
    known = cls._param_names() if hasattr(cls, "_param_names") else [
        name for name in inspect.signature(cls).parameters]
    unknown = sorted(set(settings) - set(known) - set(renamed_settings(cls)))
    if unknown:
        raise TdmpError(f"{where}: unknown setting(s) {', '.join(unknown)}; known: "
                        f"{', '.join(known)}")


def parse_settings(pairs, option: str = "--param") -> dict:
    """``NAME=VALUE`` strings as a dict; VALUE is read as JSON (``5``, ``true``, ``null``,
    ``[1, 2]``, ``{"max_iter": 50}``), or kept as a string where it is not JSON (``lwr``).
    ``random_state`` and ``progress`` are refused: the command line's ``--seed`` and
    ``--quiet`` set them."""
    settings = {}
    for pair in pairs or ():
        name, equals, text = pair.partition("=")
        name = name.strip()
        if not equals or not name.isidentifier():
            raise TdmpError(f"{option} {pair!r}: expected NAME=VALUE, say n_kernels=5")
        if name in settings:
            raise TdmpError(f"{option} {name}: given twice")
        if name == "random_state":
            raise TdmpError(f"{option} random_state: give it as --seed")
        if name == "progress":
            raise TdmpError(f"{option} progress: the command line shows progress on stderr; "
                            f"--quiet turns it off")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        settings[name] = value
    return settings
