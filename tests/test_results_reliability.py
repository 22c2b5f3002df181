"""The result store and the runner under concurrency, crashes, code changes and damaged files (issue
#15 items 1-3 and 10): the folder lock, unique temporary names and atomic replaces, the code fingerprint,
batch digests and --repair, manifest messages, and pool workers that die with their run. The long
probes (20 SIGKILLs at random moments, 50 rounds of concurrent writers, a real code change in a copy of
the packages) are slow-marked; ``make reliability`` runs them and writes figures/reliability/."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from lsmarm import reliability, results
from lsmarm.results import (CodeChangedError, ManifestError, ResultStore, StoreError, StoreIntegrityError,
                            StoreLockedError)
from lsmarm.runner import run_trials, trial_seed
from tests.helpers.trials import noisy_trial, pid_trial, slow_trial

ROOT = Path(__file__).resolve().parents[1]
CONDS = {"a": {"mu": 0.0}, "b": {"mu": 5.0}}


def _script(body: str) -> list[str]:
    return [sys.executable, "-c", f"import sys\nsys.path.insert(0, {str(ROOT)!r})\n" + textwrap.dedent(body)]


def _run(root, n=6, **kw):
    store = ResultStore(root, "exp", {"k": 1})
    try:
        return run_trials(noisy_trial, store, {"sd": 1.0}, CONDS, n, workers=1, progress=False,
                          batch_size=kw.pop("batch_size", 1), **kw)
    finally:
        store.close()


def _same(r1, r2):
    assert r1.keys() == r2.keys()
    for c in r1:
        assert r1[c].keys() == r2[c].keys()
        for t in r1[c]:
            for k in r1[c][t]:
                assert r1[c][t][k].dtype == r2[c][t][k].dtype and np.array_equal(r1[c][t][k], r2[c][t][k])


def _pretend_code_changed(monkeypatch, fp_id="f" * 16, sources=None, **model):
    """From now on this process's code fingerprint says its code changed."""
    fp = results.code_fingerprint()
    if sources is None:
        fp["sources"]["lsmarm/params.py"] = "0" * 16
    else:
        fp["sources"].update(sources)
    for k, v in model.items():
        fp["model_defaults"]["LIFParams"][k] = v
    fp["id"] = fp_id
    monkeypatch.setattr(results, "code_fingerprint", lambda refresh=False: json.loads(json.dumps(fp)))


# --------------------------------------------------------------------------------------------------
# one writer at a time


def test_two_writers_at_once_keep_every_manifest_readable_and_every_batch(tmp_path):
    """Two processes open one store and save batches in a loop at the same moment, round after round
    (the issue's recipe for a permanently unreadable manifest): the second waits for the lock."""
    probe = reliability.concurrent_writers(rounds=8, batches=6, work=tmp_path)
    assert probe.passed, probe.detail
    assert probe.numbers["good"] == 8


def test_a_second_writer_is_refused_naming_the_holder_or_waits(tmp_path):
    results.code_fingerprint(refresh=True)  # this long-lived process adds to what a fresh one wrote
    go = tmp_path / "go"
    child = subprocess.Popen(_script(f"""
        import time, os
        import numpy as np
        from lsmarm.results import ResultStore
        s = ResultStore({str(tmp_path)!r}, "exp", {{"k": 1}})
        s.save_batch("c", {{0: {{"v": np.float64(1)}}}})
        open({str(go)!r} + ".held", "w").close()
        while not os.path.exists({str(go)!r}):
            time.sleep(0.02)
        time.sleep(0.5)
    """), cwd=ROOT)
    try:
        deadline = time.time() + 60
        while not Path(str(go) + ".held").exists() and time.time() < deadline:
            time.sleep(0.02)
        store = ResultStore(tmp_path, "exp", {"k": 1})
        assert store.done("c") == {0}  # reading needs no lock
        with pytest.raises(StoreLockedError) as e:
            store.save_batch("c", {1: {"v": np.float64(2)}})
        msg = str(e.value)
        assert f"pid {child.pid} on host " in msg and "started " in msg and "command: -c" in msg
        assert "another --out folder" in msg and e.value.holder["pid"] == child.pid
        with pytest.raises(StoreLockedError):
            run_trials(slow_trial, store, {}, {"c": {}}, 2, workers=1, progress=False)
        go.touch()
        waiting = ResultStore(tmp_path, "exp", {"k": 1}, wait=30)
        waiting.save_batch("c", {1: {"v": np.float64(2)}})  # waits until the child lets the lock go
        # (it does so as its store is collected at exit: the process may still be finishing then)
        assert child.wait(timeout=60) == 0
        assert waiting.done("c") == {0, 1}
        waiting.close()
    finally:
        child.kill()
        child.wait()


