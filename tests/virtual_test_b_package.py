"""recordings/virtual_test_b imported by path (it is not part of the vibkit package), once per process."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

PKG = Path(__file__).resolve().parents[1] / "recordings" / "virtual_test_b"


def load() -> ModuleType:
    """The generator package ``virtual_test_b`` (its submodules import as ``virtual_test_b.NAME``)."""
    if "virtual_test_b" in sys.modules:
        return sys.modules["virtual_test_b"]
    spec = importlib.util.spec_from_file_location("virtual_test_b", PKG / "__init__.py",
                                                  submodule_search_locations=[str(PKG)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["virtual_test_b"] = mod
    spec.loader.exec_module(mod)
    return mod
