"""The regressor grid of a run's reference kept on disk (`regressor.grid_cache`): a hit is the
computed grid to the last bit, an edited URDF or another trajectory is a new entry, a damaged
entry is computed afresh, and the folder stays within its bound."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control import load_robot
from oft_control.regressor import grid_cache
from oft_control.regressor.base_parameters import BaseParameterRegressor
from oft_control.trajectory import paper_trajectory

from urdf_samples import three_link_urdf, write_urdf  # noqa: F401  (write_urdf is a fixture)

GRID = np.linspace(0.0, 2.0, 4001)        # 0.5 ms over 2 s: above grid_cache.MIN_POINTS


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder and a counter of the regressor evaluations on a grid."""
    monkeypatch.setenv("OFT_CACHE_DIR", str(tmp_path / "cache"))
    calls = []
    real = BaseParameterRegressor.matrix

    def counted(self, q, v, a):
        calls.append(np.shape(q)[0])
        return real(self, q, v, a)

    monkeypatch.setattr(BaseParameterRegressor, "matrix", counted)
    return tmp_path / "cache" / grid_cache.KIND, calls


def test_a_hit_is_the_computed_grid_bit_for_bit(cache):
    """Two-link URDF, T1, 4001 points: the second regressor of the same arm reads one entry
    (no Pinocchio call on the grid) and returns Y_d and Ẏ_d equal to the first's exactly."""
    folder, calls = cache
    first = BaseParameterRegressor(load_robot("two_link")).along_trajectory(
        paper_trajectory("T1"), GRID)
    assert calls == [GRID.size + 4] and len(list(folder.glob("*.npy"))) == 1
    calls.clear()
    again = BaseParameterRegressor(load_robot("two_link")).along_trajectory(
        paper_trajectory("T1"), GRID)
    assert calls == []
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)


def test_an_edited_urdf_and_another_trajectory_are_new_entries(cache, write_urdf):
    """The planar 3-link arm with joint 2 moved from 0.4 m to 0.5 m along x: the grid of the
    edited file is its own (equal to a direct evaluation, unequal to the first arm's); T2 on
    the first arm is a third entry."""
    folder, calls = cache
    text = three_link_urdf()
    path = write_urdf(text)
    y1, _ = BaseParameterRegressor(load_robot(str(path))).along_trajectory(
        _three_joint_trajectory(), GRID)
    path.write_text(text.replace('<origin xyz="0.4 0 0"', '<origin xyz="0.5 0 0"', 1))
    edited = BaseParameterRegressor(load_robot(str(path)))
    y2, _ = edited.along_trajectory(_three_joint_trajectory(), GRID)
    assert len(calls) == 2 and len(list(folder.glob("*.npy"))) == 2
    s = _three_joint_trajectory().evaluate(GRID[::500])
    np.testing.assert_array_equal(y2[::500], BaseParameterRegressor.matrix(edited, s.q, s.qd,
                                                                           s.qdd))
    assert not np.array_equal(y1, y2)
    BaseParameterRegressor(load_robot(str(path))).along_trajectory(
        _three_joint_trajectory(amplitude=0.2), GRID)
    assert len(calls) == 4 and len(list(folder.glob("*.npy"))) == 3


