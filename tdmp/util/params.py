"""``get_params`` and ``set_params`` derived from the constructor's signature (scikit-learn's
convention), and ``NAME=VALUE`` settings from the command line.

Every setting a constructor accepts is stored under its own name, so the settings can be read
back from the signature instead of from a hand-written list that drifts when a parameter is
added. The constructor is the one place a setting is validated: ``set_params`` builds a new
object from the changed settings (so the same checks run, with the same messages) and copies
its settings over.
"""

from __future__ import annotations

import copy
import inspect
import json

from .validation import TdmpError

__all__ = ["Parameterised", "check_setting_names", "parse_settings"]


class Parameterised:
    """Mixin: :meth:`get_params` lists the keyword arguments of ``__init__``."""

    @classmethod
    def _param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        return [name for name, parameter in signature.parameters.items()
                if name != "self" and parameter.kind not in (parameter.VAR_POSITIONAL,
                                                             parameter.VAR_KEYWORD)]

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
        check_setting_names(type(self), params, type(self).__name__)
        checked = type(self)(**(self.get_params() | params))
        # Everything the constructor set (settings and what it derived from them: a DMP's
        # basis, empty caches); fitted attributes stay, as in scikit-learn.
        self.__dict__.update(checked.__dict__)
        return self


def check_setting_names(cls, settings: dict, where: str) -> None:
    """Refuse settings that ``cls``'s constructor does not take, naming the ones it does."""
    known = cls._param_names() if hasattr(cls, "_param_names") else [
        name for name in inspect.signature(cls).parameters]
    unknown = sorted(set(settings) - set(known))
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
