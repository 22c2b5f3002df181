"""make bench's report: the records every row must carry (the numbers are not asserted)."""

import json

from lsmarm import bench


def test_bench_writes_records(tmp_path):
    assert bench.main(["--backends", "native", "--cases", "open_loop_1000,batch_single_1000", "--runs", "1",
                       "--out", str(tmp_path)]) == 0
    recs = json.loads((tmp_path / "bench.json").read_text())
    by = {(r["case"], r["backend"]): r for r in recs}
    for key in [("open_loop_1000", "floor"), ("open_loop_1000", "native"), ("batch_single_1000", "native-1thread"),
                ("batch_single_1000", "native-2thread")]:
        r = by[key]
        assert set(r) >= {"case", "backend", "ms_per_trial", "min", "max", "runs", "floor_ratio"}
        assert r["ms_per_trial"] > 0 and r["min"] <= r["ms_per_trial"] <= r["max"]
    assert by["open_loop_1000", "native"]["floor_ratio"] > 0
    assert by["open_loop_1000", "native"]["target_ms"] == 1.5
    assert by["batch_single_1000", "native-2thread"]["speedup"] > 0
    assert by["batch_single_1000", "native-2thread"]["machine_speedup"] > 0
