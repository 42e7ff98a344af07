"""The compiled-NLP cache: verified before loading, private fallback, stale builds, size cap, CLI."""

import hashlib
import os
import shutil
import time

import casadi as ca
import pytest
from helpers import plant_library

from viapoint.cli import main
from viapoint.errors import CacheError
from viapoint.physics import nlp_cache

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")
OPTS = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    """A private cache folder for this test."""
    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / "jit"


@pytest.fixture(scope="module")
def solver():
    """A one-variable NLP: small C code that compiles in a fraction of a second."""
    x = ca.SX.sym("x")
    return ca.nlpsol("tiny", "ipopt", {"x": x, "f": (x - 1.5) ** 2}, OPTS)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_compiled_library_has_a_checksum_and_is_reused_once_verified(cache, solver, monkeypatch):
    library = nlp_cache.compiled_library(solver)
    assert library.startswith(str(cache)) and library.endswith(".so")
    lib = cache / os.path.basename(library)
    assert (cache / (lib.name + ".mac")).read_text().strip() == nlp_cache.library_mac(lib, lib.read_bytes())
    assert [p.name for p in cache.iterdir() if p.is_dir()] == []  # the build folder is gone

    def no_compile(*a):
        raise AssertionError("a verified library was compiled again")

    monkeypatch.setattr(nlp_cache, "_compile", no_compile)
    assert nlp_cache.compiled_library(solver) == library
    assert float(ca.nlpsol("tiny", "ipopt", library, OPTS)(x0=0)["x"]) == pytest.approx(1.5)


def test_a_truncated_library_is_compiled_again_before_it_is_loaded(cache, solver):
    lib = cache / os.path.basename(nlp_cache.compiled_library(solver))
    whole = lib.read_bytes()
    lib.write_bytes(whole[: len(whole) // 2])  # what a full disk or a kill mid-copy leaves
    assert nlp_cache.defect(lib) == "its bytes do not match its checksum"
    assert nlp_cache.compiled_library(solver) == str(lib)
    assert lib.read_bytes() == whole
    assert float(ca.nlpsol("tiny", "ipopt", str(lib), OPTS)(x0=0)["x"]) == pytest.approx(1.5)


@pytest.mark.parametrize("checksum", ["kept", "removed"])
def test_a_planted_library_never_runs(cache, solver, tmp_path, checksum):
    lib = cache / os.path.basename(nlp_cache.compiled_library(solver))
    marker = tmp_path / "planted-library-ran"
    plant_library(lib, marker)
    if checksum == "removed":
        nlp_cache.checksum_path(lib).unlink()
    path = nlp_cache.compiled_library(solver)
    ca.nlpsol("tiny", "ipopt", path, OPTS)  # what the planner does with the path
    assert not marker.exists()
    assert nlp_cache.defect(lib) is None
    # The planted library was real: loading it does run its constructor.
    plant_library(tmp_path / "evil.so", marker)
    import ctypes

    ctypes.CDLL(str(tmp_path / "evil.so"))
    assert marker.exists()


def test_a_library_that_is_a_link_is_not_loaded(cache, solver, tmp_path):
    lib = cache / os.path.basename(nlp_cache.compiled_library(solver))
    elsewhere = tmp_path / "elsewhere.so"
    shutil.copy(lib, elsewhere)
    lib.unlink()
    lib.symlink_to(elsewhere)
    assert nlp_cache.defect(lib) == "it is not a regular file"
    nlp_cache.compiled_library(solver)
    assert not lib.is_symlink() and nlp_cache.defect(lib) is None


@pytest.fixture()
def unwritable_home(tmp_path, monkeypatch):
    """No VIAPOINT_CACHE, a home cache that cannot be created, and a private temp folder."""
    monkeypatch.delenv("VIAPOINT_CACHE", raising=False)
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker / "cache"))
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(temp))
    return temp / f"viapoint-jit-{os.geteuid()}"


