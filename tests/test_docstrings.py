"""Every public name has a numpydoc docstring with an example, and every example runs.

The doctests run against the installed package (not the source tree), as users get it. The
docstrings are checked by numpydoc's own validation: the documentation build checks every
public class, function, method and property with the checks listed in docs/conf.py
(``numpydoc_validation_checks``); this test runs the same checks without a build, and on the
public classes and functions two more: an Examples section (EX01) and every parameter
documented (PR01).
"""

import ast
import doctest
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import spacp

numpydoc_validate = pytest.importorskip("numpydoc.validate")
docscrape = pytest.importorskip("numpydoc.docscrape")

MODULES = sorted(
    m.name for m in pkgutil.walk_packages(spacp.__path__, "spacp.")
    if not m.name.endswith("__main__")
)
CONF = Path(__file__).resolve().parents[1] / "docs" / "conf.py"


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(module, name, globs={}):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} doctest example(s) failed in {name}"


def _kept_checks():
    """``numpydoc_validation_checks`` as docs/conf.py sets it (read without Sphinx)."""
    for node in ast.parse(CONF.read_text()).body:
        if isinstance(node, ast.Assign) and node.targets[0].id == "numpydoc_validation_checks":
            return set(ast.literal_eval(node.value))
    raise AssertionError("docs/conf.py sets no numpydoc_validation_checks")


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


def _members(qualname, cls):
    """The public methods and properties a class defines itself (as the reference shows
    them), less scikit-learn's generated metadata-routing methods."""
    for name, member in vars(cls).items():
        if name.startswith("_") or re.fullmatch(r"set_\w+_request", name):
            continue
        if inspect.isfunction(member) or isinstance(member, (property, classmethod,
                                                             staticmethod)):
            yield f"{qualname}.{name}"


def _errors(qualname, checks):
    return [f"{code}: {message}" for code, message in numpydoc_validate.validate(qualname)["errors"]
            if code in checks]


def _fields_as_attributes(obj, message):
    """A data class (or NamedTuple) documents its fields under Attributes: PR01 is met
    when every field it names is there."""
    if not inspect.isclass(obj):
        return False
    is_data = hasattr(obj, "__dataclass_fields__") or hasattr(obj, "_fields")
    documented = {n.strip() for item in docscrape.ClassDoc(obj)["Attributes"]
                  for n in item.name.split(",")}
    missing = set(re.findall(r"'(\w+)'", message))
    return is_data and missing <= documented


@pytest.mark.parametrize("qualname, obj", list(_public_objects()),
                         ids=lambda x: x if isinstance(x, str) else "")
def test_public_names_pass_numpydoc_validation(qualname, obj):
    kept = _kept_checks()
    errors = _errors(qualname, kept | {"EX01", "PR01"})
    errors = [e for e in errors if not (e.startswith("PR01") and _fields_as_attributes(obj, e))]
    if inspect.isclass(obj):
        for member in _members(qualname, obj):
            errors += [f"{member}: {e}" for e in _errors(member, kept)]
    assert not errors, f"{qualname}:\n" + "\n".join(errors)


def test_the_validation_can_fail():
    """The checks catch a missing example and an undocumented parameter."""

    def undocumented(a, b):
        """Add two numbers.

        Parameters
        ----------
        a : int
            The first.
        """

    import spacp.types as types

    types._undocumented_for_test = undocumented
    try:
        codes = {e.split(":")[0]
                 for e in _errors("spacp.types._undocumented_for_test", {"EX01", "PR01"})}
    finally:
        del types._undocumented_for_test
    assert codes == {"EX01", "PR01"}
    assert "GL08" in _kept_checks() and "PR02" in _kept_checks()
