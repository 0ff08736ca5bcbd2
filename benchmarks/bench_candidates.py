"""The candidates for fast rollouts, measured in one process: which way of fusing the step wins.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_candidates.py [--repeats 8] [--burst 2]
[--runs 1 --interval 0] [--clock cpu] [--models M1 M2 M3] [--candidates eager fused compile
trace fused-1t halves]`` (the thread count is torch's: one here for CPU times that are each
call's own work). ``--runs`` repeats the tables, ``--interval`` seconds apart. Per model of
the shipped library at the paper size (K = 2000, H = 30), the warm median ms of each
candidate, its ratio to the eager rollout and, for M2 and M3, to the head's GEMM chain
(``bench_fused.gemm_chain``), the largest state difference from the eager rollout, and the
set-up seconds (compiling, tracing, or numba loading its cache):

- ``eager``: the package's rollout with ``numerics.FAST_ROLLOUTS`` off.
- ``fused``: the package's rollout with it on (M2, M3: numba kernels, ``dynamics/fused.py``;
  M1 runs eagerly on both paths).
- ``compile``: ``torch.compile`` (inductor, CPU; ``fullgraph=True``, static shapes) of the
  rollout written functionally, with its constants built outside the graph and without
  ``out=`` writes (which dynamo does not trace into views). For M2 and M3 the compiled
  unit is one step (``Step``: the equations of ``sequential.sequential_rollout``), called
  30 times from Python, one graph for every step; for M1, whose rollout has no step loop,
  the whole rollout (``Bicycle``).
- ``trace``: the same unit traced with ``torch.jit.trace`` (TorchScript's executor).
- ``fused-1t`` and ``halves`` (only with ``--candidates``), for a process with two or more
  torch threads (on one they are ``fused``): the fused rollout with torch on one thread for
  the call, its kernels unsplit; and the samples cut in two halves, each half the whole
  fused rollout on one torch thread, one of them on a helper thread (``fused`` instead
  splits each step's kernel call and leaves the matrix products to torch's threads).

Candidates alternate in bursts (``timing.py``), so the machine's drift hits them alike.
Inductor needs a C++ compiler at run time and compiles for tens of seconds per model in a
fresh process; the set-up column shows what a user would wait.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import timing
import torch
import torch.nn.functional as F
from bench_fused import H, K, fast_rollouts, gemm_chain, rollout_setting

from ado_gym.dynamics import base, fused
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.sequential import _phases, linear_layers
from ado_gym.dynamics.terrain_map import TerrainMap, wrap_angle

CANDIDATES = ("eager", "fused", "compile", "trace")
#: Chosen with ``--candidates``: on one torch thread they are ``fused`` again.
THREAD_CANDIDATES = ("fused-1t", "halves")


def _sample(field: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """``terrain_map.grid_sample_points`` without its thread split: (C, ny, nx) at (..., 2)
    normalised points -> (C, N)."""
    c, n = field.shape[0], points.numel() // 2
    grid = points.reshape(1, n, 1, 2)
    return F.grid_sample(
        field[None], grid, mode="bilinear", padding_mode="border", align_corners=True
    ).view(c, n)


class Step(torch.nn.Module):
    """One step of M2's or M3's rollout on row-layout state (``sequential_rollout``'s
    equations, written without ``out=``): (pos (2, K), att (3, K), yaw (K,), vel (3, K),
    seen (R, K) terrain features or (0, K), bicycle (3, K), control rows (3, K)) -> the
    next (pos, att, yaw, vel, seen)."""

    def __init__(self, model, terrain: TerrainMap) -> None:
        super().__init__()
        cfg = model.config
        self.dt, self.ride = float(cfg.dt), float(cfg.ride_height)
        self.layers = [
            (w.detach().contiguous(), b.detach().contiguous())
            for w, b in linear_layers((model.head if model.name == "M3" else model.mlp).net)
        ]
        self.in_scale = torch.tensor([[1.0 / cfg.v_max], [1.0 / cfg.v_max], [0.5]])
        self.out_scale = torch.tensor([[cfg.v_max], [cfg.v_max], [2.0]])
        self.sin_shift, self.rotation = _phases()
        plane = base.PlaneFit(terrain, cfg)
        self.heights, self.wheels, self.fit = (
            terrain.heights[None],
            plane.point_projection,
            plane.fit_rows,
        )
        self.terrain_net = model.name == "M3"
        if self.terrain_net:
            reader = model.terrain_reader(terrain, model.embedding(terrain))
            self.field, self.points = reader.field, reader.projection
            self.attitude_scale = model.attitude_scale.detach()[:, None]

    def basis(self, pos: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
        """``sequential.pose_rows``: (K, 5) rows [x, y, cos yaw, sin yaw, 1]."""
        return torch.cat([pos, torch.cos(yaw + self.sin_shift), torch.ones_like(yaw)[None]]).T

    def read(self, basis: torch.Tensor) -> torch.Tensor:
        """M3's terrain features at the pose rows: (C * P, K)."""
        return _sample(self.field, torch.matmul(basis[None], self.points)).reshape(
            -1, basis.shape[0]
        )

    def forward(self, pos, att, yaw, vel, seen, bicycle, control):
        x = torch.cat([vel * self.in_scale, att[1:3], control, seen])
        last = len(self.layers) - 1
        for i, (w, b) in enumerate(self.layers):
            x = torch.mm(w, x) + b
            if i < last:
                x = torch.relu(x)
        vel = bicycle + x[:3] * self.out_scale
        mid = yaw + 0.5 * self.dt * vel[2]
        rot = torch.cos(mid + self.rotation)  # cos, sin, -sin, cos of mid
        pos = pos + self.dt * (rot[0:2] * vel[0] + rot[2:4] * vel[1])
        yaw = yaw + self.dt * vel[2]
        basis = self.basis(pos, yaw)
        h = _sample(self.heights, torch.matmul(basis[None], self.wheels)).view(4, -1)
        abc = self.fit @ h
        inv = torch.rsqrt(torch.cumsum(abc[1:] * abc[1:], 0) + 1)
        tangents = torch.stack([abc[2] * inv[0], -abc[1]])
        att = torch.cat([(abc[0] + self.ride * inv[1])[None], torch.atan(tangents)])
        if self.terrain_net:
            att = att + x[3:6] * self.attitude_scale
            seen = self.read(basis)
        return pos, att, yaw, vel, seen


