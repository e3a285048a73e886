import shutil

import pytest

from bathyplan.errors import DataError
from bathyplan.world import datacache


def test_cache_dir_follows_the_environment(tmp_path):
    assert datacache.cache_dir({"BATHYPLAN_DATA": str(tmp_path)}) == tmp_path
    assert datacache.cache_dir({}).name == "bathyplan"


def test_sh2007_in_the_cache_has_the_pinned_checksum(sh2007_path):
    assert datacache.sha256_of(sh2007_path) == datacache.SH2007.sha256


def _local_copy(tmp_path, sh2007_path, sha256):
    source = tmp_path / "mirror" / "sh2007.bag"
    source.parent.mkdir()
    shutil.copy(sh2007_path, source)
    return datacache.DataFile("sh2007.bag", source.as_uri(), sha256)


def test_missing_file_is_downloaded_and_verified(tmp_path, sh2007_path):
    data = _local_copy(tmp_path, sh2007_path, datacache.SH2007.sha256)
    target = datacache.fetch(data, tmp_path / "cache")
    assert target.is_file() and datacache.sha256_of(target) == data.sha256
    assert not list((tmp_path / "cache").glob("*.part"))


def test_checksum_mismatch_is_refused_and_leaves_nothing(tmp_path, sh2007_path):
    data = _local_copy(tmp_path, sh2007_path, "0" * 64)
    with pytest.raises(DataError, match="expected 0000"):
        datacache.fetch(data, tmp_path / "cache")
    assert not list((tmp_path / "cache").iterdir())


def test_unreachable_source_says_how_to_get_the_file(tmp_path):
    data = datacache.DataFile("x.bag", (tmp_path / "nowhere.bag").as_uri(), "0" * 64)
    with pytest.raises(DataError, match="BATHYPLAN_DATA"):
        datacache.fetch(data, tmp_path / "cache")


def test_a_cached_file_that_differs_from_the_pinned_one_is_refused(tmp_path, sh2007_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    shutil.copy(sh2007_path, cache / "sh2007.bag")
    assert datacache.fetch(datacache.SH2007, cache) == cache / "sh2007.bag"
    assert (cache / "sh2007.bag.sha256").read_text().startswith(datacache.SH2007.sha256)
    with (cache / "sh2007.bag").open("r+b") as fh:  # one byte changed, same size
        fh.seek(1000)
        byte = fh.read(1)
        fh.seek(1000)
        fh.write(bytes([byte[0] ^ 0xFF]))
    with pytest.raises(DataError, match="not the pinned"):
        datacache.fetch(datacache.SH2007, cache)


def test_a_download_larger_than_the_limit_is_refused(tmp_path, sh2007_path, monkeypatch):
    data = _local_copy(tmp_path, sh2007_path, datacache.SH2007.sha256)
    monkeypatch.setattr(datacache, "MAX_DOWNLOAD_BYTES", 1000)
    with pytest.raises(DataError, match="larger than"):
        datacache.fetch(data, tmp_path / "cache")
    assert not list((tmp_path / "cache").iterdir())
