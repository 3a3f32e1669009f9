"""Other libraries' whole-body controllers as wbc controllers: ``tsid`` and ``placo``.

Each is registered (:func:`~wbc.controllers.base.register`) only where its library can run;
elsewhere asking for it by name is an :class:`~wbc.errors.UnknownNameError` that says how to
install it. Nothing here imports a peer library until its controller is built.

* ``tsid`` (:mod:`.tsid`): TSID 1.10, in the project's own environment after
  ``python benchmarks/build_tsid.py`` (its PyPI wheels crash with pinocchio 4).
* ``placo`` (:mod:`.placo`): PlaCo 0.10.2, in an environment of its own (it pins pinocchio
  3.8.0): ``pip install -e ".[reference]"``.
"""

from __future__ import annotations

from ..base import register, unavailable
from . import placo, tsid
from .common import FRICTION_MARGIN, REGULARISATION, Formulation, PeerController, PeerOptions

#: name -> (the adapter module, its controller): every peer, installed or not
PEERS = {"tsid": (tsid, tsid.TsidController), "placo": (placo, placo.PlacoController)}

for _name, (_module, _cls) in PEERS.items():
    if _module.usable():
        register(_name)(_cls)
    else:
        unavailable(_name, _module.HINT)



def peer_version(controller: str) -> str | None:
    """``"<library> <version>"`` of a peer controller (None for ours): a row's settings keep it."""
    if controller not in PEERS:
        return None
    module = PEERS[controller][0]
    return f"{controller} {module.library_version() or 'unknown'}"


__all__ = ["FRICTION_MARGIN", "PEERS", "REGULARISATION", "Formulation", "PeerController", "PeerOptions", "peer_version"]
