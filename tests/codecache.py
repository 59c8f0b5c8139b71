"""Expensive, deterministic test artefacts kept between runs, keyed by everything that made them.

Importable from any test module (``tests/conftest.py`` puts this folder on ``sys.path``).

A simulator run is a pure function of foosworld's code, the installed libraries, the
renderer and the run's own arguments (the simulator's clock, not the wall clock, drives
everything; tests/experiments/test_generalize.py and tests/runtime/test_play.py check that
the same seed gives the same result). :func:`cached_dir` keeps what such a run wrote in
pytest's cache folder (``.pytest_cache/d/foosworld``) under a key made of

* every file of the imported ``foosworld`` package (source, tables, data), byte for byte;
* the name and version of every installed distribution, the Python version, the machine and
  its processor's model;
* the environment variables that choose the renderer and the libraries' thread counts;
* the bytes of one frame the simulator renders here (Mesa's version, its driver);
* the run's own arguments.

Change any of them and the run is made again; nothing is ever reused across a code
change. The tests read a copy, so they cannot spoil the kept one. ``FOOSWORLD_TEST_CACHE=0``
(or ``pytest --cache-clear``, or ``-p no:cacheprovider``) makes every run afresh; a fresh
clone (CI) has no cache and makes them too.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata
import os
import platform
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest

ENV_VARS = (
    "MUJOCO_GL",
    "PYOPENGL_PLATFORM",
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "LP_NUM_THREADS",
)
DONE = ".complete"  # written last: a folder without it is not a finished run


@functools.cache
def package_fingerprint() -> str:
    """SHA-256 of the imported foosworld package's files, the installed distributions, Python and
    the machine, and the renderer- and thread-choosing environment variables."""
    import foosworld

    h = hashlib.sha256()
    pkg = Path(foosworld.__file__).resolve().parent
    for p in sorted(pkg.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(p.relative_to(pkg).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    dists = sorted(f"{d.metadata['Name']}=={d.version}" for d in importlib.metadata.distributions())
    h.update("\n".join(dists).encode())
    h.update(f"{sys.version}\n{platform.machine()}\n{platform.system()}\n{_cpu_model()}".encode())
    for var in ENV_VARS:
        h.update(f"\n{var}={os.environ.get(var, '')}".encode())
    return h.hexdigest()


def _cpu_model() -> str:
    """The processor's model name: the same seed can roll a simulated ball elsewhere on another
    processor's floating point (the physics' vector paths), so a run is not reused across them."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor()


@functools.cache
def render_fingerprint() -> str:
    """SHA-256 of a window of one frame the simulator renders on this machine (noise and all)."""
    from foosworld.sim.poses import reference_pose
    from foosworld.sim.profiles import load_profile
    from foosworld.sim.table import SimTable

    profile = load_profile("eutaft")
    sim = SimTable(profile, reference_pose(2, profile), seed=0)
    try:
        frame = sim.frames.grab_roi(560, 420, 320, 240)
        return hashlib.sha256(frame.image.tobytes()).hexdigest()
    finally:
        sim.close()


def enabled(config: pytest.Config) -> bool:
    return os.environ.get("FOOSWORLD_TEST_CACHE", "1") != "0" and getattr(config, "cache", None) is not None


def cached_dir(
    config: pytest.Config,
    name: str,
    args: Sequence[str],
    build: Callable[[Path], None],
    into: Path,
) -> Path:
    """``into``, filled by ``build(into)`` — or with a copy of what an earlier ``build`` made from the
    same code, libraries, renderer and ``args``. ``build`` raising: nothing is kept."""
    if not enabled(config):
        build(into)
        return into
    h = hashlib.sha256()
    for part in (package_fingerprint(), render_fingerprint(), *args):
        h.update(part.encode() + b"\0")
    key = h.hexdigest()[:24]
    root = Path(config.cache.mkdir(f"foosworld-{name}"))
    kept = root / key
    with _locked(root / ".lock"):  # two xdist workers wanting it: one makes it, the other waits
        if not (kept / DONE).is_file():
            tmp = Path(tempfile.mkdtemp(prefix=".new-", dir=root))
            tmp.chmod(0o755)  # mkdtemp's is 0700
            try:
                build(tmp)
                (tmp / DONE).write_text(" ".join(args) + "\n")
                os.rename(tmp, kept)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            for old in root.iterdir():  # earlier code's runs are never used again
                if old.name not in (key, ".lock"):
                    shutil.rmtree(old, ignore_errors=True)
    shutil.copytree(kept, into, dirs_exist_ok=True, ignore=shutil.ignore_patterns(DONE))
    return into


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` across processes (none where fcntl is missing)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: the rename above is still atomic
        yield
        return
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
