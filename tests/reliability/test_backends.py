"""``backends``: the choice of backend, the one-line error without Ray, the shared argument."""

import sys

import pytest

from ado_gym.backends import RAY_INSTALL, check_backend, run_tasks
from ado_gym.cli import main
from ado_gym.errors import ConfigError


def _add(shared, task):
    return shared["base"] + task


def test_local_backend_with_a_shared_argument_in_task_order():
    assert run_tasks(_add, [3, 1, 2], 2, shared={"base": 10}) == [13, 11, 12]
    assert run_tasks(_add, [5], 1, shared={"base": 1}) == [6]


def test_bad_backend_and_address_without_ray():
    with pytest.raises(ConfigError, match="--backend must be one of local, ray"):
        check_backend("dask")
    with pytest.raises(ConfigError, match="use it with --backend ray"):
        check_backend("local", "auto")


def test_missing_ray_is_one_line_naming_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ConfigError, match=r"pip install -e '\.\[ray\]'"):
        check_backend("ray")
    for argv in (
        ["compare", "--backend", "ray", "--episodes", "1", "--out", str(tmp_path / "c")],
        ["sweep", str(tmp_path), "--backend", "ray", "--out", str(tmp_path / "s")],
        ["drive-table", "--backend", "ray", "--seeds", "1"],
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and RAY_INSTALL in err, err
    assert not (tmp_path / "c").exists()  # refused before any work


def test_an_address_where_no_cluster_answers_is_one_line(capsys):
    import socket

    from ado_gym.backends import check_reachable

    with socket.socket() as s:  # a port nobody listens on once closed
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConfigError, match="no Ray cluster answers there"):
        check_reachable(f"127.0.0.1:{port}")
    with pytest.raises(ConfigError, match="HOST:PORT"):
        check_reachable("nowhere")
    check_reachable("auto")  # Ray's to resolve
