"""camgeo.io.atomic_write: the block either replaces the file whole or leaves it as it was."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from camgeo.io import atomic_write, write_bytes_atomic, write_text_atomic


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_atomic_write_creates_a_new_file(tmp_path):
    target = tmp_path / "new.txt"
    with atomic_write(target) as file:
        file.write("héllo\n")
    assert target.read_bytes() == "héllo\n".encode()
    assert _leftovers(tmp_path) == []


def test_atomic_write_replaces_on_success(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with atomic_write(target) as file:
        file.write("new")
        # Nothing is visible at the target until the block ends.
        assert target.read_text() == "old"
    assert target.read_text() == "new"
    assert _leftovers(tmp_path) == []


def test_atomic_write_failure_leaves_the_original_and_no_temporary(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_write(target) as file:
            file.write("half of the new con")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_atomic_write_failure_on_a_new_file_creates_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(tmp_path / "b.bin", "wb") as file:
            file.write(b"\x00")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_binary_takes_numpy_buffers(tmp_path):
    data = np.arange(5, dtype=np.uint8)
    write_bytes_atomic(tmp_path / "a.bin", data)
    assert (tmp_path / "a.bin").read_bytes() == bytes(range(5))


def test_write_text_atomic_returns_the_path(tmp_path):
    path = write_text_atomic(tmp_path / "t.md", "| a |\n")
    assert path == tmp_path / "t.md"
    assert path.read_text() == "| a |\n"


def test_atomic_write_keeps_the_permissions_of_an_existing_file(tmp_path):
    target = tmp_path / "script.sh"
    target.write_text("old")
    os.chmod(target, 0o750)
    write_text_atomic(target, "new")
    assert stat.S_IMODE(target.stat().st_mode) == 0o750


def test_atomic_write_gives_a_new_file_the_usual_permissions(tmp_path):
    mask = os.umask(0o022)
    os.umask(mask)
    path = write_text_atomic(tmp_path / "new.txt", "x")
    # mkstemp makes 0o600 files; the target must not inherit that.
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask


def test_atomic_write_follows_a_symlink(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    write_text_atomic(link, "new")
    assert link.is_symlink()
    assert real.read_text() == "new"


def test_atomic_write_rejects_an_unknown_mode(tmp_path):
    with pytest.raises(ValueError, match="mode must be one of 'w', 'wt', 'wb'; got 'a'"):
        with atomic_write(tmp_path / "a.txt", "a"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_rejects_encoding_in_binary_mode(tmp_path):
    with pytest.raises(ValueError, match="binary mode"):
        with atomic_write(tmp_path / "a.bin", "wb", encoding="utf-8"):
            pass


def test_atomic_write_rejects_a_non_path(tmp_path):
    with pytest.raises(TypeError, match="path must be a str or os.PathLike; got int"):
        with atomic_write(3):
            pass


def test_atomic_write_rejects_a_folder(tmp_path):
    with pytest.raises(IsADirectoryError, match="path must be a file"):
        write_text_atomic(tmp_path, "x")


def test_atomic_write_into_a_missing_folder_raises_oserror(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_text_atomic(tmp_path / "missing" / "a.txt", "x")


def test_write_helpers_reject_the_wrong_payload(tmp_path):
    with pytest.raises(TypeError, match="text must be a str"):
        write_text_atomic(tmp_path / "a.txt", b"x")
    with pytest.raises(TypeError, match="data must be bytes-like"):
        write_bytes_atomic(tmp_path / "a.bin", "x")
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_into_a_missing_folder_names_the_target(tmp_path):
    """Issue 14: the error named the hidden temporary file, not the file being written."""
    target = tmp_path / "missing" / "camera.json"
    with pytest.raises(FileNotFoundError) as raised:
        write_text_atomic(target, "x")
    assert raised.value.filename == str(target)
    assert str(target) in str(raised.value) and ".tmp" not in str(raised.value)
    assert "missing" in str(raised.value)


def test_a_full_disk_names_the_target(tmp_path, monkeypatch):
    """ENOSPC while flushing (no file name in the error) comes back naming the target."""
    import errno

    from camgeo.io import atomic

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full)
    target = tmp_path / "a.txt"
    with pytest.raises(OSError, match="No space left on device") as raised:
        write_text_atomic(target, "x")
    assert raised.value.errno == errno.ENOSPC and raised.value.filename == str(target)
    assert sorted(tmp_path.iterdir()) == []


def test_an_error_about_another_file_is_left_alone(tmp_path):
    with pytest.raises(FileNotFoundError) as raised:
        with atomic_write(tmp_path / "a.txt") as file:
            file.write(open(tmp_path / "other.txt").read())  # noqa: SIM115
    assert raised.value.filename == str(tmp_path / "other.txt")