def test_stores_of_one_folder_in_one_process_share_the_lock(tmp_path):
    a = ResultStore(tmp_path, "exp", {"k": 1})
    b = ResultStore(tmp_path, "exp", {"k": 1})
    a.save_batch("c", {0: {"v": np.float64(0)}})
    b.save_batch("c", {1: {"v": np.float64(1)}})
    a.save_batch("c", {2: {"v": np.float64(2)}})
    assert a.done("c") == b.done("c") == {0, 1, 2}
    entries = json.loads(a.manifest_path.read_text())["batches"]["c"]
    assert sorted(entries) == ["batch_000000_000000.npz", "batch_000001_000001.npz", "batch_000002_000002.npz"]
    a.close()
    b.close()
    assert results.read_lock_holder(a.folder) == {}  # released


def test_temporary_names_are_unique(tmp_path):
    p = tmp_path / "manifest.json"
    names = {results._tmp_name(p) for _ in range(200)}
    assert len(names) == 200 and all(n.name.startswith("manifest.json.") and n.suffix == ".tmp" for n in names)


def test_a_run_killed_at_every_write_step_resumes_to_the_same_results(tmp_path):
    """A child dies (SIGKILL) just before or just after its k-th rename of a file into place (the manifest
    or a batch), k = 1, 2, ...; each time the next run resumes; the end result is the uninterrupted one."""
    want = _run(tmp_path / "ref", 3)
    root = tmp_path / "run"
    kills = 0
    for k, when in [(1, "before"), (2, "after"), (2, "before"), (3, "after"), (3, "before"), (1, "after"),
                    (4, "before"), (2, "after")]:
        p = subprocess.run(_script(f"""
            import os, signal
            real = os.replace
            n = [0]
            def replace(a, b):
                n[0] += 1
                if n[0] == {k} and {when!r} == "before":
                    os.kill(os.getpid(), signal.SIGKILL)
                real(a, b)
                if n[0] == {k} and {when!r} == "after":
                    os.kill(os.getpid(), signal.SIGKILL)
            os.replace = replace
            from lsmarm.results import ResultStore
            from lsmarm.runner import run_trials
            from tests.helpers.trials import noisy_trial
            run_trials(noisy_trial, ResultStore({str(root)!r}, "exp", {{"k": 1}}), {{"sd": 1.0}},
                       {{"a": {{"mu": 0.0}}, "b": {{"mu": 5.0}}}}, 3, workers=1, progress=False)
        """), cwd=ROOT, capture_output=True, text=True)
        assert p.returncode in (0, -signal.SIGKILL), p.stderr
        kills += p.returncode == -signal.SIGKILL
        assert ResultStore(root, "exp", {"k": 1}).verify() == []  # whole batches only, each vouched for
    assert kills >= 6
    got = _run(root, 3)
    _same(got, want)
    assert not list(root.rglob("*.tmp"))
    m = json.loads((root / "exp" / "manifest.json").read_text())
    assert not any(e.get("pending") for c in m["batches"].values() for e in c.values())


# --------------------------------------------------------------------------------------------------
# the code that wrote a folder


def test_the_manifest_records_the_code_and_every_batch_digest(tmp_path):
    _run(tmp_path, 5, batch_size=2)
    m = json.loads((tmp_path / "exp" / "manifest.json").read_text())
    fp = results.code_fingerprint()
    assert m["version"] == results.MANIFEST_VERSION and m["code"] == fp["id"] and fp["id"] in m["codes"]
    assert "lsmarm/params.py" in fp["sources"] and "lsmarm/results.py" in fp["sources"]
    assert fp["model_defaults"]["LIFParams"]["v_thresh"] == 15.0
    assert fp["kernel"]["file"].startswith("_kernel") and fp["numerics"] == results.NUMERICS_VERSION
    assert set(fp["dependencies"]) == set(results.DEPENDENCIES) and "native" in fp["backends"]
    import hashlib

    for c in CONDS:
        for name, e in m["batches"][c].items():
            data = (tmp_path / "exp" / c / name).read_bytes()
            assert e["sha256"] == hashlib.sha256(data).hexdigest() and e["code"] == fp["id"]
            assert e["trials"] == list(range(int(name.split("_")[1]), int(name.split("_")[2][:6]) + 1))
        assert sorted(t for e in m["batches"][c].values() for t in e["trials"]) == list(range(5))


