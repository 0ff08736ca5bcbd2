"""Ctrl-C and SIGTERM to ``ado-gym compare --backend ray``: one line, 128 + signal, the
finished episodes kept, and no Ray process of the run left behind. Slow (a Ray instance
and its env builds per case): ``pytest -m slow``."""

import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile

import pytest

pytest.importorskip("ray")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _processes_mentioning(text: str) -> list[int]:
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                if text.encode() in fh.read():
                    found.append(int(pid))
        except OSError:
            continue
    return found


def _read_until(stream, text: str) -> str:
    """What ``stream`` gives up to and including ``text`` (blocking reads; all of it if the
    stream ends first). The progress bar of ``compare`` writes ``k/6`` as episodes end."""
    seen = ""
    while text not in seen:
        char = stream.read(1)
        if not char:
            break
        seen += char
    return seen


def _wait_for_exit(pids: list[int], timeout_s: float) -> list[int]:
    """Wait until each of ``pids`` (not our children) has exited, on a pidfd each; returns
    those still running after ``timeout_s``."""
    fds = {}
    for pid in pids:
        try:
            fds[os.pidfd_open(pid)] = pid
        except ProcessLookupError:
            continue  # already gone
    try:
        waiting = list(fds)
        while waiting:
            ready, _, _ = select.select(waiting, [], [], timeout_s)
            if not ready:
                break
            waiting = [fd for fd in waiting if fd not in ready]
        return sorted(fds[fd] for fd in waiting)
    finally:
        for fd in fds:
            os.close(fd)


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_ray_run_cleanly_and_keeps_finished_episodes(signum, tmp_path):
    out = tmp_path / "out"
    # the run's Ray session lives here, so its processes name it; short: Ray's socket paths
    # must fit in 107 bytes
    ray_tmp = tempfile.mkdtemp(prefix="rs", dir="/tmp")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_TMPDIR": str(ray_tmp)}
    cmd = [sys.executable, "-m", "ado_gym.cli", "compare", "--env", "ADOOffroadFast-v0"]
    cmd += ["--selectors", "fixed-m1", "ado-proactive", "--episodes", "3"]
    cmd += ["--env-kwargs", '{"max_seconds": 3.0}', "--backend", "ray", "--workers", "2"]
    cmd += ["--out", str(out)]
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        # a terminal's defaults: SIGINT unblocked and not ignored in the child
        preexec_fn=lambda: (
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
            or signal.signal(signal.SIGINT, signal.SIG_DFL)
        ),
    )
    head = _read_until(proc.stderr, " 1/6 ")  # the first episode is in: others are mid-run
    assert proc.poll() is None, head + proc.communicate()[1]
    proc.send_signal(signum)
    _, rest = proc.communicate(timeout=60)
    err = head + rest
    assert proc.returncode == 128 + signum, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("ado-gym compare: episodes interrupted by SIG"), err
    assert "rerun the same command to resume" in last
    assert list(out.glob("logs/*/*.npz"))  # finished episodes stay
    assert not list(out.glob("**/.tmp-*"))
    try:
        left = _wait_for_exit(_processes_mentioning(ray_tmp), timeout_s=30)
        assert not left, f"Ray processes of the run outlived it: {left}"
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)
