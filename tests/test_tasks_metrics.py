import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lsmarm.metrics import (dtw, dtw_many, dtw_reference, error_distance, nce, path_length, summarise, welch,
                            z_max_delta)
from lsmarm.tasks import ARM_LINES, arm_line, baxter_line, minimum_jerk, shape_path


@pytest.mark.parametrize("name, n, first, corner", [
    ("square", 1000, (-0.0833, -0.0833), (249, (0.0833, -0.0833))),
    ("triangle", 1002, (-0.0833, -0.0833), (333, (0.0833, -0.0833))),
    ("circle", 1000, (0.0833, 0.0), (999, (0.0833, 0.0))),
])
def test_shapes_sample_counts_and_points(name, n, first, corner):
    p = shape_path(name)
    assert p.shape == (n, 2)
    assert np.allclose(p[0], first)
    i, pt = corner
    assert np.allclose(p[i], pt, atol=1e-4)
    rel = shape_path(name, relative=True)
    assert np.array_equal(rel[0], [0, 0])
    with pytest.raises(ValueError, match="shape="):
        shape_path("hexagon")


def test_shapes_match_author_data(author_data):
    import pickle

    for name in ("square", "triangle", "circle"):
        with open(author_data / "IJCNN2016" / name / f"{name}.pickle", "rb") as f:
            ref = np.asarray(pickle.load(f, encoding="latin1"))
        assert np.abs(shape_path(name) - ref).max() <= 1e-4 + 1e-12


@pytest.mark.parametrize("number", sorted(ARM_LINES))
def test_arm_lines(number):
    for mt, n in ((500.0, 250), (1000.0, 500), (2000.0, 1000)):
        p = arm_line(number, mt)
        assert p.shape == (n, 2)
        a, b = ARM_LINES[number]
        assert np.allclose(p[0], a)
        assert np.linalg.norm(p[-1] - b) < 1e-5 * np.linalg.norm(np.subtract(b, a)) + 1e-6
    q = baxter_line(number)
    assert np.array_equal(q[0], [0, 0])
    assert np.allclose(q[-1] * 3, np.subtract(*ARM_LINES[number][::-1]), atol=1e-5)


def test_minimum_jerk_profile():
    x = minimum_jerk([0.0], [1.0], 500.0)[:, 0]
    assert x[0] == 0 and np.all(np.diff(x) >= 0) and x[125] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="movement time"):
        minimum_jerk([0.0], [1.0], 0.0)


def test_nce_hand_computed():
    ideal = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    test = ideal + [0.0, 0.5]
    assert path_length(ideal) == 2.0
    assert nce(ideal, test) == pytest.approx(0.25)
    test2 = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 3.0]])
    assert nce(ideal, test2) == pytest.approx(0.75)  # Eq. 3.3: the mean over n = 1 .. N, (0 + 3) / 2, over length 2
    assert nce(ideal, ideal + [[5.0, 0.0], [0.0, 0.0], [0.0, 0.0]]) == 0.0  # the start, n = 0, is not in the mean
    assert np.allclose(error_distance(ideal, test2), [0, 0, 3])
    with pytest.raises(ValueError, match="zero length"):
        nce(np.zeros((3, 2)), np.zeros((3, 2)))


finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)), elements=finite),
       arrays(np.float64, st.tuples(st.integers(1, 15), st.just(2)), elements=finite))
def test_dtw_matches_brute_force(a, b):
    assert dtw(a, b) == pytest.approx(dtw_reference(a, b), rel=1e-12, abs=1e-12)


