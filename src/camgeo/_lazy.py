"""Package attributes imported on first use (PEP 562): the ``__getattr__`` and ``__dir__``
of ``camgeo`` and ``camgeo.io``, whose names load their modules only when asked for."""

import importlib


def lazy_attributes(package: str, table: dict[str, tuple[str, ...]], namespace: dict):
    """``__getattr__`` and ``__dir__`` for a package whose names in ``table`` load on first use.

    Parameters
    ----------
    package : str
        The package's dotted name, for the AttributeError's message.
    table : dict of str to tuple of str
        Module -> the attribute names it defines, each re-exported under that name.
    namespace : dict
        The package's ``globals()``: a name, once imported, is stored there, so
        that later look-ups do not reach ``__getattr__``.

    Returns
    -------
    __getattr__, __dir__ : callable
        To assign to the package's module-level names of the same name.
    """

    module_of = {name: module for module, names in table.items() for name in names}

    def __getattr__(name: str):
        if name in module_of:
            value = getattr(importlib.import_module(module_of[name]), name)
            namespace[name] = value  # later look-ups skip this function
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(module_of))

    return __getattr__, __dir__
