"""The registry of losses a method config names (``loss: wldm``): wldm's own and a user's, registered alike."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import fields

from torchrl.objectives import LossModule

LOSSES: dict[str, type[LossModule]] = {}  # name -> LossModule class (wldm's: wldm, bc, vip)


def loss_modules(loss_class: type[LossModule]) -> list[str]:
    """The ``PolicyParts`` fields ``loss_class`` takes positionally (its networks)."""
    params = list(inspect.signature(loss_class.__init__).parameters.values())[1:]
    return [p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD]


def register_loss(name: str) -> Callable[[type[LossModule]], type[LossModule]]:
    """Class decorator: make a ``LossModule`` available to method configs as ``loss: name``.

    Its networks are the ``__init__`` arguments named after ``PolicyParts`` fields (``encoder``,
    ``action_head``, ...); its keyword-only arguments are the hyper-parameters the method config sets."""
    from wldm.modules import PolicyParts

    def deco(cls: type[LossModule]) -> type[LossModule]:
        if not (isinstance(cls, type) and issubclass(cls, LossModule)):
            raise TypeError(f"loss {name!r}: expected a torchrl LossModule subclass, got {cls!r}")
        if name in LOSSES and LOSSES[name] is not cls:
            raise ValueError(f"loss {name!r} is already registered ({LOSSES[name].__name__})")
        parts = {f.name for f in fields(PolicyParts)}
        unknown = [n for n in loss_modules(cls) if n not in parts]
        if unknown:
            raise ValueError(f"loss {name!r}: {unknown} are no PolicyParts fields ({sorted(parts)}); "
                             f"make hyper-parameters keyword-only (after `*`)")
        LOSSES[name] = cls
        return cls

    return deco