def test_the_fallback_cache_is_created_private(unwritable_home, caplog):
    with caplog.at_level("WARNING", logger="viapoint.nlp_cache"):
        assert nlp_cache.cache_folder() == unwritable_home
    assert (unwritable_home.stat().st_mode & 0o777) == 0o700
    assert "not writable; using the private fallback" in caplog.text


def test_a_fallback_cache_open_to_others_is_refused(unwritable_home):
    unwritable_home.mkdir(mode=0o700)
    unwritable_home.chmod(0o755)
    with pytest.raises(CacheError, match=r"has mode 0755; it must be 0700"):
        nlp_cache.cache_folder()


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a folder to another user needs root")
def test_a_fallback_cache_of_another_user_is_refused(unwritable_home):
    unwritable_home.mkdir(mode=0o700)
    os.chown(unwritable_home, 65534, 65534)
    with pytest.raises(CacheError, match=r"belongs to user id 65534, not to this user"):
        nlp_cache.cache_folder()


def test_a_fallback_cache_that_is_a_link_is_refused(unwritable_home, tmp_path):
    target = tmp_path / "attacker"
    target.mkdir(mode=0o700)
    unwritable_home.symlink_to(target)
    with pytest.raises(CacheError, match="is not a directory .a link or a file."):
        nlp_cache.cache_folder()


def test_a_cache_others_can_write_is_refused(cache):
    cache.mkdir(parents=True)
    cache.chmod(0o777)
    with pytest.raises(CacheError, match="has mode 0777; it must be writable by its owner only"):
        nlp_cache.cache_folder()


def test_an_explicit_cache_that_cannot_be_created_is_an_error(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "file" / "cache"))
    with pytest.raises(CacheError, match="VIAPOINT_CACHE: cannot create or write the NLP cache"):
        nlp_cache.cache_folder()


def test_build_folders_of_killed_compiles_are_removed(cache, solver):
    cache.mkdir(parents=True)
    old = time.time() - nlp_cache.STALE_BUILD_S - 60
    for name in ("build-killed", "tmpk1ll3d"):
        (cache / name).mkdir()
        (cache / name / "nlp.c").write_bytes(b"x" * 1000)
        os.utime(cache / name, (old, old))
    (cache / "build-running").mkdir()  # a compile of another process, started just now
    nlp_cache.compiled_library(solver)
    assert sorted(p.name for p in cache.iterdir() if p.is_dir()) == ["build-running"]


def test_eviction_deletes_the_least_recently_used_libraries_down_to_the_cap(cache):
    cache.mkdir(parents=True)
    now = time.time()
    for i in range(5):  # nlp_0 is the oldest
        lib = cache / f"nlp_{i}.so"
        lib.write_bytes(bytes(1000))
        (cache / f"nlp_{i}.so.sha256").write_text(_sha(lib))
        os.utime(lib, (now - 100 + i, now - 100 + i))
    (cache / "nlp_gone.so.sha256").write_text("0" * 64)  # a checksum whose library was deleted
    removed = nlp_cache.evict(cache, cap_bytes=2500, keep=cache / "nlp_0.so")
    assert [p.name for p in removed] == ["nlp_1.so", "nlp_2.so", "nlp_3.so"]
    assert sorted(p.name for p in cache.iterdir()) == ["nlp_0.so", "nlp_0.so.sha256", "nlp_4.so", "nlp_4.so.sha256"]


def test_cache_command_reports_and_clears(cache, solver, capsys):
    nlp_cache.compiled_library(solver)
    size = sum(p.stat().st_size for p in cache.glob("*.so"))
    assert main(["cache", "--info"]) == 0
    out = capsys.readouterr().out
    assert f"folder      {cache}" in out
    assert "libraries   1 (1 verified, 0 to be compiled again)" in out
    assert f"{size / 2**20:.1f} MiB of a 128 MiB cap" in out
    assert main(["cache", "--clear"]) == 0
    assert f"cleared {cache}: removed 2 files" in capsys.readouterr().out
    assert [p.name for p in cache.iterdir()] == [".viapoint-cache"]  # only viapoint's marker is left
    with pytest.raises(SystemExit):
        main(["cache", "--info", "--clear"])
