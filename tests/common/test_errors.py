"""Every exception class the project defines derives from shared_msgs.errors.TandemError.

Each module of shared_msgs, services, deploy and bench is imported (``__main__`` modules
run their program when imported, so those are read with ast instead) and every class it
defines that derives from BaseException is checked.
"""

import ast
import builtins
import importlib
import inspect
from pathlib import Path

from shared_msgs.errors import TandemError

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("shared_msgs", "services", "deploy", "bench")
BUILTIN_EXCEPTIONS = {n for n, v in vars(builtins).items() if isinstance(v, type) and issubclass(v, BaseException)}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for top in PACKAGES:
        for path in sorted((REPO / top).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out.append((".".join(parts), path))
    return out


def _base_names(cls: ast.ClassDef) -> set[str]:
    names = set()
    for b in cls.bases:
        if isinstance(b, ast.Name):
            names.add(b.id)
        elif isinstance(b, ast.Attribute):
            names.add(b.attr)
    return names


def test_every_exception_class_derives_from_tandem_error():
    found, bad = [], []
    for mod, path in _modules():
        tree = ast.parse(path.read_text(), filename=str(path))
        top_level = {n.name for n in tree.body if isinstance(n, ast.ClassDef)}
        nested = [n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name not in top_level]
        # a class in a function or in a __main__ module cannot be imported: judge it by its bases
        for cls in nested + ([n for n in tree.body if isinstance(n, ast.ClassDef)] if mod.endswith("__main__") else []):
            if _base_names(cls) & BUILTIN_EXCEPTIONS and not _base_names(cls) & {"TandemError"}:
                bad.append(f"{mod}.{cls.name} (bases {sorted(_base_names(cls))})")
        if not top_level or mod.endswith("__main__"):
            continue
        module = importlib.import_module(mod)
        for name, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == mod and issubclass(cls, BaseException):
                found.append(f"{mod}.{name}")
                if not issubclass(cls, TandemError):
                    bad.append(f"{mod}.{name} (mro {[c.__name__ for c in cls.__mro__]})")
    assert not bad, "exceptions outside the TandemError tree:\n" + "\n".join(bad)
    assert len(found) >= 20, found  # the walk did find the project's errors


def test_the_helpers_name_the_value_and_the_choices():
    class E(TandemError, ValueError):
        pass

    assert str(E.choice("mode", "fast", ("rti", "ipopt"))) == "mode: 'fast' is not one of rti, ipopt"
    assert str(E.out_of_range("rate_hz", 0.0, 1, 500, "Hz")) == "rate_hz: 0.0 is outside [1, 500] Hz"
    assert isinstance(E.choice("k", 1, ()), E)
