"""The URDF verdict cache (`model.urdf_cache`): a file that passed yourdfpy's checks once is not
parsed by yourdfpy again, and an edited file is never answered from the cache."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control import RobotLoadError, load_robot
from oft_control.model import urdf as urdf_module
from oft_control.model.urdf import read_urdf
from oft_control.model.urdf_cache import verdict_key

from urdf_samples import three_link_urdf, write_urdf  # noqa: F401  (write_urdf is a fixture)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder (OFT_CACHE_DIR) and a counter of yourdfpy passes."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("OFT_CACHE_DIR", str(folder))
    calls = []
    real = urdf_module._yourdfpy_checks

    def counted(path, data):
        calls.append(path)
        return real(path, data)

    monkeypatch.setattr(urdf_module, "_yourdfpy_checks", counted)
    return folder, calls


def test_second_load_skips_yourdfpy_and_gives_the_same_info(cache, write_urdf):
    """Figure checked: the cached UrdfInfo equals the uncached one field by field (links aside)
    and the mass matrix at q = (0.3, −0.2, 0.5) is identical; yourdfpy runs once."""
    folder, calls = cache
    path = write_urdf(three_link_urdf(visual='\n    <visual><geometry><mesh filename='
                                             '"meshes/nowhere.stl"/></geometry></visual>'))
    first = read_urdf(path, use_cache=True)
    second = read_urdf(path, use_cache=True)
    full = read_urdf(path)
    assert len(calls) == 2                     # the miss and the uncached read, not the hit
    assert len(list((folder / "urdf").glob("*.json"))) == 1
    assert second.links == {} and set(first.links) == set(full.links)
    for name in ("path", "xml", "joint_types", "continuous_joints", "missing_effort",
                 "package_dirs", "unusable_effort", "mimic_joints", "missing_meshes"):
        assert getattr(second, name) == getattr(full, name), name
    assert second.missing_meshes == ["link 'link1': visual mesh 'meshes/nowhere.stl'"]
    q = np.array([0.3, -0.2, 0.5])
    a, b = load_robot(path), load_robot(path)
    assert len(calls) == 2
    np.testing.assert_array_equal(a.mass_matrix(q), b.mass_matrix(q))


def test_an_edited_urdf_gets_the_new_answer(cache, write_urdf):
    """Figure checked: after link 2's mass goes 1.5 → 3.0 kg in the file, the loaded model's
    mass of body 2 is 3.0 kg (not the cached 1.5), and an edit that breaks the inertia is
    refused although the earlier bytes passed."""
    _, calls = cache
    path = write_urdf(three_link_urdf())
    assert load_robot(path).model.inertias[2].mass == pytest.approx(1.5)
    path.write_text(three_link_urdf(masses=(2.0, 3.0, 1.0)))
    assert load_robot(path).model.inertias[2].mass == pytest.approx(3.0)
    assert len(calls) == 2
    path.write_text(three_link_urdf(inertia=(0.001, 0.001, 0.05)))
    with pytest.raises(RobotLoadError, match=r"link 'link2'.*triangle inequality"):
        load_robot(path)
    with pytest.raises(RobotLoadError, match=r"link 'link2'.*triangle inequality"):
        load_robot(path)                       # a failing file is never cached
    assert len(calls) == 4


def test_key_covers_every_byte():
    """Figure checked: one changed byte (a trailing space) changes the key."""
    text = three_link_urdf().encode()
    assert verdict_key(text) == verdict_key(bytes(text))
    assert verdict_key(text) != verdict_key(text + b" ")


def test_bad_entries_and_unwritable_cache_are_ignored(cache, write_urdf, monkeypatch, tmp_path):
    """Figure checked: a truncated entry counts as absent (yourdfpy runs again and the load
    succeeds); an empty OFT_CACHE_DIR writes nothing; a cache path that is a file is skipped."""
    folder, calls = cache
    path = write_urdf(three_link_urdf())
    load_robot(path)
    (entry,) = (folder / "urdf").glob("*.json")
    entry.write_text(entry.read_text()[:20])
    assert load_robot(path).nv == 3 and len(calls) == 2
    monkeypatch.setenv("OFT_CACHE_DIR", "")
    load_robot(path)
    load_robot(path)
    assert len(calls) == 4
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("OFT_CACHE_DIR", str(blocker))
    assert load_robot(path).nv == 3 and blocker.read_text() == "not a folder"


def test_every_model_module_the_check_reads_is_in_the_key():
    """The verdict's key digests the code that decides it: every module of `oft_control.model`
    that urdf.py imports (its rules moved to urdf_checks.py and urdf_paths.py) is listed in
    `VERDICT_SOURCES`, so editing a rule can never answer from an old verdict."""
    import ast
    from pathlib import Path

    from oft_control.model.urdf_cache import VERDICT_SOURCES

    source = Path(urdf_module.__file__)
    imported = {f"{node.module}.py" for node in ast.walk(ast.parse(source.read_text()))
                if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module}
    assert imported - {"disk_cache.py"} <= set(VERDICT_SOURCES), imported
    assert {"urdf_checks.py", "urdf_paths.py"} <= imported
