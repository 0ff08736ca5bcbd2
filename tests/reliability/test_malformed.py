"""The malformed-file generator of the fuzz run (``benchmarks/malformed.py``): it makes what
its ``how`` says, the same bytes from the same seed, and its payloads are live."""

import io
import json
import os
import pickle
import sys
import zipfile

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, os.pardir, "benchmarks"))
import malformed  # noqa: E402

DOC = {"a": [1, 2, {"b": "x"}], "c": 1.5, "d": {"e": True}}
ARRAYS = {"x": np.arange(6.0).reshape(2, 3), "n": np.array(["M1", "M2"]), "k": np.asarray(3)}


def _parse(data: bytes):
    """json.loads of a sample, or the exception it raises (RecursionError for the deep)."""
    try:
        return json.loads(data.decode("utf-8"))
    except (ValueError, RecursionError) as exc:
        return exc


def test_json_samples_are_deterministic_and_each_differs_from_the_base():
    a = malformed.json_samples(DOC, 40, 7)
    assert a == malformed.json_samples(DOC, 40, 7)
    assert a != malformed.json_samples(DOC, 40, 8)
    assert len(a) == 40 and all(s.kind == "json" and not s.payload for s in a)
    for s in a:
        assert _parse(s.data) != DOC, s.how


def test_json_samples_do_what_they_say():
    samples = malformed.json_samples(DOC, 120, 0)
    hows = " ".join(s.how for s in samples)
    for word in ("->", "removed", "nested", "truncated", "bytes ff fe", "character string"):
        assert word in hows
    for s in samples:
        if s.how.startswith("bytes ff fe"):
            with pytest.raises(UnicodeDecodeError):
                s.data.decode("utf-8")
        elif " nested " in s.how:
            depth = int(s.how.split(" nested ")[1].split()[0])
            assert s.data.count(b"[") + s.data.count(b"{") >= depth
        elif s.how.startswith("truncated to "):
            cut = int(s.how.split()[2])
            assert s.data == json.dumps(DOC).encode()[:cut]
        elif s.how == "$.c -> []":
            assert _parse(s.data) == {**DOC, "c": []}
        elif s.how.endswith("-> Infinity"):
            assert b"Infinity" in s.data


def _members(data: bytes) -> dict:
    with np.load(io.BytesIO(data), allow_pickle=False) as d:
        return {k: d[k] for k in d.files if not d.zip.getinfo(f"{k}.npy").file_size > 1 << 20}


def test_npz_samples_are_deterministic_and_do_what_they_say(tmp_path):
    marker = str(tmp_path / "ran")
    samples = malformed.npz_samples(ARRAYS, 30, 5, marker)
    assert samples == malformed.npz_samples(ARRAYS, 30, 5, marker)
    hows = {s.how.split()[0] + " " + s.how.split()[-1] for s in samples}
    assert len(hows) > 8
    for s in samples:
        if s.how.endswith("removed"):
            key = s.how.split()[1]
            assert key not in _members(s.data) and len(_members(s.data)) == 2
        elif s.how.startswith("truncated"):
            with pytest.raises((zipfile.BadZipFile, ValueError, OSError, EOFError)):
                _members(s.data)
        elif "zip bomb" in s.how:
            with zipfile.ZipFile(io.BytesIO(s.data)) as zf:
                sizes = {i.filename: (i.file_size, i.compress_size) for i in zf.infolist()}
            big = max(sizes.values())
            assert big[0] > malformed.BOMB_BYTES and big[1] * 100 < big[0]
        if s.payload:
            assert not os.path.exists(marker)
            with np.load(io.BytesIO(s.data), allow_pickle=True) as d:
                for k in d.files:
                    d[k]  # noqa: B018 - loading it runs the pickle
            assert os.path.exists(marker), "the payload is not live"
            os.remove(marker)
    assert any(s.payload for s in samples)


def test_zip_samples_plant_live_pickles_and_huge_networks(tmp_path):
    marker = str(tmp_path / "ran")
    desc = {"policy_kwargs": {"net_arch": [64, 64]}, "format": "x"}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("desc.json", json.dumps(desc))
        zf.writestr("policy.pth", b"weights")
    samples = malformed.zip_samples(buf.getvalue(), 24, 2, marker, "desc.json")
    assert samples == malformed.zip_samples(buf.getvalue(), 24, 2, marker, "desc.json")
    for s in samples:
        if s.payload:
            entry = s.how.split()[1]
            with zipfile.ZipFile(io.BytesIO(s.data)) as zf:
                pickle.loads(zf.read(entry))  # what an unpickling loader would do
            assert os.path.exists(marker)
            os.remove(marker)
        elif s.how.startswith("net_arch"):
            layers, width = s.how.split()[1], int(s.how.split()[3])
            with zipfile.ZipFile(io.BytesIO(s.data)) as zf:
                arch = json.loads(zf.read("desc.json"))["policy_kwargs"]["net_arch"]
            assert len(arch) == int(layers) and set(arch) == {width} and width > 4096
    assert any(s.payload for s in samples) and any("net_arch" in s.how for s in samples)


def test_csv_samples_damage_the_monitor_rows():
    text = '#{"t_start": 0}\nr,l,t\n1.0,10,0.5\n2.0,11,1.0\n'
    samples = malformed.csv_samples(text, 40, 3)
    assert samples == malformed.csv_samples(text, 40, 3)
    for s in samples:
        assert s.data != text.encode(), s.how
        if s.how == "header only":
            assert s.data.decode().splitlines() == text.splitlines()[:2]
        elif s.how.endswith("with a word"):
            assert b"abc" in s.data


def test_hdf5_samples_change_the_dataset_they_name(tmp_path):
    h5py = pytest.importorskip("h5py")
    path = str(tmp_path / "main.hdf5")
    with h5py.File(path, "w") as h5:
        h5["episode_0/observations"] = np.zeros((5, 3))
        h5["episode_0/actions"] = np.zeros(4, np.int64)
    samples = malformed.hdf5_samples(path, 16, 1)
    assert samples == malformed.hdf5_samples(path, 16, 1)
    for s in samples:
        if s.how.startswith("dataset "):
            name = s.how.split()[1]
            with h5py.File(io.BytesIO(s.data), "r") as h5:
                if s.how.endswith("removed"):
                    assert name not in h5
                elif " of shape " in s.how:
                    assert str(h5[name].shape) == s.how.split(" of shape ")[1]
                else:
                    assert h5[name].dtype.kind == "S"
