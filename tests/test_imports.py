"""The seam and the house rules hold at import time (issue 10, points 2 and 3).

* Importing any module of calibration, vision, world, control, runtime or offline loads
  neither the simulator (``foosworld.sim``) nor the hardware drivers (``foosworld.hardware``):
  each is imported in a fresh interpreter and ``sys.modules`` is checked.
* No module imports a private name (``_x``) from another package; no CLI module imports
  another CLI module; ``world.py`` and ``calibration/`` do not import each other both ways.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = SRC / "foosworld"
SEAM_SIDE = ("calibration", "vision", "world", "control", "runtime", "offline")
DEVICES = ("foosworld.sim", "foosworld.hardware")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules(top: str) -> list[str]:
    single = PKG / f"{top}.py"
    if single.is_file():
        return [f"foosworld.{top}"]
    return sorted(_module_name(p) for p in (PKG / top).rglob("*.py"))


SEAM_MODULES = [m for top in SEAM_SIDE for m in _modules(top)]


def test_the_seam_modules_are_found() -> None:
    assert "foosworld.world" in SEAM_MODULES
    assert "foosworld.calibration.solve" in SEAM_MODULES
    assert "foosworld.runtime.session" in SEAM_MODULES


def test_no_seam_module_loads_the_simulator_or_the_hardware() -> None:
    # A fresh interpreter; between two modules every foosworld module is dropped from
    # sys.modules again, so each import starts as cold as in its own process (numpy and
    # OpenCV stay loaded: they are not what is checked, and loading them 50 times is slow).
    code = (
        "import importlib, json, sys\n"
        "out = {}\n"
        "for name in json.loads(sys.argv[1]):\n"
        "    for m in [m for m in sys.modules if m == 'foosworld' or m.startswith('foosworld.')]:\n"
        "        del sys.modules[m]\n"
        "    importlib.import_module(name)\n"
        "    out[name] = sorted(m for m in sys.modules if m.split('.')[:2] in "
        "(['foosworld', 'sim'], ['foosworld', 'hardware']))\n"
        "print(json.dumps(out))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, json.dumps(SEAM_MODULES)],
        capture_output=True,
        text=True,
        check=False,
        env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, f"importing the seam modules failed:\n{proc.stderr}"
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(loaded) == set(SEAM_MODULES)
    bad = {name: mods for name, mods in loaded.items() if mods}
    assert not bad, f"modules that load a device package when imported: {bad}"


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(absolute module, names imported from it, line) of every import in a file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = _module_name(path).split(".")
    if path.name != "__init__.py":
        here = here[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                out.append((alias.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = here[: len(here) - node.level + 1]
                mod = ".".join([*base, mod] if mod else base)
            out.append((mod, [a.name for a in node.names], node.lineno))
    return out


def _package_of(module: str) -> str:
    """foosworld.calibration.pipeline → foosworld.calibration; foosworld.world → foosworld.world."""
    parts = module.split(".")
    return ".".join(parts[:2])


ALL_FILES = sorted(PKG.rglob("*.py"))


@pytest.mark.parametrize("path", ALL_FILES, ids=lambda p: str(p.relative_to(PKG)))
def test_no_private_name_crosses_a_package(path: Path) -> None:
    own = _package_of(_module_name(path))
    bad = []
    for mod, names, line in _imports(path):
        if not mod.startswith("foosworld") or _package_of(mod) == own:
            continue
        bad += [f"line {line}: {n} from {mod}" for n in names if n.startswith("_") and not n.startswith("__")]
        if any(p.startswith("_") and not p.startswith("__") for p in mod.split(".")):
            bad.append(f"line {line}: private module {mod}")
    assert not bad, f"{path.relative_to(SRC)} imports private names of another package: {bad}"


def test_no_cli_module_imports_another() -> None:
    bad = []
    for path in sorted((PKG / "cli").glob("*.py")):
        me = _module_name(path)
        if path.name in ("__init__.py", "__main__.py"):
            continue  # the dispatcher names the commands
        for mod, names, line in _imports(path):
            targets = [mod] if mod != "foosworld.cli" else [f"foosworld.cli.{n}" for n in names]
            bad += [f"{me} line {line}: {t}" for t in targets if t.startswith("foosworld.cli") and t != me]
    assert not bad, f"CLI modules importing CLI modules: {bad}"


def _package_imports(prefix: str) -> set[str]:
    files = [PKG / "world.py"] if prefix == "foosworld.world" else sorted((PKG / "calibration").rglob("*.py"))
    return {mod for f in files for mod, _, _ in _imports(f)}


def test_world_and_calibration_do_not_import_each_other() -> None:
    world_uses_calibration = any(
        m.startswith("foosworld.calibration") for m in _package_imports("foosworld.world")
    )
    calibration_uses_world = "foosworld.world" in _package_imports("foosworld.calibration")
    assert not (world_uses_calibration and calibration_uses_world), (
        "world.py imports calibration/ and calibration/ imports world.py: one of them must not"
    )


def test_only_acquisition_drives_the_table() -> None:
    """Among calibration's modules only acquire.py calls the table; the solver is pure."""
    device_calls = {
        "grab",
        "grab_roi",
        "move_to",
        "drive",
        "read_encoders",
        "set_angle",
        "stop",
        "sleep",
        "now",
    }
    bad = []
    for path in sorted((PKG / "calibration").glob("*.py")):
        if path.name == "acquire.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                if node.func.attr in device_calls:
                    bad.append(f"{path.name} line {node.lineno}: .{node.func.attr}()")
    assert not bad, f"calibration code other than acquire.py that drives the table: {bad}"
    io = {"time", "pathlib", "os", "io", "foosworld.interfaces", "foosworld.calibration.acquire"}
    solver = {mod for mod, _, _ in _imports(PKG / "calibration" / "solve.py")}
    assert not solver & io, f"calibration/solve.py imports {sorted(solver & io)}: it must stay pure"
