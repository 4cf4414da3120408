"""Write docs/api.md, the API reference, from the numpydoc docstrings of the public names.

    python docs/build_api.py          # rewrite docs/api.md
    python docs/build_api.py --check  # exit 1 if docs/api.md is out of date (the tests do)
"""

import argparse
import importlib
import inspect
import sys
from pathlib import Path

MODULES = ["spacp", "spacp.datasets", "spacp.place_recognition", "spacp.metrics",
           "spacp.experiments", "spacp.demo", "spacp.plotting"]
OUT = Path(__file__).with_name("api.md")


def _signature(obj):
    try:
        return str(inspect.signature(obj))
    except (TypeError, ValueError):
        return "(...)"


def _entry(qualname, obj, level="###"):
    kind = "class" if inspect.isclass(obj) else "function"
    lines = [f"{level} `{qualname}{_signature(obj)}`", "", f"*{kind}*", "", "```text",
             inspect.getdoc(obj) or "(no docstring)", "```", ""]
    if inspect.isclass(obj):
        for name, member in sorted(vars(obj).items()):
            if name.startswith("_") or not (inspect.isfunction(member)
                                            or isinstance(member, property)):
                continue
            doc = inspect.getdoc(member)
            if not doc:
                continue
            sig = "" if isinstance(member, property) else _signature(member)
            lines += [f"#### `{qualname}.{name}{sig}`", "", "```text", doc, "```", ""]
    return lines


def render():
    lines = ["# API reference", "",
             "Generated from the docstrings by `python docs/build_api.py`; every example in "
             "it runs in the test suite.", ""]
    for modname in MODULES:
        module = importlib.import_module(modname)
        lines += [f"## `{modname}`", "", (inspect.getdoc(module) or "").split("\n\n")[0], ""]
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                lines += _entry(f"{modname}.{name}", obj)
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if not OUT.exists() or OUT.read_text() != text:
            print(f"{OUT} is out of date: run python docs/build_api.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