def test_resuming_after_a_code_change_is_refused_saying_what_changed(tmp_path, monkeypatch):
    monkeypatch.delenv(results.RESUME_ENV, raising=False)
    before = _run(tmp_path, 3)
    _pretend_code_changed(monkeypatch, v_thresh=16.0)
    _same(_run(tmp_path, 3), before)  # a finished store reads with any code: nothing is added
    with pytest.raises(CodeChangedError) as e:
        _run(tmp_path, 5)
    msg = str(e.value)
    assert "LIFParams.v_thresh 15.0 -> 16.0" in msg and "source files changed: lsmarm/params.py" in msg
    assert "another --out folder" in msg and f"{results.RESUME_ENV}=1" in msg and "allow_code_change=True" in msg
    store = ResultStore(tmp_path, "exp", {"k": 1})
    with pytest.raises(CodeChangedError):
        store.save_batch("a", {9: {"x": np.zeros(2)}})
    store.close()
    assert ResultStore(tmp_path, "exp", {"k": 1}).done("a") == {0, 1, 2}  # nothing was run

    monkeypatch.setenv(results.RESUME_ENV, "1")
    r = _run(tmp_path, 5)
    assert sorted(r["a"]) == list(range(5))
    m = json.loads((tmp_path / "exp" / "manifest.json").read_text())
    assert m["mixed_code"] is True and set(m["codes"]) == {m["code"], "f" * 16}
    assert {e["code"] for e in m["batches"]["a"].values()} == {m["code"], "f" * 16}
    assert m["batches"]["a"]["batch_000004_000004.npz"]["code"] == "f" * 16
    assert "LIFParams.v_thresh 15.0 -> 16.0" in " ".join(m["code_changes"][0]["differences"])
    monkeypatch.delenv(results.RESUME_ENV)
    _run(tmp_path, 6)  # that code is now one of the folder's: no second refusal


def test_an_added_or_removed_package_file_alone_is_no_code_change(tmp_path, monkeypatch):
    """A file nothing imports (a test's temporary probe module, a chapter this run did not import) cannot
    change numbers."""
    _run(tmp_path, 2)
    _pretend_code_changed(monkeypatch, "e" * 16, {"lsmarm/_layering_probe.py": "1" * 16})
    _run(tmp_path, 3)
    m = json.loads((tmp_path / "exp" / "manifest.json").read_text())
    assert "mixed_code" not in m and m["codes"]["e" * 16]["equivalent_to"] == m["code"]
    assert m["codes"]["e" * 16]["differences"] == ["source files added: lsmarm/_layering_probe.py"]


def test_a_store_written_before_digests_reads_and_resumes_only_when_asked(tmp_path, monkeypatch):
    """A version-1 folder (no fingerprint, no digests): read as before; adding trials needs the explicit
    allowance, which lists its batches with their digests."""
    monkeypatch.delenv(results.RESUME_ENV, raising=False)
    folder = tmp_path / "exp"
    (folder / "c").mkdir(parents=True)
    with open(folder / "c" / "batch_000000_000001.npz", "wb") as f:
        np.savez(f, t0__v=np.float64(1), t1__v=np.float64(2))
    (folder / "manifest.json").write_text(json.dumps({
        "version": 1, "numerics": results.NUMERICS_VERSION, "experiment": "exp", "config": {"k": 1},
        "git_revision": "abc", "packages": {}, "command": "old", "created": "2020-01-01T00:00:00",
        "seeds": {"c": {"0": trial_seed("exp", "c", 0), "1": trial_seed("exp", "c", 1)}}}))
    store = ResultStore(tmp_path, "exp", {"k": 1})
    assert store.done("c") == {0, 1} and store.load("c")[1]["v"] == 2.0
    with pytest.raises(CodeChangedError, match="records no code fingerprint"):
        run_trials(slow_trial, store, {}, {"c": {}}, 3, workers=1, progress=False)
    store.close()
    store = ResultStore(tmp_path, "exp", {"k": 1}, allow_code_change=True)
    run_trials(slow_trial, store, {}, {"c": {}}, 3, workers=1, progress=False)
    m = json.loads((folder / "manifest.json").read_text())
    assert m["version"] == 2 and m["mixed_code"] and m["batches"]["c"]["batch_000000_000001.npz"]["code"] is None
    assert store.done("c") == {0, 1, 2}
    store.close()


