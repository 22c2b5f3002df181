import os
import pickle

import numpy as np
import pytest

from lsmarm.thesis_data import data_root, load_iconip, load_pickle, load_shape


class Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_restricted_unpickler_refuses_code(tmp_path):
    p = tmp_path / "evil.pickle"
    p.write_bytes(pickle.dumps(Evil(), protocol=2))
    with pytest.raises(pickle.UnpicklingError, match="refusing to load"):
        load_pickle(p)
    q = tmp_path / "ok.pickle"
    q.write_bytes(pickle.dumps([np.arange(3.0), 1.5, [2, 3]], protocol=2))
    v = load_pickle(q)
    assert np.array_equal(v[0], np.arange(3.0)) and v[1] == 1.5
    r = tmp_path / "str.pickle"
    r.write_bytes(pickle.dumps(["text"], protocol=2))
    with pytest.raises(pickle.UnpicklingError, match="str is not"):
        load_pickle(r)


def test_missing_root_is_explained(tmp_path, monkeypatch):
    monkeypatch.delenv("LSMARM_AUTHOR_DATA", raising=False)
    with pytest.raises(FileNotFoundError, match="--author-data"):
        data_root()
    with pytest.raises(FileNotFoundError, match="not the author-data folder"):
        data_root(tmp_path)


def test_author_artifacts(author_data):
    from lsmarm.liquid import bee_liquid

    sq = load_shape("square", author_data)
    assert sq.path.shape == (1000, 2) and sq.joints.shape == (1000, 4)
    assert len(sq.readouts) == 5 and sq.readouts[0][0].shape == (4, 600)
    assert np.allclose(sq.bias, [-0.59881723, -0.64028162, 2.04201818, 0.20936447])
    assert sq.seeds[0][:5] == [8504, 6373, 6528, 9820, 4728]
    tri = load_shape("triangle", author_data)
    assert tri.path.shape == (1002, 2)
    # the triangle's liquid 0 is the known reproduction check
    spec = bee_liquid(tri.seeds[0][:5])
    assert int(spec.inhibitory[spec.pre].sum()) == 263
    ic = load_iconip(author_data)
    assert ic["monolithic"][0].shape == (4, 3000) and len(ic["modular"]) == 5
