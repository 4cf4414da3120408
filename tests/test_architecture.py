"""The layers of docs/architecture.md hold: every module of spacp is in a layer, imports only
from its own layer or the ones below, takes part in no import loop, and imports no private
name (``_x``, or a module ``_m``) of another package.

Imports are read from the source with :mod:`ast` (nothing is imported), at module level and
inside functions alike. ``python tests/test_architecture.py`` prints the layers and the
import graph.
"""

import ast
import fnmatch
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "spacp"

# The layers, bottom first; docs/architecture.md draws them. A module may import from its
# own layer and from the layers below it, never from one above. Modules are assigned by
# dotted-name patterns (fnmatch), the first matching pattern wins, so a new module in an
# existing package (spacp/datasets/new.py) is in that package's layer without an edit here;
# a new module at the top of spacp must be added to the layer it belongs to.
LAYERS = [
    ("foundation", "kernels and helpers that know no spacp type: compiled kernels, pixel "
                   "conversion, image files, parallel work, progress, notebook pictures",
     ["spacp._version", "spacp._slic", "spacp._paint", "spacp._histogram", "spacp._kmeans",
      "spacp._usurf", "spacp._preprocess", "spacp._pixels", "spacp._imaging", "spacp._display",
      "spacp._io", "spacp._parallel", "spacp._progress", "spacp._model_format",
      "spacp._provenance"]),
    ("types", "the values every stage passes on: images sequences and aligned datasets, "
              "segmentations, features, word maps, ground truth",
     ["spacp._sequence", "spacp.types", "spacp._ground_truth"]),
    ("validation", "the checks of images, sequences and parameters at every entry point",
     ["spacp._validation"]),
    ("estimators", "SP-ACP's stages and predictor, the place recognisers, metrics, model "
                   "files and plots",
     ["spacp.segmentation", "spacp.descriptors", "spacp.vocabulary", "spacp.dictionary",
      "spacp.synthesis", "spacp._image_features", "spacp._training", "spacp.predictor",
      "spacp.place_recognition", "spacp.place_recognition.*", "spacp.metrics",
      "spacp.persistence", "spacp.plotting"]),
    ("datasets and experiments", "the data sources (route, folders, Nordland) and the "
                                 "paper's experiments, the demo, prediction folders",
     ["spacp.datasets", "spacp.datasets.*", "spacp.experiments", "spacp.experiments.*",
      "spacp.demo", "spacp._prediction_folder"]),
    ("command line", "the spacp command and the package's lazy front door",
     ["spacp.cli", "spacp._localise", "spacp.__main__", "spacp"]),
]


def modules():
    """{dotted name: (path, is a package)} of every module of spacp."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_package)
    return out


def layer_of(name):
    """Index of the layer ``name`` is in, or None."""
    for index, (_, _, patterns) in enumerate(LAYERS):
        if any(fnmatch.fnmatchcase(name, pattern) for pattern in patterns):
            return index
    return None


def _resolve(module, level, importer, is_package):
    if level == 0:
        return module
    base = importer.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[:len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def imports(name, tree, is_package, known):
    """(line, imported module, imported name or None) for every spacp import in ``tree``
    (a module of spacp, or a function of it)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, None) for a in node.names
                    if a.name.split(".")[0] == "spacp"]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(node.module, node.level, name, is_package)
            if target.split(".")[0] != "spacp":
                continue
            for alias in node.names:
                if f"{target}.{alias.name}" in known:  # from package import submodule
                    out.append((node.lineno, f"{target}.{alias.name}", None))
                else:
                    out.append((node.lineno, target, alias.name))
    return out


def _package_of(name, is_package):
    return name if is_package else name.rpartition(".")[0]


def _private(name):
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def graph():
    known = modules()
    return known, {name: imports(name, ast.parse(path.read_text(), str(path)), is_package, known)
                   for name, (path, is_package) in known.items()}


def _where(name, known):
    return known[name][0].relative_to(ROOT) if name in known else name


def _layer_list():
    return "\n".join(f"  {i}. {title}: {', '.join(patterns)}"
                     for i, (title, _, patterns) in enumerate(LAYERS))


def check_assigned(known):
    return [f"{_where(name, known)} ({name}) is in no layer. Put it in the lowest layer that "
            f"is above everything it imports, by adding its name to LAYERS in "
            f"tests/test_architecture.py and to docs/architecture.md; the layers, bottom "
            f"first:\n{_layer_list()}"
            for name in sorted(known) if layer_of(name) is None]


def check_upward(known, edges):
    errors = []
    for name, found in sorted(edges.items()):
        mine = layer_of(name)
        for line, target, _ in found:
            theirs = layer_of(target) if target in known else None
            if mine is not None and theirs is not None and theirs > mine:
                errors.append(
                    f"{_where(name, known)}:{line}: {name} (layer {mine}, "
                    f"{LAYERS[mine][0]}) imports {target} (layer {theirs}, "
                    f"{LAYERS[theirs][0]}), a layer above it: move what it needs down, or "
                    f"the importing code up (docs/architecture.md)")
    return errors


def check_private(known, edges):
    """A private name ``_x`` is imported only inside its own package; a private module
    ``P._m`` only from P and the packages inside P."""
    errors = []
    for name, found in sorted(edges.items()):
        here = _package_of(name, known[name][1])
        for line, target, attr in found:
            parts = target.split(".")
            for i, part in enumerate(parts):
                owner = ".".join(parts[:i])
                if _private(part) and not (here == owner or here.startswith(owner + ".")):
                    errors.append(f"{_where(name, known)}:{line}: {name} imports the private "
                                  f"module {'.'.join(parts[:i + 1])} of package {owner}")
                    break
            if attr is not None and _private(attr) and target in known:
                owner = _package_of(target, known[target][1])
                if here != owner:
                    errors.append(f"{_where(name, known)}:{line}: {name} imports the private "
                                  f"name {attr} from {target} (package {owner}, not {here}): "
                                  f"make it public in a private module both can import")
    return errors


