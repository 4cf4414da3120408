"""Every public name has a numpydoc docstring with an example, and every example runs.

The doctests run against the installed package (not the source tree), as users get it.
"""

import doctest
import importlib
import inspect
import pkgutil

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
    for name in MODULES:
        module = importlib.import_module(name)
        if any(part.startswith("_") for part in name.split(".")):
            continue
        for attr in getattr(module, "__all__", []):
            yield f"{name}.{attr}", getattr(module, attr)


@pytest.mark.parametrize("qualname, obj", list(_public_objects()), ids=lambda x: x if isinstance(x, str) else "")
def test_public_names_have_numpydoc_with_example(qualname, obj):
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        return  # constants
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{qualname} has no docstring"
    assert "Examples\n--------" in doc, f"{qualname} has no Examples section"
    if inspect.isfunction(obj) and inspect.signature(obj).parameters:
        assert "Parameters\n----------" in doc, f"{qualname} documents no parameters"
