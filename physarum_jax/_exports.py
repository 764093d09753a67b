"""Lazy public names for a package's ``__init__``: each name is imported from its module on
first use, so that importing the package (or the command line, which lives in it) does not
import JAX, SciPy or an optional dependency before a command needs them."""
from __future__ import annotations

import importlib


def lazy_exports(package: str, names: dict):
    """(``__getattr__``, ``__dir__``) for ``package`` whose public ``names`` map each name to the
    module, relative to the package, that defines it."""
    def __getattr__(name):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{names[name]}"), name)
        globals_of(package)[name] = value   # later lookups skip __getattr__
        return value

    def __dir__():
        return sorted(set(globals_of(package)) | set(names))

    return __getattr__, __dir__


def globals_of(package):
    return vars(importlib.import_module(package))