def test_a_changed_seed_derivation_is_refused(tmp_path):
    _run(tmp_path, 2)
    store = ResultStore(tmp_path, "exp", {"k": 1})
    with pytest.raises(StoreError, match=r"trial\(s\) 0, 1 of 'a' were stored with other seeds"):
        run_trials(noisy_trial, store, {"sd": 1.0}, CONDS, 2, workers=1, progress=False, root_seed=1)
    store.close()


# --------------------------------------------------------------------------------------------------
# damaged folders


def _rewrite_zeroed(path):
    with np.load(path) as z:
        arrays = {k: np.zeros_like(z[k]) for k in z.files}
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def test_corrupt_missing_and_foreign_batches_are_named_and_repair_reruns_exactly_them(tmp_path):
    want = _run(tmp_path / "ref", 6)
    _run(tmp_path / "other", 6)
    root = tmp_path / "r"
    _run(root, 6)
    store = ResultStore(root, "exp", {"k": 1})
    marker = tmp_path / "ran.txt"
    ctx = {"marker": str(marker)}
    d = root / "exp" / "a"
    _rewrite_zeroed(d / "batch_000001_000001.npz")  # the zeroed pen tips
    data = (d / "batch_000002_000002.npz").read_bytes()
    (d / "batch_000002_000002.npz").write_bytes(data[:100])  # truncated
    (d / "batch_000003_000003.npz").unlink()  # missing
    (root / "exp" / "b" / "batch_000004_000004.npz").unlink()
    (root / "exp" / "b" / "batch_000009_000009.npz").write_bytes(
        (tmp_path / "other" / "exp" / "b" / "batch_000005_000005.npz").read_bytes())  # foreign
    with pytest.raises(StoreIntegrityError) as e:
        store.load("a")
    msg = str(e.value)
    assert "a/batch_000001_000001.npz (trial 1): corrupt: its contents differ from what was written" in msg
    assert "a/batch_000002_000002.npz (trial 2): corrupt" in msg
    assert "a/batch_000003_000003.npz (trial 3): missing: listed in the manifest but not on disk" in msg
    assert "--repair" in msg and str(root / "exp") in msg
    problems = store.verify()
    assert sorted((p.condition, p.file, p.problem) for p in problems) == [
        ("a", "batch_000001_000001.npz", "corrupt"), ("a", "batch_000002_000002.npz", "corrupt"),
        ("a", "batch_000003_000003.npz", "missing"), ("b", "batch_000004_000004.npz", "missing"),
        ("b", "batch_000009_000009.npz", "foreign")]
    assert [p.trials for p in problems if p.problem == "foreign"] == [(5,)]
    with pytest.raises(StoreIntegrityError):
        run_trials(pid_trial, store, ctx, CONDS, 6, workers=1, progress=False)
    assert not marker.exists()  # nothing ran
    store.close()

    class Counting:  # noisy_trial, counting which trials run
        ran = []

    def counted(context, condition, trial, seed):
        Counting.ran.append((condition["mu"], trial))
        return noisy_trial(context, condition, trial, seed)

    store = ResultStore(root, "exp", {"k": 1})
    got = run_trials(counted, store, {"sd": 1.0}, CONDS, 6, workers=1, progress=False, repair=True)
    assert sorted(Counting.ran) == [(0.0, 1), (0.0, 2), (0.0, 3), (5.0, 4)]  # the foreign copy of b/5 is not b/5
    _same(got, want)
    assert store.verify() == []
    aside = sorted(p.name for p in root.rglob("*-*") if ".npz." in p.name)
    assert [n.split(".npz.")[1].split("-")[0] for n in aside] == ["corrupt", "corrupt", "foreign"]
    m = json.loads(store.manifest_path.read_text())
    assert len(m["repairs"][0]["batches"]) == 5 and "repaired" in m["runs"][-1]
    store.close()