def _dtw_scalar(a, b):
    """The recurrence cell by cell with the kernel's float operations in its original order (sum of
    squares in dimension order, sqrt, then cost + min(A[i-1,j], A[i,j-1], A[i-1,j-1]))."""
    n, m = len(a), len(b)
    prev = [math.inf] * m
    for i in range(n):
        cur = [math.inf] * m
        for j in range(m):
            s = 0.0
            for k in range(a.shape[1]):
                diff = float(a[i, k]) - float(b[j, k])
                s += diff * diff
            if i == 0 and j == 0:
                best = 0.0
            else:
                best = prev[j] if i else math.inf
                if j:
                    best = min(best, cur[j - 1])
                if i and j:
                    best = min(best, prev[j - 1])
            cur[j] = math.sqrt(s) + best
        prev = cur
    return prev[-1]


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_dtw_bit_for_bit_the_cell_by_cell_recurrence(rng, d):
    """The kernel's row-interleaved DTW gives the cell-by-cell recurrence's double exactly, on every row count
    modulo 4 (the groups of four interleaved rows and the last rows alone), single rows and columns, rows
    longer than a block of costs (256 columns) or just longer, and repeated points."""
    for n, m in [(1, 1), (1, 7), (7, 1), (2, 2), (3, 5), (4, 4), (5, 5), (6, 9), (9, 13), (16, 3), (5, 300),
                 (6, 257), (8, 513), (11, 260), (4, 256)]:
        a, b = rng.normal(size=(n, d)), rng.normal(size=(m, d))
        b[: min(n, m) // 2] = a[: min(n, m) // 2]
        assert dtw(a, b) == _dtw_scalar(a, b)


def test_dtw_properties_and_errors(rng):
    a = rng.random((50, 2))
    assert dtw(a, a) == 0.0
    # the diagonal path costs 50 * 0.1; the optimal path can only be cheaper
    assert 0.0 < dtw(a, a + [0.1, 0]) <= 5.0 + 1e-12
    big_a, big_b = rng.random((1002, 2)), rng.random((2001, 2))
    assert dtw(big_a, big_b) == pytest.approx(dtw(big_b, big_a), rel=1e-12)
    with pytest.raises(ValueError, match="same number of columns"):
        dtw(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        dtw(np.full((3, 2), np.nan), np.zeros((3, 2)))


def test_stats():
    r = welch([1, 2, 3, 4], [10, 11, 12, 13])
    assert r.p < 1e-3 and r.t < 0
    s = summarise([1.0, 2.0, 3.0])
    # by hand: sd 1 (ddof 1), sem 1/sqrt(3), t(0.975, 2 df) = 4.302653: 2 -+ 2.484138 (a normal quantile
    # would give -+ 1.1316, ddof 0 -+ 2.0283)
    assert s.mean == 2.0 and s.sem == pytest.approx(1 / np.sqrt(3), rel=1e-12)
    assert (s.ci_low, s.ci_high) == pytest.approx((2 - 2.4841377, 2 + 2.4841377), rel=1e-6)
    assert z_max_delta([0.7399, 0.7410, 0.7390], 0.7399) == pytest.approx(0.0011)
    with pytest.raises(ValueError, match="at least 2"):
        welch([1], [2, 3])


def test_dtw_many_equals_one_at_a_time_on_any_number_of_threads(rng):
    ref = rng.normal(size=(60, 2))
    paths = [rng.normal(size=(int(n), 2)) for n in rng.integers(1, 80, 9)]
    one = np.array([dtw(ref, p) for p in paths])
    for threads in (1, 2, 5):
        assert np.array_equal(dtw_many(ref, paths, threads=threads), one)
    assert dtw_many(ref, []).shape == (0,)
    with pytest.raises(ValueError, match=r"threads=0 is out of range"):
        dtw_many(ref, paths, threads=0)
    with pytest.raises(ValueError, match=r"paths\[1\] contains NaN"):
        dtw_many(ref, [paths[0], np.full((3, 2), np.nan)])


def _write_marker(folder, name):
    import os

    p = folder / name
    p.write_text(str(os.getpid()))
    return [p]


def _fail():
    raise RuntimeError("figure job failed")


def test_draw_all_runs_every_job_in_order_and_propagates_errors(tmp_path):
    from functools import partial

    from lsmarm.plotting import draw_all

    jobs = [partial(_write_marker, tmp_path, f"f{i}") for i in range(5)]
    for processes in (1, 2):
        assert draw_all(jobs, processes) == [tmp_path / f"f{i}" for i in range(5)]
    with pytest.raises(RuntimeError, match="figure job failed"):
        draw_all([jobs[0], _fail], 2)
    with pytest.raises(ValueError, match=r"processes=0 is out of range"):
        draw_all(jobs, 0)


def test_save_figure_crops_both_files_to_one_tight_box(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from lsmarm.plotting import save_figure, tight_bbox

    def figure():
        fig, ax = plt.subplots(figsize=(4, 3))
        ax.plot(np.arange(50), np.sin(np.arange(50) / 5))
        ax.set(xlabel="time (s)", ylabel="a long label that reaches the edge", title="title")
        ax.legend(["sin"], loc="upper center", bbox_to_anchor=(0.5, -0.25))  # outside the axes: the box grows
        return fig

    png, pdf = save_figure(figure(), tmp_path, "one", dpi=90)
    ref = figure()
    ref.savefig(tmp_path / "ref.png", dpi=90, bbox_inches="tight")
    assert np.array_equal(np.asarray(Image.open(png)), np.asarray(Image.open(tmp_path / "ref.png")))
    box = tight_bbox(figure(), 90)
    assert box.height > 3.0 and pdf.stat().st_size > 0  # the legend below the axes is inside the box
    plt.close("all")
