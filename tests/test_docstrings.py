"""Every public name has a numpydoc docstring with an example, and every example runs.

The doctests run against the installed package (not the source tree), as users get it.
"""

import doctest
import importlib
import inspect
import pkgutil
import re

import pytest

import spacp

MODULES = sorted(
    m.name for m in pkgutil.walk_packages(spacp.__path__, "spacp.")
    if not m.name.endswith("__main__")
)


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(module, name, globs={}):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} doctest example(s) failed in {name}"


def _public_objects():
    """Every public class and function of every public module (constants have no
    docstring of their own and are left out here, not skipped inside the test)."""
    for name in MODULES:
        module = importlib.import_module(name)
        if any(part.startswith("_") for part in name.split(".")):
            continue
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                yield f"{name}.{attr}", obj


def _documented_names(doc):
    """The text of the Parameters (or, for data classes, Attributes) sections."""
    out = ""
    for section in ("Parameters", "Attributes"):
        parts = doc.split(f"{section}\n{'-' * len(section)}", 1)
        if len(parts) == 2:
            out += re.split(r"\n[A-Z][a-z]+( [A-Z][a-z]+)?\n-{3,}", parts[1])[0]
    return out


@pytest.mark.parametrize("qualname, obj", list(_public_objects()),
                         ids=lambda x: x if isinstance(x, str) else "")
def test_public_names_have_numpydoc_with_example(qualname, obj):
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{qualname} has no docstring"
    assert "Examples\n--------" in doc, f"{qualname} has no Examples section"
    if inspect.isclass(obj) and issubclass(obj, Exception):
        return  # an exception's only parameter is its message
    params = [p for p in inspect.signature(obj).parameters.values()
              if p.name != "self" and not p.name.startswith("_")]
    documented = _documented_names(doc)
    missing = [p.name for p in params
               if not re.search(r"(^|[\s,*])" + re.escape(p.name) + r"\b", documented)]
    assert not missing, f"{qualname} does not document {missing}"