def test_a_deleted_manifest_is_not_adopted(tmp_path):
    want = _run(tmp_path / "ref", 3)
    root = tmp_path / "r"
    _run(root, 3)
    (root / "exp" / "manifest.json").unlink()
    store = ResultStore(root, "exp", {"k": 1})
    for call in (lambda: store.done("a"), lambda: store.load("a"),
                 lambda: store.save_batch("a", {7: {"x": np.zeros(1)}}),
                 lambda: run_trials(noisy_trial, store, {"sd": 1.0}, CONDS, 3, workers=1, progress=False)):
        with pytest.raises(ManifestError) as e:
            call()
        assert "has no manifest.json beside 6 stored batch file(s) (a/batch_000000_000000.npz" in str(e.value)
        assert "--repair" in str(e.value)
    got = run_trials(noisy_trial, store, {"sd": 1.0}, CONDS, 3, workers=1, progress=False, repair=True)
    _same(got, want)
    m = json.loads(store.manifest_path.read_text())
    assert len(m["repairs"][0]["batches"]) == 6 and m["repairs"][0]["manifest"] == "missing"
    store.close()


@pytest.mark.parametrize("text, phrase", [
    ("[1, 2]", "holds a JSON list, not a result manifest"),
    ("{}", "lacks 'version', 'numerics', 'experiment', 'config'"),
    ('"x"', "holds a JSON string"),
    ('{"version": 2, "numer', "is not valid JSON"),
    ('{"version": 2, "numerics": 4, "experiment": "other", "config": {}}', "belongs to experiment 'other'"),
    ('{"version": 2, "numerics": 4, "experiment": "exp", "config": [1]}', "not the JSON objects a manifest holds"),
    ('{"version": 2, "numerics": 4, "experiment": "exp", "config": {"k": 1}, "batches": {"a": {"f.npz": 3}}}',
     "batch entries that are not"),
])
def test_a_bad_manifest_gives_a_message_not_an_attribute_error(tmp_path, text, phrase):
    _run(tmp_path, 1)
    (tmp_path / "exp" / "manifest.json").write_text(text)
    store = ResultStore(tmp_path, "exp", {"k": 1})  # what is wrong is said on first use (--repair can fix it)
    with pytest.raises(ManifestError, match="has a manifest.json that ") as e:
        store.done("a")
    assert phrase in str(e.value) and "numerics version" not in str(e.value)
    with pytest.raises(ManifestError):
        run_trials(noisy_trial, store, {"sd": 1.0}, CONDS, 1, workers=1, progress=False)
    run_trials(noisy_trial, store, {"sd": 1.0}, CONDS, 1, workers=1, progress=False, repair=True)
    assert store.done("a") == {0}
    assert list((tmp_path / "exp").glob("manifest.json.unreadable-*"))
    store.close()


def test_a_newer_manifest_version_is_refused(tmp_path):
    _run(tmp_path, 1)
    p = tmp_path / "exp" / "manifest.json"
    m = json.loads(p.read_text())
    m["version"] = results.MANIFEST_VERSION + 1
    p.write_text(json.dumps(m))
    with pytest.raises(StoreError, match="written by a newer lsmarm"):
        ResultStore(tmp_path, "exp", {"k": 1})


# --------------------------------------------------------------------------------------------------
# the process pool


def test_pool_workers_die_with_their_run(tmp_path):
    marker = tmp_path / "pids.txt"
    proc = subprocess.Popen(_script(f"""
        from lsmarm.results import ResultStore
        from lsmarm.runner import run_trials
        from tests.helpers.trials import pid_trial
        run_trials(pid_trial, ResultStore({str(tmp_path)!r}, "exp", {{}}), {{"marker": {str(marker)!r}, "sleep": 5}},
                   {{"c": {{}}}}, 20, workers=2, progress=False)
    """), cwd=ROOT)
    deadline = time.time() + 60
    while (not marker.exists() or len(marker.read_text().split()) < 4) and time.time() < deadline:
        time.sleep(0.05)
    workers = {int(line.split()[0]) for line in marker.read_text().splitlines()}
    assert len(workers) == 2 and proc.pid not in workers
    proc.kill()
    proc.wait()
    assert reliability._wait_gone(workers, 5.0) == set()
    # and the folder is free at once: no orphan keeps its lock
    store = ResultStore(tmp_path, "exp", {})
    store.acquire()
    store.close()


# --------------------------------------------------------------------------------------------------
# through a chapter's command line


