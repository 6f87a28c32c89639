"""Files stamped with the SHA-256 of their own bytes: oft's own, unedited files are recognised,
an edit of one byte or a copied marker is not."""

from __future__ import annotations

import hashlib

from oft_control.results.stamp import PLACEHOLDER, STAMP_PREFIX, is_stamped, is_unedited, \
    placeholder_text, stamp


def test_the_stamp_is_the_digest_of_the_blanked_file(tmp_path):
    """The 64 digits are sha256 of the file with them zeroed (recomputed here with hashlib)."""
    data = f'{{"format": "x", "digest": "{placeholder_text()}", "v": 1}}\n'.encode()
    stamped = stamp(data)
    digits = stamped.split(STAMP_PREFIX)[1][:64]
    assert digits == hashlib.sha256(data).hexdigest().encode()
    assert is_stamped(stamped) and not is_stamped(data.replace(PLACEHOLDER, b"1" * 64))
    path = tmp_path / "f.json"
    path.write_bytes(stamped)
    assert is_unedited(path)


def test_one_changed_byte_or_a_copied_stamp_is_not_ours(tmp_path):
    """Editing one byte (the stamp kept), appending, a second stamp, a symlink: not ours."""
    stamped = stamp(f"<head>{placeholder_text()}</head><body>result 1</body>".encode())
    assert is_stamped(stamped)
    assert not is_stamped(stamped.replace(b"result 1", b"result 2"))
    assert not is_stamped(stamped + b"\n")
    assert not is_stamped(stamped + stamped)
    (tmp_path / "real.html").write_bytes(stamped)
    (tmp_path / "link.html").symlink_to(tmp_path / "real.html")
    assert is_unedited(tmp_path / "real.html") and not is_unedited(tmp_path / "link.html")
    assert not is_unedited(tmp_path / "missing.html")
