"""``get_params`` derived from the constructor's signature (scikit-learn's convention).

Every setting a constructor accepts is stored under its own name, so the settings can be read
back from the signature instead of from a hand-written list that drifts when a parameter is
added (``QPRefinement`` once omitted ``osqp``).
"""

from __future__ import annotations

import copy
import inspect

__all__ = ["Parameterised"]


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
