"""The Dask cluster executor of the runner (issue #23): a chapter's reduced configuration run on a
``distributed.LocalCluster`` of two worker processes stores the same bits as the local pool; a worker
killed mid-run loses nothing and no trial is stored twice; the command line's ``--scheduler`` and
``LSMARM_SCHEDULER``."""

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from lsmarm import runner  # noqa: E402
from lsmarm.reliability import probe_trial  # noqa: E402
from lsmarm.results import ResultStore  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as c:
        yield c


def _stored(folder: Path) -> dict:
    """{condition/trial/field: (dtype, shape, bytes)} of every stored trial, and the manifest's batches."""
    out = {}
    m = json.loads((folder / "manifest.json").read_text())
    for cond, batches in m["batches"].items():
        for name in batches:
            with np.load(folder / cond / name) as z:
                for k in z.files:
                    t, _, f = k.partition("__")
                    a = z[k]
                    out[f"{cond}/{t}/{f}"] = (str(a.dtype), a.shape, a.tobytes())
    return out


def _trials_per_batch(folder: Path) -> dict:
    m = json.loads((folder / "manifest.json").read_text())
    return {cond: sorted(tuple(e["trials"]) for e in batches.values()) for cond, batches in m["batches"].items()}


def test_chapter5_reduced_on_a_local_cluster_is_bit_identical(tmp_path, cluster):
    from chapters.ch5 import experiment
    from chapters.ch5.config import Ch5Config

    cfg = Ch5Config(shapes=("square",), train_trials=2, test_trials=3, steps=60, n_liquids=2, large_trials=0)
    local = experiment.run(cfg, out=tmp_path / "local", workers=2, progress=False)
    with runner.using_scheduler(cluster.scheduler_address):
        dask = experiment.run(cfg, out=tmp_path / "dask", workers=2, progress=False)
    a, b = _stored(local.store.folder), _stored(dask.store.folder)
    assert len(a) >= 20 and a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []
    assert _trials_per_batch(local.store.folder) == _trials_per_batch(dask.store.folder)
    notes = json.loads((dask.store.folder / "manifest.json").read_text())
    assert cluster.scheduler_address in json.dumps(notes)  # the manifest says where the trials ran
    # resuming on the cluster runs nothing new
    with runner.using_scheduler(cluster.scheduler_address):
        again = experiment.run(cfg, out=tmp_path / "dask", workers=2, progress=False)
    assert _stored(again.store.folder) == b


def kill_once_trial(context, condition, trial, seed):
    """probe_trial, but the first run of trial ``kill`` of condition ``b`` kills its own worker process
    (SIGKILL: no cleanup, as when a machine goes away)."""
    if condition.get("name") == "b" and trial == context["kill"]:
        try:
            fd = os.open(context["flag"], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)
    return probe_trial(context, condition, trial, seed)


def test_a_worker_killed_mid_run_loses_nothing_and_stores_no_trial_twice(tmp_path, cluster):
    flag, marker = tmp_path / "killed", tmp_path / "ran.txt"
    ctx = {"sleep": 0.05, "marker": str(marker), "kill": 5, "flag": str(flag)}
    conds = {"a": {"name": "a"}, "b": {"name": "b"}}
    ref = ResultStore(tmp_path / "ref", "probe", {"n": 8})
    runner.run_trials(probe_trial, ref, {"sleep": 0.0}, conds, 8, workers=1, batch_size=2, progress=False)
    store = ResultStore(tmp_path / "dask", "probe", {"n": 8})
    with distributed.Client(cluster, set_as_default=False) as client:
        before = set(client.scheduler_info()["workers"])
    got = runner.run_trials(kill_once_trial, store, ctx, conds, 8, batch_size=2, progress=False,
                            scheduler=cluster.scheduler_address)
    assert flag.exists()  # a worker really was killed in the middle of trial b/5's batch
    killed = int(flag.read_text())
    ran = [line.split() for line in marker.read_text().splitlines()]
    assert [int(p) for p, c, t in ran if (c, t) == ("b", "4")][0] == killed  # its batch had started there
    assert sorted(int(p) for p, c, t in ran if (c, t) == ("b", "4"))[0] != sorted(
        int(p) for p, c, t in ran if (c, t) == ("b", "4"))[-1]  # and ran again on another worker process
    # every trial stored exactly once, in the local pool's batches, with the local pool's bits
    tpb = _trials_per_batch(store.folder)
    assert tpb == _trials_per_batch(ref.folder) == {c: [(0, 1), (2, 3), (4, 5), (6, 7)] for c in conds}
    assert _stored(store.folder) == _stored(ref.folder)
    assert sorted(got["b"]) == list(range(8))
    with distributed.Client(cluster, set_as_default=False) as client:
        assert set(client.scheduler_info()["workers"]) != before  # the killed worker left the cluster


def test_the_command_line_takes_a_scheduler_and_refuses_a_bad_one(tmp_path, capsys, monkeypatch):
    from chapters.ch5 import CHAPTER

    assert "--scheduler ADDRESS" in CHAPTER.parser().format_help()
    assert CHAPTER.main(["--demo", "--scheduler", "not an address", "--out", str(tmp_path)]) == 2
    assert "scheduler='not an address' is not a Dask scheduler address" in capsys.readouterr().err
    monkeypatch.setenv("LSMARM_SCHEDULER", "nowhere")
    assert CHAPTER.main(["--demo", "--out", str(tmp_path)]) == 2
    assert "scheduler='nowhere'" in capsys.readouterr().err
    monkeypatch.setenv("LSMARM_SCHEDULER_TIMEOUT", "1")
    with pytest.raises(ValueError, match="no Dask scheduler answers there"):
        runner.run_trials(probe_trial, ResultStore(tmp_path / "x", "probe", {}), {}, {"a": {"name": "a"}}, 2,
                          progress=False, scheduler="tcp://127.0.0.1:9")
    with pytest.raises(ValueError, match="scheduler=3"):
        runner.check_scheduler(3)


def test_a_scheduler_without_workers_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("LSMARM_SCHEDULER_TIMEOUT", "1")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0", silence_logs=40) as empty:
        with pytest.raises(ValueError, match="has no workers"):
            runner.run_trials(probe_trial, ResultStore(tmp_path / "x", "probe", {}), {}, {"a": {"name": "a"}}, 2,
                              progress=False, scheduler=empty.scheduler_address)


def test_a_worker_running_other_code_is_refused():
    from lsmarm.results import code_fingerprint

    fp = code_fingerprint(refresh=True)  # the files as they are now (the tree may change under a long session)
    assert runner._code_mismatch(fp) == []
    other = json.loads(json.dumps(fp))
    other["id"] = "different"
    name = sorted(other["sources"])[0]
    other["sources"][name] = "0" * 16
    diffs = runner._code_mismatch(other)
    assert len(diffs) == 1 and diffs[0].startswith(name)
    with pytest.raises(RuntimeError, match="runs other code than the process that owns the result store"):
        runner._dask_batch(probe_trial, {}, {"name": "a"}, [(0, 1)], other)
