"""numba's cache re-compiles a function only when its own file changes: `_compiled_cache` drops
the cached machine code of every compiled file when any of them changed."""

import os

from oft_control import _compiled_cache
from oft_control._compiled_cache import cache_dir, drop_stale, sources_digest


def _fake_package(tmp_path):
    """Two 'compiled' files with a numba cache entry each (as numba names them)."""
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    files = [cache / "a.f-3.py311.nbi", cache / "a.f-3.py311.1.nbc", cache / "b.g-1.py311.nbi"]
    for f in files:
        f.write_bytes(b"machine code")
    (cache / "unrelated.pyc").write_bytes(b"kept")
    return cache, files


def test_cache_dir_is_numbas_in_tree_pycache(tmp_path):
    """For a writable source folder numba caches in its __pycache__ (the in-tree locator)."""
    (tmp_path / "a.py").write_text("x = 1\n")
    assert cache_dir(tmp_path / "a.py") == tmp_path / "__pycache__"


def test_unmarked_caches_are_dropped_once_then_kept(tmp_path):
    """First call: the 3 cache files of unknown provenance go, markers hold the digest; a
    second call with the same sources removes nothing; other files are never touched."""
    cache, files = _fake_package(tmp_path)
    removed = drop_stale(tmp_path, ("a.py", "b.py"))
    assert sorted(removed) == sorted(files)
    digest = sources_digest(tmp_path, ("a.py", "b.py"))
    assert (cache / "a.oft-sources.sha256").read_text() == digest
    for f in files:
        f.write_bytes(b"machine code")
    assert drop_stale(tmp_path, ("a.py", "b.py")) == []
    assert all(f.exists() for f in files) and (cache / "unrelated.pyc").exists()


def test_editing_one_file_drops_the_cache_of_every_file(tmp_path):
    """b.py edited: a.py's cache goes too (a.py's compiled code may call b.py's)."""
    cache, files = _fake_package(tmp_path)
    drop_stale(tmp_path, ("a.py", "b.py"))
    for f in files:
        f.write_bytes(b"machine code")
    (tmp_path / "b.py").write_text("y = 3\n")
    assert sorted(drop_stale(tmp_path, ("a.py", "b.py"))) == sorted(files)


def test_the_package_sources_exist_and_hold_compiled_code():
    """Every file of COMPILED_SOURCES exists, and every package file that calls njit is listed."""
    root = os.path.dirname(_compiled_cache.__file__)
    listed = set(_compiled_cache.COMPILED_SOURCES)
    compiled = set()
    for folder, _, names in os.walk(root):
        for name in names:
            if name.endswith(".py") and "njit(" in open(os.path.join(folder, name)).read():
                compiled.add(os.path.relpath(os.path.join(folder, name), root))
    compiled.discard("_compiled_cache.py")
    assert compiled <= listed and all(os.path.exists(os.path.join(root, p)) for p in listed)


def test_make_rebuilds_the_kernels_when_a_compiled_source_changes():
    """Every file of COMPILED_SOURCES is a prerequisite of the Makefile's kernel warm-up
    (KERNEL_SOURCES, `$(wildcard …)` expanded), so `make` rebuilds the ahead-of-time module."""
    import glob
    import re

    root = os.path.dirname(os.path.dirname(_compiled_cache.__file__))
    text = open(os.path.join(root, "Makefile")).read().replace("\\\n", " ")
    value = re.search(r"^KERNEL_SOURCES\s*:=(.*)$", text, re.M).group(1)
    listed = set()
    for word in re.sub(r"\$\(wildcard ([^)]*)\)", r"\1", value).split():
        listed |= {os.path.relpath(p, os.path.join(root, "oft_control"))
                   for p in glob.glob(os.path.join(root, word))}
    assert set(_compiled_cache.COMPILED_SOURCES) <= listed
    assert re.search(r"^\$\(WARM\):.*\$\(KERNEL_SOURCES\)", text, re.M)
