"""offline_opt.atomic: whole files or none, never a silent overwrite, the mode the umask says."""
import os
import stat

import pytest

from offline_opt.atomic import write_bytes_atomic, write_text_atomic


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_the_file_has_the_mode_a_plain_open_gives(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        write_text_atomic(tmp_path / "filters.json", "{}")
        (tmp_path / "plain").touch()  # what open() gives, for comparison
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "filters.json").stat().st_mode) == mode
    assert stat.S_IMODE((tmp_path / "plain").stat().st_mode) == mode


def test_an_existing_result_is_kept_and_no_part_file_is_left(tmp_path):
    target = tmp_path / "summary.json"
    write_text_atomic(target, "first")
    with pytest.raises(FileExistsError, match="summary.json"):
        write_text_atomic(target, "second")
    assert target.read_text() == "first"
    write_bytes_atomic(target, b"third", overwrite=True)
    assert target.read_text() == "third"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]
