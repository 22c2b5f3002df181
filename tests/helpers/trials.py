"""Top-level trial functions for the runner tests (picklable for the process pool)."""

import time

import numpy as np


def noisy_trial(context, condition, trial, seed):
    rng = np.random.default_rng(seed)
    return {"x": rng.normal(condition["mu"], context["sd"], 8), "seed": np.int64(seed)}


def slow_trial(context, condition, trial, seed):
    marker = context.get("marker")
    if marker:
        with open(marker, "a") as f:
            f.write(f"{seed}\n")
    time.sleep(context.get("sleep", 0.0))
    return {"v": np.float64(seed % 1000)}


def pid_trial(context, condition, trial, seed):
    """Appends ``<pid> <trial>`` to the context's marker (which process ran it), then sleeps."""
    import os

    with open(context["marker"], "a") as f:
        f.write(f"{os.getpid()} {trial}\n")
    time.sleep(context.get("sleep", 0.0))
    return {"v": np.float64(seed % 1000)}


def blas_threads_trial(context, condition, trial, seed):
    """The most threads any BLAS library loaded in the process that ran the trial may use."""
    from threadpoolctl import threadpool_info

    return {"threads": np.int64(max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"))}
