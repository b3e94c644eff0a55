"""core.lazy: names resolved on first use, cached, unknown names an AttributeError, dir() lists them."""
import sys
import types

import pytest

from htd_refine.core.lazy import lazy_names


def _package(monkeypatch):
    pkg = types.ModuleType("lazypkg")
    pkg.__path__ = []
    sub = types.ModuleType("lazypkg.sub")
    sub.VALUE = object()
    monkeypatch.setitem(sys.modules, "lazypkg", pkg)
    monkeypatch.setitem(sys.modules, "lazypkg.sub", sub)
    ns = vars(pkg)
    getattr_, dir_ = lazy_names("lazypkg", {"VALUE": "sub"}, ns, ["VALUE"])
    return ns, getattr_, dir_, sub


def test_resolves_once_and_caches(monkeypatch):
    ns, getattr_, _, sub = _package(monkeypatch)
    assert "VALUE" not in ns
    assert getattr_("VALUE") is sub.VALUE
    assert ns["VALUE"] is sub.VALUE  # later lookups skip the hook


def test_unknown_name_and_dir(monkeypatch):
    ns, getattr_, dir_, _ = _package(monkeypatch)
    with pytest.raises(AttributeError, match="lazypkg.*nope"):
        getattr_("nope")
    assert "VALUE" in dir_()


def test_packages_import_no_torch():
    import subprocess

    code = ("import sys, htd_refine, htd_refine.pipeline, htd_refine.body; "
            "assert 'torch' not in sys.modules; htd_refine.RefineJob; htd_refine.body.make_body")
    subprocess.run([sys.executable, "-c", code], check=True)
