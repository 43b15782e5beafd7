"""The sample problems and views moved into ``camgeo.testing``; the old names stay one release.

Issue 15 ("Layers that hold"): ``optim/synthetic.py`` and ``calibration/synthetic.py`` were test
data inside the library's layers; they now live in ``testing/``, and the old modules warn.
"""

import pytest

from camgeo.testing import calibration_views, optim_problems


@pytest.mark.parametrize(
    ("old", "new", "name"),
    [
        ("camgeo.optim.synthetic", optim_problems, "curve_fit"),
        ("camgeo.calibration.synthetic", calibration_views, "make_calibration_views"),
    ],
)
def test_the_old_module_warns_and_gives_the_same_function(old, new, name):
    module = pytest.importorskip(old)
    with pytest.warns(DeprecationWarning, match=new.__name__):
        function = getattr(module, name)
    assert function is getattr(new, name)