def test_chapter_command_line_names_a_corrupt_batch_and_repairs_it(tmp_path, capsys):
    from lsmarm.reliability import CHAPTER, ProbeConfig

    args = ["--out", str(tmp_path / "r"), "--trials", "2", "--steps", "20", "--workers", "1", "--quiet"]
    assert CHAPTER.main(args) == 0
    want = reliability.store_digests(tmp_path / "r")
    folder = tmp_path / "r" / ProbeConfig(trials=2, steps=20).folder_name("reliability")
    bad = next(folder.glob("*/batch_000001_000001.npz"))
    _rewrite_zeroed(bad)
    capsys.readouterr()
    assert CHAPTER.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and f"{bad.parent.name}/{bad.name} (trial 1): corrupt" in err
    assert CHAPTER.main(args + ["--repair"]) == 0
    assert reliability.store_digests(tmp_path / "r") == want
    assert "--repair" in " ".join(CHAPTER.parser().format_help().split())

    # a second run on the folder while the first holds it is refused, naming the first
    go = tmp_path / "go"
    child = subprocess.Popen(_script(f"""
        import fcntl, os, time
        fd = os.open({str(folder / '.lock')!r}, os.O_RDWR)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free: the runs above released it
        os.ftruncate(fd, 0)
        os.write(fd, b'{{"pid": %d, "host": "h", "command": "holder", "started": "now"}}' % os.getpid())
        open({str(go)!r}, "w").close()
        time.sleep(30)
    """), cwd=ROOT)
    try:
        deadline = time.time() + 30
        while not go.exists() and time.time() < deadline:
            time.sleep(0.02)
        assert CHAPTER.main(args) == 2
        err = capsys.readouterr().err
        assert f"is in use by another run: pid {child.pid} on host h, started now, command: holder" in err
    finally:
        child.kill()
        child.wait()


# --------------------------------------------------------------------------------------------------
# the long probes (make reliability runs them too)


@pytest.mark.slow
def test_kill_and_resume_at_20_random_moments_gives_the_uninterrupted_results(tmp_path):
    probe = reliability.kill_resume_runner(kills=20, work=tmp_path)
    assert probe.passed, probe.detail
    assert probe.numbers["killed"] == 20


@pytest.mark.slow
def test_a_chapter_killed_at_20_random_moments_gives_the_uninterrupted_results(tmp_path):
    probe = reliability.kill_resume_chapter(kills=20, work=tmp_path)
    assert probe.passed, probe.detail
    assert probe.numbers["killed"] == 20


@pytest.mark.slow
def test_two_writers_at_once_many_times(tmp_path):
    probe = reliability.concurrent_writers(rounds=50, work=tmp_path)
    assert probe.passed, probe.detail


@pytest.mark.slow
def test_identical_runs_started_together_many_times(tmp_path):
    probe = reliability.concurrent_runs(rounds=10, work=tmp_path)
    assert probe.passed, probe.detail


@pytest.mark.slow
def test_a_real_code_change_in_a_copy_of_the_packages_is_refused(tmp_path):
    probe = reliability.code_change(work=tmp_path)
    assert probe.passed, probe.detail


@pytest.mark.slow
@pytest.mark.parametrize("name", ["corrupt_batch", "deleted_manifest", "bad_manifests", "workers_die_with_parent"])
def test_the_damage_probes_of_make_reliability(tmp_path, name):
    probe = getattr(reliability, name)(work=tmp_path)
    assert probe.passed, probe.detail


def test_batch_reader_is_numpys():
    """The store's own reader of a batch's arrays gives np.load's arrays (dtypes, shapes, values, writable), and
    falls back to numpy for what it does not read itself (a Fortran-ordered array, a compressed member)."""
    import io

    from lsmarm.results import _batch_arrays

    rng = np.random.default_rng(0)
    arrs = {"t0__a": np.arange(5.0), "t0__b": rng.random((3, 4)) > 0.5, "t1__c": np.array(3, np.int64),
            "t2__d": np.zeros((0, 2)), "t3__e": np.array([[1, 2], [3, 4]], np.int32).T, "t4__s": np.array(["ab", "c"]),
            "t5__f": rng.random((7, 3, 2)).astype(">f4"), "t6__u": np.arange(300, dtype=np.uint16)}
    for save in (np.savez, np.savez_compressed):
        buf = io.BytesIO()
        save(buf, **arrs)
        got = _batch_arrays(buf.getvalue())
        with np.load(io.BytesIO(buf.getvalue())) as z:
            ref = {k: z[k] for k in z.files}
        assert sorted(got) == sorted(ref)
        for k in ref:
            assert got[k].dtype == ref[k].dtype and got[k].shape == ref[k].shape and np.array_equal(got[k], ref[k]), k
            assert got[k].flags.writeable
