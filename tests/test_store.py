"""The on-disk primitive store and the worker processes: cached and parallel results equal computed ones."""

from pathlib import Path

import numpy as np
import pytest

import viapoint
from viapoint.experiments.config import RunConfig
from viapoint.experiments.runs import learn
from viapoint.learning.trial import TrialEnv

PRIMITIVES = [(0, 9), (9, 20), (20, 31, 40), (40, 47, 55, 60, 66, 75)]


def _env(arm, tmp_path, **kw):
    from viapoint.data.letters import letter

    return TrialEnv(arm, letter("a", arm), store=tmp_path / "store", **kw)


def _same(a, b):
    assert a.indices == b.indices and a.failed == b.failed
    assert np.array_equal(a.cost, b.cost, equal_nan=True)
    for name in ("t", "q", "pen"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.integral, b.integral)


def test_stored_primitives_equal_recomputed_ones_bit_for_bit(arm, tmp_path):
    first = _env(arm, tmp_path)
    computed = [first.primitive(p) for p in PRIMITIVES]
    assert first.store.stats.misses == len(PRIMITIVES) and first.store.stats.writes == len(PRIMITIVES)
    second = _env(arm, tmp_path)
    for p, c in zip(PRIMITIVES, computed):
        _same(second.primitive(p), c)
    assert second.store.stats.hits == len(PRIMITIVES)
    files = sorted((tmp_path / "store").rglob("*.npz"))
    assert len(files) == len(PRIMITIVES)
    with np.load(files[0], allow_pickle=False) as npz:  # plain arrays, no pickled objects
        assert set(npz.files) == {"meta", "values"} and npz["values"].dtype == np.float64


def test_damaged_entries_are_ignored_and_recomputed(arm, tmp_path):
    first = _env(arm, tmp_path)
    computed = [first.primitive(p) for p in PRIMITIVES]
    files = sorted((tmp_path / "store").rglob("*.npz"))
    files[0].write_bytes(files[0].read_bytes()[:100])  # torn
    raw = bytearray(files[1].read_bytes())
    raw[len(raw) // 2] ^= 0xFF  # one flipped byte inside the arrays
    files[1].write_bytes(bytes(raw))
    files[2].write_bytes(b"not a zip file")
    second = _env(arm, tmp_path)
    for p, c in zip(PRIMITIVES, computed):
        _same(second.primitive(p), c)
    assert second.store.stats.damaged == 3 and second.store.stats.hits == 1
    third = _env(arm, tmp_path)  # the damaged entries were rewritten
    [third.primitive(p) for p in PRIMITIVES]
    assert third.store.stats.hits == len(PRIMITIVES)


def test_a_failed_primitive_is_stored_with_its_message(arm, tmp_path, monkeypatch):
    from viapoint.errors import PlanningError

    env = _env(arm, tmp_path)

    def fail(*args, **kw):
        raise PlanningError("synthetic failure \u2013 not converged", status="Maximum_Iterations_Exceeded")

    monkeypatch.setattr(env.planner, "plan", fail)
    failed = env.primitive(PRIMITIVES[1])
    assert failed.failed.startswith("synthetic failure")
    again = _env(arm, tmp_path).primitive(PRIMITIVES[1])
    _same(again, failed)


def test_another_context_does_not_share_entries(arm, tmp_path):
    from viapoint.physics.planner import BASELINE

    _env(arm, tmp_path).primitive(PRIMITIVES[0])
    other = _env(arm, tmp_path, settings=BASELINE)
    other.primitive(PRIMITIVES[0])
    assert other.store.stats.hits == 0 and other.store.stats.misses == 1


def test_workers_compute_the_same_primitives(arm, tmp_path):
    serial = _env(arm, tmp_path / "a")
    parallel = _env(arm, tmp_path / "b", workers=2)
    parallel.prefetch(PRIMITIVES)
    try:
        for p in PRIMITIVES:
            _same(parallel.primitive(p), serial.primitive(p))
    finally:
        parallel.close()


@pytest.mark.parametrize("workers", [2, 3])
def test_trials_do_not_depend_on_workers_or_the_store(tmp_path, monkeypatch, workers):
    config = RunConfig(seed=4, trials=12)
    learn(config, tmp_path / "serial", progress=False, workers=1)
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(tmp_path / "cache"))
    for name in ("cold", "warm"):  # the store empty, then full
        run = learn(config, tmp_path / name, progress=False, workers=workers)
        stats = run.env.store.stats
        if name == "cold":
            assert stats.hits == 0 and stats.writes > 0
        else:
            assert stats.hits > 100 and stats.misses == 0 and stats.writes == 0
        assert (tmp_path / name / "trials.jsonl").read_bytes() == (tmp_path / "serial" / "trials.jsonl").read_bytes()