def find_loops(edges, known):
    """Every import loop (strongly connected components of more than one module, or a
    module importing itself), as lists of module names."""
    succ = {n: sorted({t for _, t, _ in found if t in known and t != n} |
                      ({n} if any(t == n and a is None for _, t, a in found) else set()))
            for n, found in edges.items()}
    index, low, stack, on_stack, loops, counter = {}, {}, [], set(), [], [0]

    def visit(v):  # Tarjan's algorithm
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in succ[v]:
                loops.append(sorted(component))

    for v in sorted(succ):
        if v not in index:
            visit(v)
    return loops


def test_every_module_is_in_a_layer():
    known = modules()
    assert len(known) > 30
    errors = check_assigned(known)
    assert not errors, "\n".join(errors)


def test_no_upward_import():
    known, edges = graph()
    errors = check_upward(known, edges)
    assert not errors, "\n".join(errors)


def test_no_import_loop():
    known, edges = graph()
    loops = find_loops(edges, known)
    assert not loops, "import loops: " + "; ".join(" <-> ".join(loop) for loop in loops)


def test_no_private_name_across_packages():
    known, edges = graph()
    errors = check_private(known, edges)
    assert not errors, "\n".join(errors)


def test_the_checks_catch_what_they_are_for():
    """Each check fails on a made-up graph that breaks its rule (so the tests above can fail)."""
    known = {"spacp.types": (ROOT / "t.py", False), "spacp.cli": (ROOT / "c.py", False),
             "spacp.datasets": (ROOT / "d" / "__init__.py", True),
             "spacp.place_recognition._preprocess": (ROOT / "p.py", False),
             "spacp.datasets.still": (ROOT / "s.py", False),
             "spacp.predictor": (ROOT / "pr.py", False),
             "spacp._training": (ROOT / "tr.py", False),
             "spacp.newthing": (ROOT / "n.py", False)}
    edges = {"spacp.types": [(3, "spacp.cli", "main")],
             "spacp.cli": [], "spacp.datasets": [], "spacp.place_recognition._preprocess": [],
             "spacp.datasets.still": [(5, "spacp.place_recognition._preprocess", "thumbnail"),
                                      (6, "spacp._training", "_helper")],
             "spacp.predictor": [(1, "spacp._training", "fit")],
             "spacp._training": [(2, "spacp.predictor", "_described")],
             "spacp.newthing": []}
    assert [e.split(":")[0] for e in check_upward(known, edges)] == ["t.py"]
    private = check_private(known, edges)
    assert len(private) == 2 and "private module spacp.place_recognition._preprocess" in private[0]
    assert "private name _helper" in private[1]
    assert find_loops(edges, known) == [["spacp._training", "spacp.predictor"]]
    unassigned = check_assigned(known)
    assert len(unassigned) == 1 and "spacp.newthing" in unassigned[0]
    assert "is in no layer" in unassigned[0] and "0. foundation" in unassigned[0]
    # patterns cover new modules of existing packages
    assert layer_of("spacp.datasets.fetch") == layer_of("spacp.datasets")
    assert layer_of("spacp.place_recognition.online") == layer_of("spacp.predictor")


# Function-level imports of spacp's own modules that stay, with the reason; any other one
# fails test_function_level_imports_of_spacp_are_listed. The command line (spacp.cli,
# spacp._localise) imports what each command runs inside the command (so that `spacp --help`
# and `spacp --version` load nothing else) and is left out of the count.
FUNCTION_LEVEL = {
    ("spacp._pixels", "spacp._paint"): "light: numba's kernel only for a prediction's way out",
    ("spacp.metrics", "spacp._validation"): "light: the metrics load scikit-learn only in "
                                            "the functions that fit a matcher",
}


def function_level_imports(known):
    """(importer, imported spacp module, line) of every import inside a function."""
    out = []
    for name, (path, is_package) in known.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for line, target, _ in imports(name, node, is_package, known):
                out.append((name, target, line))
    return sorted(set(out))


def test_function_level_imports_of_spacp_are_listed():
    known, _ = graph()
    top = len(LAYERS) - 1  # the command line: see FUNCTION_LEVEL
    found = [(a, b, line) for a, b, line in function_level_imports(known)
             if layer_of(a) != top and (a, b) not in FUNCTION_LEVEL]
    assert not found, (
        "function-level imports of spacp modules: "
        + ", ".join(f"{a}:{line} imports {b}" for a, b, line in found)
        + "; import at module level (the layers rule out loops), or add it to FUNCTION_LEVEL "
          "with the reason (it keeps `import spacp` light or an optional dependency optional)")


def main():
    known, edges = graph()
    for i, (title, text, _) in enumerate(LAYERS):
        print(f"{i}. {title}: {text}")
        for name in sorted(n for n in known if layer_of(n) == i):
            targets = sorted({t for _, t, _ in edges[name] if t in known and t != name})
            print(f"   {name} -> {', '.join(targets) or '-'}")
    problems = (check_assigned(known) + check_upward(known, edges) + check_private(known, edges)
                + [" <-> ".join(loop) for loop in find_loops(edges, known)])
    print("\n".join(problems) or "no problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
