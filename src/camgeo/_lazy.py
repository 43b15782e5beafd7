"""Package attributes imported on first use (PEP 562): the ``__getattr__`` and ``__dir__``
of ``camgeo`` and ``camgeo.io``, whose names load their modules only when asked for."""

import importlib


def lazy_attributes(package: str, table: dict[str, str], namespace: dict):
    """``__getattr__`` and ``__dir__`` for a package whose names in ``table`` load on first use.

    Parameters
    ----------
    package : str
        The package's dotted name, for the AttributeError's message.
    table : dict of str to str
        Attribute name -> the module that defines it under that name.
    namespace : dict
        The package's ``globals()``: a name, once imported, is stored there, so
        that later look-ups do not reach ``__getattr__``.

    Returns
    -------
    __getattr__, __dir__ : callable
        To assign to the package's module-level names of the same name.
    """

    def __getattr__(name: str):
        if name in table:
            value = getattr(importlib.import_module(table[name]), name)
            namespace[name] = value  # later look-ups skip this function
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__
