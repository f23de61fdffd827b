"""Controllers that choose the speed factor: the contract (``base``), static and feedback control
(``controllers``) and the registry by name (``registry``).

The names below load their submodule on first use (PEP 562), so that
``import twin``, which registers the controller kinds, stays cheap.
"""

import importlib

_EXPORTS = {
    "Controller": "twin.control.base", "Observation": "twin.control.base",
    "StaticController": "twin.control.controllers", "FeedbackController": "twin.control.controllers",
    "make_controller": "twin.control.registry", "register_controller": "twin.control.registry",
    "controller_kinds": "twin.control.registry",
}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'twin.control' has no attribute {name!r}")
