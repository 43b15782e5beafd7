"""The package layout: every submodule can be reached by its dotted name.

Regression test for issue 15 ("Modules hidden behind functions of the same name"): nine
packages re-exported a function under its module's name (``camgeo.robust.ransac``,
``camgeo.pose.solvers.p3p``, ...), so ``import camgeo.robust.ransac as m`` gave the function,
and the tests reached the modules through ``sys.modules``. The modules are now private
(``robust/_ransac.py``, ...) and the packages re-export the public names.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import types

import pytest

import camgeo

_MISSING = object()

# The public names that used to hide their modules: package, name, private module.
FORMERLY_HIDDEN = [
    ("camgeo.pose.solvers", "p3p", "_p3p"),
    ("camgeo.pose.solvers", "epnp", "_epnp"),
    ("camgeo.pose.solvers", "dlt", "_dlt"),
    ("camgeo.pose.solvers", "ippe", "_ippe"),
    ("camgeo.epipolar.solvers", "fundamental_7pt", "_fundamental_7pt"),
    ("camgeo.epipolar.solvers", "fundamental_8pt", "_fundamental_8pt"),
    ("camgeo.epipolar.solvers", "relpose_5pt", "_relpose_5pt"),
    ("camgeo.robust", "ransac", "_ransac"),
    ("camgeo.render", "overlay", "_overlay"),
]


def _reraise(name):
    """``walk_packages`` calls this inside its ``except``: a package that fails to import fails."""
    raise


def _packages(root):
    """``root`` and every package below it, imported."""
    yield root
    for info in pkgutil.walk_packages(root.__path__, root.__name__ + ".", onerror=_reraise):
        if info.ispkg:
            yield importlib.import_module(info.name)


def shadowed_submodules(root):
    """``package.name`` pairs where the package's attribute ``name`` is not its submodule.

    Reads each attribute before its submodule is imported (importing a submodule rebinds the
    attribute to the module, which would hide the problem); a PEP 562 ``__getattr__`` counts.
    """
    found = []
    for package in _packages(root):
        for info in pkgutil.iter_modules(package.__path__):
            qualified = f"{package.__name__}.{info.name}"
            attribute = getattr(package, info.name, _MISSING)
            if attribute is _MISSING:
                continue
            if not isinstance(attribute, types.ModuleType) or attribute.__name__ != qualified:
                found.append(f"{qualified} ({type(attribute).__name__} {attribute!r:.60})")
    return found


def test_no_package_attribute_shadows_a_submodule():
    found = shadowed_submodules(camgeo)
    assert not found, (
        "package attributes hide submodules of the same name; rename the module to "
        "_<name>.py and re-export the public name: " + ", ".join(found)
    )


@pytest.mark.parametrize(("package", "name", "private"), FORMERLY_HIDDEN)
def test_public_name_is_the_function_and_its_module_is_reachable(package, name, private):
    public = getattr(importlib.import_module(package), name)
    module = importlib.import_module(f"{package}.{private}")
    assert callable(public) and not isinstance(public, types.ModuleType)
    assert getattr(module, name) is public
    assert sys.modules[f"{package}.{private}"] is module


def test_shadowed_submodules_finds_a_hidden_module(tmp_path, monkeypatch):
    """The check itself: a package that re-exports ``mod.mod`` as ``mod`` is reported."""
    package = tmp_path / "hidden_pkg"
    package.mkdir()
    (package / "__init__.py").write_text("from hidden_pkg.mod import mod\n")
    (package / "mod.py").write_text("def mod():\n    return 1\n")
    (package / "fine.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("hidden_pkg", "hidden_pkg.mod"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    root = importlib.import_module("hidden_pkg")
    try:
        found = shadowed_submodules(root)
    finally:
        for name in ("hidden_pkg", "hidden_pkg.mod"):
            sys.modules.pop(name, None)
    assert len(found) == 1 and found[0].startswith("hidden_pkg.mod (function")
