"""The layering contract: chapters -> lsmarm / spinnaker -> lsmarm.backends -> the native module.

Every import in the packages (module level or inside functions, absolute or relative) is read from the
source with ``ast`` and checked against the floors below; nothing may point back up. Adding an upward
import makes this test fail and names the file, the line and the rule."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lsmarm", "spinnaker", "chapters")

# the network description and the compiled kernel: the floor every simulator stands on
DESCRIPTION = ("lsmarm.params", "lsmarm.liquid", "lsmarm.encoding", "lsmarm.readout", "lsmarm._kernel")

RULES = [
    # (modules the rule covers, imports they may not make, why)
    ("lsmarm", ("chapters", "spinnaker", "tests"), "the library never names a package above it"),
    ("spinnaker", ("chapters", "tests"), "the SpiNNaker layer stands on lsmarm, below the chapters"),
    ("chapters", ("tests",), "chapters never import the test suite"),
]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path):
    """(line, imported module) for every import in ``path``, relative imports resolved."""
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            if node.module:
                yield node.lineno, target
            for a in node.names:  # "from . import x" imports the submodule (or a name of) x
                yield node.lineno, f"{target}.{a.name}"


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _sources():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def _violations():
    out = []
    for path in _sources():
        mod = _module_name(path)
        for line, name in _imports(path):
            for scope, banned, why in RULES:
                if _under(mod, scope) and any(_under(name, b) for b in banned):
                    out.append(f"{path.relative_to(ROOT)}:{line} imports {name} ({why})")
            if _under(mod, "lsmarm.backends") and _under(name, "lsmarm") and not (
                    _under(name, "lsmarm.backends") or any(_under(name, d) for d in DESCRIPTION)):
                out.append(f"{path.relative_to(ROOT)}:{line} imports {name} (lsmarm.backends stands only on the "
                           "network description and the native module)")
            if any(_under(mod, d) for d in DESCRIPTION) and _under(name, "lsmarm") and not any(
                    _under(name, d) for d in DESCRIPTION):
                out.append(f"{path.relative_to(ROOT)}:{line} imports {name} (the network description imports no "
                           "simulator or anything above it)")
    return out


def test_no_import_points_up():
    assert _violations() == []


def test_the_contract_sees_an_upward_import(tmp_path, monkeypatch):
    """The checker itself: an upward import planted in a copy of a module is reported."""
    bad = ROOT / "lsmarm" / "_layering_probe.py"
    assert not bad.exists()
    bad.write_text("def f():\n    from chapters.ch5 import experiment\n    from ..spinnaker import emulator\n")
    try:
        v = _violations()
    finally:
        bad.unlink()
    assert any("_layering_probe.py:2 imports chapters.ch5" in x for x in v)


@pytest.mark.parametrize("pkg", ["chapters.ch3", "chapters.ch4", "chapters.ch5", "chapters.ch6", "chapters.ch7", "chapters.portability",
                                 "chapters.thesis", "chapters.sweep"])
def test_chapters_have_no_argument_parsing_or_training_loop(pkg):
    """A chapter composes library pieces: no argparse, no seed derivation, no loop over training trials."""
    folder = ROOT.joinpath(*pkg.split("."))
    for path in folder.rglob("*.py"):
        text = path.read_text()
        for banned in ("argparse", "SeedSequence(seed", "spawn(", "partial_fit(", "run_trials("):
            assert banned not in text, f"{path.relative_to(ROOT)} contains {banned!r}"