def test_the_store_digest_covers_every_module_the_planner_and_simulator_import():
    from viapoint.learning import store

    found = set(store.sources())
    # Newton's KKT assembly and the closed-form criteria decide primitives as much as the planner does.
    assert {
        "physics/planner.py",
        "physics/kkt.py",
        "physics/jerk.py",
        "physics/dynamics.py",
        "physics/arm.py",
        "physics/plans.py",
        "physics/simulate.py",
        "interp.py",
        "learning/trial.py",
    } <= found
    package = Path(viapoint.__file__).parent
    assert all((package / name).is_file() for name in found)


def _context(root: Path, name: str, entries: int, age_s: float) -> Path:
    import hashlib
    import os
    import time

    folder = root / hashlib.sha256(name.encode()).hexdigest()[:24]  # named as the store names contexts
    folder.mkdir(parents=True)
    for i in range(entries):
        (folder / f"{hashlib.sha256(bytes([i])).hexdigest()[:32]}.npz").write_bytes(b"x" * 1000)
    stamp = time.time() - age_s
    os.utime(folder, (stamp, stamp))
    return folder


def test_the_least_recently_used_contexts_are_evicted_beyond_the_cap(tmp_path):
    from viapoint.learning import store

    old, mid, new = (_context(tmp_path, n, 3, age) for n, age in (("old", 300), ("mid", 200), ("new", 100)))
    assert [u[0] for u in store.usage(tmp_path)] == [old, mid, new]
    assert store.evict(tmp_path, 6500, keep=old) == [mid]  # 9 kB over a 6.5 kB cap; the kept one stays
    assert old.is_dir() and not mid.exists() and new.is_dir()
    assert store.evict(tmp_path, 6500) == []  # it fits now


def test_opening_a_store_measures_it_at_most_once_an_hour(arm, tmp_path, monkeypatch):
    from viapoint.learning import store

    root = tmp_path / "store"
    stale = _context(root, "stale", 2, 1e6)
    monkeypatch.setattr(store, "STORE_CAP_BYTES", 1000)
    env = _env(arm, tmp_path)  # the first open measures it: the stale context goes
    assert not stale.exists() and (root / store.STAMP).is_file()
    env.primitive(PRIMITIVES[0])
    stale = _context(root, "stale", 2, 1e6)
    _env(arm, tmp_path)  # within the hour: not measured again
    assert stale.is_dir()
    assert env.store.folder.is_dir()  # the open run's own context is never evicted


def test_cache_info_and_clear_cover_the_primitive_store(arm, tmp_path, monkeypatch, capsys):
    from viapoint.cli import main

    monkeypatch.setenv("VIAPOINT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("VIAPOINT_PRIMITIVE_CACHE", str(tmp_path / "store"))
    env = _env(arm, tmp_path)
    for p in PRIMITIVES:
        env.primitive(p)
    assert main(["cache", "--info"]) == 0
    assert f"primitives  {tmp_path / 'store'}: 1 contexts, {len(PRIMITIVES)} primitives" in capsys.readouterr().out
    assert main(["cache", "--clear"]) == 0
    assert f"removed 1 contexts, {len(PRIMITIVES)} primitives" in capsys.readouterr().out
    assert not env.store.folder.exists()