def test_a_damaged_entry_is_computed_afresh(cache):
    """An entry cut to half its bytes is ignored: the grid is computed again, the same."""
    folder, calls = cache
    reg = BaseParameterRegressor(load_robot("two_link"))
    y, _ = reg.along_trajectory(paper_trajectory("T1"), GRID)
    (entry,) = folder.glob("*.npy")
    entry.write_bytes(entry.read_bytes()[: entry.stat().st_size // 2])
    calls.clear()
    y_again, _ = BaseParameterRegressor(load_robot("two_link")).along_trajectory(
        paper_trajectory("T1"), GRID)
    assert calls == [GRID.size + 4]
    np.testing.assert_array_equal(y, y_again)


@pytest.mark.parametrize("damage", ["flip one bit", "NaN in the data", "cut the digest"])
def test_an_entry_of_the_right_size_but_other_bytes_is_computed_afresh(cache, damage):
    """One bit flipped in the middle of the data, one value set to NaN, or the trailing
    CRC-32 cut off: the entry is not read as a grid (the checksum differs or the size does);
    the grid is computed again and equals the first."""
    import struct

    folder, calls = cache
    y, _ = BaseParameterRegressor(load_robot("two_link")).along_trajectory(
        paper_trajectory("T1"), GRID)
    (entry,) = folder.glob("*.npy")
    raw = bytearray(entry.read_bytes())
    middle = len(raw) // 2
    if damage == "flip one bit":
        raw[middle] ^= 0x10
    elif damage == "NaN in the data":
        raw[middle - middle % 8:middle - middle % 8 + 8] = struct.pack("<d", float("nan"))
    else:
        raw = raw[:-grid_cache.DIGEST_BYTES]
    entry.write_bytes(bytes(raw))
    calls.clear()
    y_again, _ = BaseParameterRegressor(load_robot("two_link")).along_trajectory(
        paper_trajectory("T1"), GRID)
    assert calls == [GRID.size + 4]
    np.testing.assert_array_equal(y, y_again)


def test_a_writer_stopped_midway_leaves_no_file_and_old_leftovers_are_trimmed(cache,
                                                                             monkeypatch):
    """Ctrl-C between writing and renaming leaves no temporary file; a temporary file of a
    writer killed over an hour ago is removed by the next store's trim, a fresh one kept."""
    import os
    import time

    from oft_control.model import disk_cache

    folder, _ = cache
    folder.mkdir(parents=True)

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(disk_cache.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        disk_cache.write_entry(folder / "x.npy", b"data")
    assert list(folder.iterdir()) == []
    monkeypatch.undo()
    monkeypatch.setenv("OFT_CACHE_DIR", str(folder.parent))
    old, fresh = folder / ".aaaaaaaaaaaaaaaa.old.tmp", folder / ".bbbbbbbbbbbbbbbb.new.tmp"
    for p in (old, fresh):
        p.write_bytes(b"partial")
    hours_ago = time.time() - 2 * grid_cache.STALE_TEMPORARY_S
    os.utime(old, (hours_ago, hours_ago))
    BaseParameterRegressor(load_robot("two_link")).along_trajectory(paper_trajectory("T1"), GRID)
    assert not old.exists() and fresh.exists() and len(list(folder.glob("*.npy"))) == 1


def test_a_subclass_has_entries_of_its_own(cache):
    """A regressor subclass that computes other columns does not read its parent's grid."""
    folder, _ = cache

    class Doubled(BaseParameterRegressor):
        def matrix(self, q, v, a):
            return 2.0 * super().matrix(q, v, a)

    y, _ = BaseParameterRegressor(load_robot("two_link")).along_trajectory(
        paper_trajectory("T1"), GRID)
    y2, _ = Doubled(load_robot("two_link")).along_trajectory(paper_trajectory("T1"), GRID)
    np.testing.assert_array_equal(y2, 2.0 * y)
    assert len(list(folder.glob("*.npy"))) == 2


def test_the_folder_keeps_the_most_recent_entries_within_its_bound(cache, monkeypatch):
    """With the bound at 2.5 entries' size, three grids leave the two most recent."""
    folder, _ = cache
    reg = BaseParameterRegressor(load_robot("two_link"))
    size = (GRID.size + 4) * reg.num_joints * reg.num_parameters * 8 + 128 + 32
    monkeypatch.setattr(grid_cache, "MAX_CACHE_BYTES", int(2.5 * size))
    names = []
    for name in ("T1", "T2", "T3"):
        reg.along_trajectory(paper_trajectory(name), GRID)
        names.append({p.name for p in folder.glob("*.npy")})
    assert [len(n) for n in names] == [1, 2, 2]
    assert names[1] - names[2] == names[0]          # the oldest (T1's) went


def test_a_short_grid_is_not_cached(cache):
    """Below MIN_POINTS (here 201 points) nothing is written."""
    folder, _ = cache
    BaseParameterRegressor(load_robot("two_link")).along_trajectory(
        paper_trajectory("T1"), np.linspace(0.0, 0.1, 201))
    assert not folder.exists() or not list(folder.glob("*.npy"))


def _three_joint_trajectory(amplitude: float = 0.3):
    """A smooth 3-joint trajectory (the home family about zero)."""
    from oft_control.trajectory import home_trajectory

    return home_trajectory(np.zeros(3), -np.full(3, 2.5), np.full(3, 2.5), amplitude=amplitude)
