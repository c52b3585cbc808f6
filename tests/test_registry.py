"""The one name table of laws, systems and methods (``stabjax.registry.Registry``)."""

import collections
import json
import sys
from collections.abc import Mapping

import pytest

from stabjax.registry import Registry, RegistryError, load_import_path


def test_a_clash_is_refused_naming_both():
    table = Registry("thing")
    table.register("a", int)
    table.register("a", int)  # the same class again (a module imported twice) is fine
    with pytest.raises(ValueError, match=r"thing name 'a' is taken by builtins\.int; .* for builtins\.str"):
        table.register("a", str)
    assert table["a"] is int and list(table) == ["a"]


def test_lazy_entries_and_import_paths_resolve_on_first_use():
    table = Registry("thing")
    table.register("od", "collections:OrderedDict")
    assert table["od"] is collections.OrderedDict
    assert table["json:dumps"] is json.dumps
    assert list(table) == ["od"]  # an import path is remembered, not listed
    table.unregister("json:dumps")


def test_what_is_not_found_says_why():
    table = Registry("thing", base=Mapping)
    with pytest.raises(RegistryError, match="unknown thing 'nope'.*import path"):
        table.resolve("nope")
    with pytest.raises(ValueError, match=r"'json:dumps' names .* not a subclass of collections\.abc\.Mapping"):
        table.resolve("json:dumps")
    assert "nope" not in table and ["a"] not in table and "json:dumps" not in table
    assert "collections:OrderedDict" in table


def test_a_module_that_fails_to_import_is_named(tmp_path):
    (tmp_path / "broken_module_x.py").write_text("raise RuntimeError('boom')\n")
    (tmp_path / "needs_dependency_x.py").write_text("import no_such_dependency_xyz\n")
    sys.path.insert(0, str(tmp_path))
    try:
        with pytest.raises(ValueError, match="importing module 'broken_module_x' failed: RuntimeError: boom"):
            load_import_path("broken_module_x:Law")
        with pytest.raises(ValueError, match="importing module 'needs_dependency_x' failed: .*no_such_dependency"):
            load_import_path("needs_dependency_x:Law")
        with pytest.raises(ValueError, match="no module named 'absent_module_x'"):
            load_import_path("absent_module_x:Law")
    finally:
        sys.path.remove(str(tmp_path))
        for name in ("broken_module_x", "needs_dependency_x"):
            sys.modules.pop(name, None)