class Bicycle(torch.nn.Module):
    """M1's rollout (``m1_bicycle.BicycleSE3``) written functionally: the lag filters and
    the plane fit's constants built once, no ``out=`` writes. (x0 (K, 12), controls
    (K, H, 2)) -> (K, H + 1, 12)."""

    def __init__(self, model, terrain: TerrainMap, horizon: int) -> None:
        super().__init__()
        cfg = self.cfg = model.config
        self.speed_lag = base._lag_filter(horizon, float(cfg.speed_lag), float(cfg.dt))
        self.steer_lag = base._lag_filter(horizon, float(cfg.steer_lag), float(cfg.dt))
        plane = base.PlaneFit(terrain, cfg)
        self.heights, self.projection, self.fit = (
            terrain.heights[None],
            plane.projection,
            plane.fit,
        )

    @staticmethod
    def _lag(target, start, lag):
        means_t, q = lag
        return torch.addmm(start * q, target, means_t)

    def forward(self, x0: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
        cfg = self.cfg
        half_base = 0.5 * cfg.wheelbase
        vx0, vy0, wz0 = x0[:, 6:7], x0[:, 7:8], x0[:, 11:12]
        speed0 = torch.copysign(torch.hypot(vx0, vy0), vx0)
        slip0 = wz0 * vx0 * half_base / (vx0 * vx0 + base._STOPPED_SPEED**2)
        speed = self._lag(controls[..., 0] * cfg.v_max, speed0, self.speed_lag)
        slip = self._lag(torch.tan(controls[..., 1] * cfg.max_steer) * 0.5, slip0, self.steer_lag)
        vx = torch.rsqrt(slip * slip + 1.0) * speed
        vy = vx * slip
        wz = vy * (1.0 / half_base)
        dyaw = wz * cfg.dt
        yaw = x0[:, 5:6] + torch.cumsum(dyaw, dim=1)
        mid = yaw - 0.5 * dyaw
        cos, sin = torch.cos(mid), torch.sin(mid)
        x = x0[:, 0:1] + torch.cumsum((cos * vx - sin * vy) * cfg.dt, dim=1)
        y = x0[:, 1:2] + torch.cumsum((sin * vx + cos * vy) * cfg.dt, dim=1)
        basis = (
            torch.stack([x, y, torch.cos(yaw), torch.sin(yaw), torch.ones_like(x)]).view(5, -1).T
        )
        coords = basis @ self.projection  # (N, 8): the four wheels' grid points
        h = _sample(self.heights, coords).T.reshape(-1, 4)
        a, b, c = (h @ self.fit).unbind(1)
        bb = b * b
        pitch = -torch.atan(b)
        roll = torch.atan(c * torch.rsqrt(1 + bb))
        z = a + cfg.ride_height * torch.rsqrt(bb + 1 + c * c)
        zeros = torch.zeros_like(x)
        rows = [x, y, z.view(x.shape), roll.view(x.shape), pitch.view(x.shape), wrap_angle(yaw)]
        rows += [vx, vy, zeros, zeros, zeros, wz]
        return torch.cat([x0[:, None], torch.stack(rows, dim=2)], dim=1)


def step_rollout(unit, step: Step, model, x0: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """(K, H + 1, 12) states from ``unit`` (``step`` compiled or traced) called per step."""
    cfg = model.config
    k, horizon = controls.shape[:2]
    steps = controls.transpose(0, 1).contiguous()
    vx, vy, wz = base.bicycle_motion(x0, steps, cfg, lagged=False)
    bicycle = torch.stack([vx, vy, wz], dim=1)
    control = torch.stack([steps[..., 0], steps[..., 1], 0.5 * wz], dim=1)
    rows = x0.T
    pos, att, yaw, vel = rows[0:2], rows[2:5], rows[5], rows[[6, 7, 11]]
    seen = step.read(step.basis(pos, yaw)) if step.terrain_net else x0.new_zeros(0, k)
    out = x0.new_zeros(horizon + 1, 12, k)
    out[0] = rows
    for s in range(horizon):
        pos, att, yaw, vel, seen = unit(pos, att, yaw, vel, seen, bicycle[s], control[s])
        out[s + 1, 0:2], out[s + 1, 2:5], out[s + 1, 5] = pos, att, yaw
        out[s + 1, 6:8], out[s + 1, 11] = vel[:2], vel[2]
    wrap_angle(out[1:, 5], out=out[1:, 5])
    return out.permute(2, 0, 1)


@contextlib.contextmanager
def _torch_threads(n: int):
    """torch on ``n`` threads for the block, the count before restored after."""
    saved = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield saved
    finally:
        torch.set_num_threads(saved)


def _fused(model, terrain, fast: bool):
    """A rollout of ``model`` on the fused (``fast``) or the eager path, whatever the switch
    says outside the call."""

    def call(x0, u):
        with fast_rollouts(fast):
            return model.rollout(x0, u, terrain)

    return call


def _one_thread(rollout):
    """``rollout`` with torch on one thread for the call (so ``fused`` splits no kernel)."""

    def call(x0, u):
        with _torch_threads(1):
            return rollout(x0, u)

    return call


_helper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bench-halves")


def _halves(model, terrain: TerrainMap):
    """The fused rollout of ``model`` on the two halves of the samples at once, each on one
    torch thread (the second on a helper thread; numba and torch release the GIL), their
    states joined. The switch is set once around both halves, not by each."""

    def half(x0, u):
        torch.set_num_threads(1)  # this thread's OpenMP setting (and MKL's)
        return model.rollout(x0, u, terrain)

    def call(x0, u):
        with fast_rollouts(True), _torch_threads(torch.get_num_threads()) as threads:
            if threads < 2:
                return model.rollout(x0, u, terrain)
            h = x0.shape[0] // 2
            other = _helper.submit(half, x0[h:], u[h:])
            try:
                mine = half(x0[:h], u[:h])
            finally:
                theirs = other.result()  # the helper is done before anything is restored
            return torch.cat([mine, theirs])

    return call


def candidate(name: str, model, terrain: TerrainMap, x0, u):
    """(rollout function of (x0, u), set-up seconds) of candidate ``name`` for ``model``."""
    start = time.perf_counter()
    if name in ("eager", "fused"):
        fn = _fused(model, terrain, name == "fused")
        fn(x0, u)  # the fused path's first call loads numba's cached kernels
        return fn, time.perf_counter() - start
    if name in ("fused-1t", "halves"):
        one = name == "fused-1t"
        fn = _one_thread(_fused(model, terrain, True)) if one else _halves(model, terrain)
        fn(x0, u)
        return fn, time.perf_counter() - start
    if model.name == "M1":
        bicycle = Bicycle(model, terrain, u.shape[1])
        if name == "compile":
            fn = torch.compile(bicycle, dynamic=False, fullgraph=True)
        else:
            fn = torch.jit.trace(bicycle, (x0, u), check_trace=False)
    else:
        step = Step(model, terrain)
        if name == "compile":
            unit = torch.compile(step, dynamic=False, fullgraph=True)
        else:
            rows = x0.T
            seen = step.read(step.basis(rows[0:2], rows[5])) if step.terrain_net else None
            if seen is None:
                seen = x0.new_zeros(0, x0.shape[0])
            example = (rows[0:2], rows[2:5], rows[5], rows[[6, 7, 11]], seen)
            example += (torch.zeros(3, x0.shape[0]), torch.zeros(3, x0.shape[0]))
            unit = torch.jit.trace(step, example, check_trace=False)

        def fn(a, b, unit=unit, step=step):
            return step_rollout(unit, step, model, a, b)

    fn(x0, u)  # compiles or traces on its first call
    return fn, time.perf_counter() - start


def measure(model, terrain, x0, u, names, repeats: int, burst: int, clock) -> list[dict]:
    """One row per candidate of ``model``: ms, ratios, difference from eager, set-up s."""
    with torch.no_grad():
        reference = _fused(model, terrain, False)(x0, u)
        fns, setup, diff = {}, {}, {}
        for name in names:
            try:
                fns[name], setup[name] = candidate(name, model, terrain, x0, u)
            except Exception as err:  # a candidate that cannot run is reported, not fatal
                print(f"{model.name} {name}: failed ({type(err).__name__}: {str(err)[:120]})")
                continue
            diff[name] = (fns[name](x0, u) - reference).abs().max().item()
        calls = {name: (lambda f=f: f(x0, u)) for name, f in fns.items()}
        chain = gemm_chain(model, K, H)
        if chain is not None:
            calls["gemms"] = chain
        _, warm = timing.first_and_warm(
            timing.interleaved_bursts_ms(calls, repeats, burst=burst, clock=clock)
        )
    rows = []
    for name in fns:
        row = {"model": model.name, "candidate": name, "ms": statistics.median(warm[name])}
        row["vs eager"] = (
            timing.paired_ratio(warm[name], warm["eager"]) if "eager" in warm else None
        )
        row["vs gemms"] = timing.paired_ratio(warm[name], warm["gemms"]) if chain else None
        row["diff"], row["setup_s"] = diff[name], setup[name]
        rows.append(row)
    return rows


def kernel_parts(model, terrain, x0, u, repeats: int, clock) -> dict[str, float]:
    """ns per sample of one call of the fused step kernel (``fused._advance``) of ``model``,
    on the arguments of its rollout's middle step: whole; without the terrain-feature
    reads of the next step's head input (M3's embedding; M2 has none); as the last step,
    which writes no next input (what is left: the step's integration, trigonometry and
    plane fit)."""
    captured = []
    advance = fused._advance

    def keep(*args):
        captured.append([a.copy() if isinstance(a, np.ndarray) else a for a in args])
        return advance(*args)

    fused._advance = keep
    try:
        with torch.no_grad():
            _fused(model, terrain, True)(x0, u)
    finally:
        fused._advance = advance
    args = captured[len(captured) // 2]
    k = args[-1] - args[-2]
    variants = {"whole step": args}
    variants["without feature reads"] = [*args[:11], np.zeros((0, 2)), *args[12:]]
    variants["last step (no next input)"] = [args[0], args[2].shape[0] - 1, *args[2:]]
    fns = {name: (lambda a=a: advance(*a)) for name, a in variants.items()}
    _, warm = timing.first_and_warm(
        timing.interleaved_bursts_ms(fns, repeats, burst=20, clock=clock)
    )
    return {name: 1e6 * statistics.median(ms) / k for name, ms in warm.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    timing.add_run_options(parser, repeats=8, calls="calls per candidate")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    parser.add_argument("--models", nargs="+", default=["M1", "M2", "M3"])
    parser.add_argument(
        "--candidates", nargs="+", choices=CANDIDATES + THREAD_CANDIDATES, default=list(CANDIDATES)
    )
    args = timing.parse_run_options(parser)
    library = {m.name: m for m in load_library()}
    unknown = sorted(set(args.models) - set(library))
    if unknown:
        parser.error(f"--models: {unknown} are not in the library {sorted(library)}")
    terrain, x0, u, clock = rollout_setting(args.clock)
    for _ in timing.spaced_runs(
        lambda: tables(library, terrain, x0, u, args, clock), args.runs, args.interval
    ):
        pass  # each run prints its own tables


def tables(library, terrain, x0, u, args, clock) -> None:
    """One run: the candidates' table, then the fused kernel's parts."""
    print("| model | candidate | ms | / eager | / GEMMs | max diff from eager | set-up s |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in args.models:
        for r in measure(
            library[name], terrain, x0, u, args.candidates, args.repeats, args.burst, clock
        ):
            ratios = [f"{r[c]:.2f}" if r[c] is not None else "-" for c in ("vs eager", "vs gemms")]
            print(
                f"| {r['model']} | {r['candidate']} | {r['ms']:.2f} | {ratios[0]} | {ratios[1]} "
                f"| {r['diff']:.1e} | {r['setup_s']:.1f} |",
                flush=True,
            )
    if "fused" in args.candidates and fused.HAVE_NUMBA:
        print("\n| model | fused step kernel | ns per sample |")
        print("|---|---|---:|")
        for name in args.models:
            if name == "M1":
                continue
            parts = kernel_parts(library[name], terrain, x0, u, args.repeats, clock)
            for part, ns in parts.items():
                print(f"| {name} | {part} | {ns:.0f} |")
    print(flush=True)


if __name__ == "__main__":
    main()
