import json
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from lsmarm.results import ResultStore
from lsmarm.runner import check_workers, run_trials, trial_seed
from tests.helpers.trials import blas_threads_trial, noisy_trial, slow_trial

CONDS = {"a": {"mu": 0.0}, "b": {"mu": 5.0}}


def test_trial_seeds_are_stable_and_distinct():
    s = {trial_seed("exp", c, t) for c in "ab" for t in range(100)}
    assert len(s) == 200
    assert trial_seed("exp", "a", 3) == trial_seed("exp", "a", 3)
    assert trial_seed("exp", "a", 3, root=1) != trial_seed("exp", "a", 3)
    with pytest.raises(ValueError, match="trial=-1"):
        trial_seed("exp", "a", -1)


def test_pool_workers_run_blas_on_one_thread(tmp_path):
    # a trial runs on one core of the pool: BLAS's own threads would spin on the cores the others need
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=2, user_api="blas"):  # the parent allows two (whatever its environment)
        res = run_trials(blas_threads_trial, ResultStore(tmp_path / "b", "exp", {"k": 1}), {}, {"c": {}}, 4,
                         workers=2, batch_size=1, progress=False)
    assert [int(res["c"][t]["threads"]) for t in range(4)] == [1, 1, 1, 1]


def test_chapter_commands_default_to_one_blas_thread():
    code = ("import chapters.ch5; from threadpoolctl import threadpool_info; "
            "print(max(i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}  # (a command with none set)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "1"


def test_one_worker_and_two_workers_store_identical_results(tmp_path):
    r1 = run_trials(noisy_trial, ResultStore(tmp_path / "w1", "exp", {"k": 1}), {"sd": 1.0}, CONDS, 9,
                    workers=1, batch_size=2, progress=False)
    r2 = run_trials(noisy_trial, ResultStore(tmp_path / "w2", "exp", {"k": 1}), {"sd": 1.0}, CONDS, 9,
                    workers=2, batch_size=3, progress=False)
    for c in CONDS:
        assert sorted(r1[c]) == list(range(9)) == sorted(r2[c])
        for t in range(9):
            assert np.array_equal(r1[c][t]["x"], r2[c][t]["x"])
    m = json.loads((tmp_path / "w1" / "exp" / "manifest.json").read_text())
    assert m["config"] == {"k": 1} and len(m["seeds"]["a"]) == 9 and "git_revision" in m
    assert m["packages"]["numpy"] == np.__version__


def test_manifest_mismatch_is_refused(tmp_path):
    ResultStore(tmp_path, "exp", {"k": 1, "n": {"a": 1}})
    with pytest.raises(ValueError, match=r"differs in: n\.a"):
        ResultStore(tmp_path, "exp", {"k": 1, "n": {"a": 2}})


def test_results_of_other_numerics_are_refused(tmp_path):
    import json

    from lsmarm import results

    store = ResultStore(tmp_path, "exp", {"k": 1})
    m = json.loads(store.manifest_path.read_text())
    assert m["numerics"] == results.NUMERICS_VERSION
    m["numerics"] = results.NUMERICS_VERSION - 1  # written by an older kernel
    store.manifest_path.write_text(json.dumps(m))
    with pytest.raises(ValueError, match="numerics version"):
        ResultStore(tmp_path, "exp", {"k": 1})
    a = results.experiment_name("exp", {"k": 1})
    assert a == results.experiment_name("exp", {"k": 1}) != results.experiment_name("exp", {"k": 2})
    assert a.startswith("exp-")


def test_resume_after_killed_run_skips_finished_trials(tmp_path):
    from lsmarm.results import code_fingerprint

    code_fingerprint(refresh=True)  # this long-lived process resumes what a fresh one wrote: same files read
    marker = tmp_path / "ran.txt"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(__import__('pathlib').Path(__file__).resolve().parents[1])!r})
        from lsmarm.results import ResultStore
        from lsmarm.runner import run_trials
        from tests.helpers.trials import slow_trial
        store = ResultStore({str(tmp_path)!r}, "exp", {{"k": 2}})
        run_trials(slow_trial, store, {{"marker": {str(marker)!r}, "sleep": 0.3}}, {{"c": {{}}}}, 40,
                   workers=1, batch_size=1, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    store = ResultStore(tmp_path, "exp", {"k": 2})
    deadline = time.time() + 60
    while len(store.done("c")) < 3 and time.time() < deadline:
        time.sleep(0.1)
    proc.kill()
    proc.wait()
    finished = store.done("c")
    assert 3 <= len(finished) < 40
    before = marker.read_text().split()
    res = run_trials(slow_trial, store, {"marker": str(marker), "sleep": 0.0}, {"c": {}}, 40,
                     workers=1, batch_size=4, progress=False)
    assert sorted(res["c"]) == list(range(40))
    after = marker.read_text().split()[len(before):]
    seeds = {t: trial_seed("exp", "c", t) for t in range(40)}
    # no finished trial was run again; every missing one ran exactly once
    assert sorted(int(s) for s in after) == sorted(seeds[t] for t in range(40) if t not in finished)
    assert not list((tmp_path / "exp" / "c").glob("*.tmp"))


def test_bad_runner_arguments(tmp_path):
    with pytest.raises(ValueError, match="workers=0"):
        check_workers(0)
    with pytest.raises(ValueError, match="experiment="):
        ResultStore(tmp_path, "bad name", {})
