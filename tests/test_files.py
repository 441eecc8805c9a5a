"""granflow.files: the one atomic writer, used by the DEM side, reproduce and the continuum outputs."""

from __future__ import annotations

import os
import stat

import pytest

from granflow.files import TMP_PREFIX, atomic_target, commit_target, write_atomic


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_written_files_have_an_ordinary_files_mode(tmp_path, umask_022):
    # tempfile.mkstemp alone gives 0o600: a shared output folder's other users could not read the results.
    for name, data in (("a.json", "{}\n"), ("b.png", b"\x89PNG")):
        path = write_atomic(tmp_path / name, data)
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        assert (path.read_bytes() if isinstance(data, bytes) else path.read_text()) == data
    tmp = atomic_target(tmp_path / "c.nc")
    tmp.write_bytes(b"CDF")
    path = commit_target(tmp, tmp_path / "c.nc")
    assert stat.S_IMODE(path.stat().st_mode) == 0o644 and not tmp.exists()
    assert not list(tmp_path.glob(f"{TMP_PREFIX}*"))


def test_every_writer_of_the_package_is_this_one(tmp_path, umask_022):
    from granflow import reproduce
    from granflow.continuum import io
    from granflow.dem import files

    assert files.write_atomic is write_atomic
    for path in (reproduce._write_atomic(tmp_path / "r.md", b"x"), io._atomic_write(tmp_path / "f.csv", "x")):
        assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = write_atomic(tmp_path / "r.json", "old")
    with pytest.raises(TypeError):
        write_atomic(path, 12345)  # neither str nor bytes
    assert path.read_text() == "old" and not list(tmp_path.glob(f"{TMP_PREFIX}*"))
