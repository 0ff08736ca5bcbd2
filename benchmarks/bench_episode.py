"""Where an episode's time goes, and what the first episode of a process costs extra.

Run: ``python benchmarks/bench_episode.py [--env-id ADOOffroad-v0] [--action 2]
[--max-seconds 8] [--seed 0] [--threads 1]``. In one fresh process:

1. **First and second episode.** ``gym.make`` and a first episode of the fixed ``--action``
   (default 2, M3) from ``--seed``, then a second episode of the same env and seed: wall
   seconds of each, from the make (first) or the reset (second) to the last step. Their
   difference is what a fresh process costs a user on top (imports are not in it: they
   are done before the clock starts).
2. **The second episode by component**, on the CPU clock of the process (with one torch
   thread, the work of each part without the waits for a core): each part's own time
   (time inside its calls minus the parts it calls), its share of the episode, calls and
   ms per call. The parts: the planner's rollouts per model, its cost, sampling, update
   and the rest of ``MPPI.plan``; ADO's counterfactual replays (their own rollouts
   included); the camera render; perception; physics; the rest of ``env.step``.
3. **What a faster rollout can buy.** For each model with a head, the head's GEMM chain at
   the planner's K x H (``bench_fused.gemm_chain``: its layer products, the arithmetic a
   rollout cannot avoid), timed in the same process, times the planner's rollout calls:
   the episode's CPU seconds if every planner rollout cost only its GEMMs, and the
   speed-up that would be (Amdahl's bound on rollout work alone).

The rollouts follow ``ADO_GYM_FAST_ROLLOUTS`` as the env does (set it to time the fused
path). The env charges the robot each model's latency from its profile, not this CPU's,
so the episode is the same whatever the machine's load.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict

import torch

#: (label, module, class, method) of every timed part but the models' rollouts.
PARTS = (
    ("MPPI plan (rest)", "ado_gym.planning.mppi", "MPPI", "plan"),
    ("MPPI sampling", "ado_gym.planning.mppi", "MPPI", "sample_controls"),
    ("MPPI update", "ado_gym.planning.mppi", "MPPI", "_update"),  # what plan calls
    ("MPPI cost", "ado_gym.planning.costs", "PathCost", "__call__"),
    (
        "ADO replays",
        "ado_gym.orchestration.counterfactual",
        "CounterfactualReplay",
        "evaluate_many",
    ),
    ("camera render", "ado_gym.sim.camera", "Camera", "capture"),
    ("perception", "ado_gym.perception.pipeline", "Perception", "update"),
    ("perception", "ado_gym.perception.pipeline", "PrivilegedPerception", "update"),
    ("physics", "ado_gym.sim.world", "World", "simulate"),
    ("env step (rest)", "ado_gym.envs.ado_offroad", "ADOOffroadEnv", "step"),
)


class Timers:
    """Own CPU seconds per label: a stack of open calls, each charged its time minus that
    of the timed calls inside it."""

    def __init__(self) -> None:
        self.own = defaultdict(float)
        self.calls = defaultdict(int)
        self.stack: list[list] = []  # [label, start, children seconds]
        self.on = False

    def wrap(self, label_of, fn):
        def timed(*args, **kwargs):
            if not self.on:
                return fn(*args, **kwargs)
            label = label_of(args, self.stack)
            self.stack.append([label, time.process_time(), 0.0])
            try:
                return fn(*args, **kwargs)
            finally:
                name, start, children = self.stack.pop()
                spent = time.process_time() - start
                self.own[name] += spent - children
                self.calls[name] += 1
                if self.stack:
                    self.stack[-1][2] += spent

        return timed


def install(timers: Timers, library) -> None:
    """Wrap every part of ``PARTS`` and every library model's ``rollout`` (charged to the
    planner, or to ADO's replays when called inside them)."""
    import importlib

    for label, module, cls, method in PARTS:
        owner = getattr(importlib.import_module(module), cls)
        fn = getattr(owner, method)
        setattr(owner, method, timers.wrap(lambda a, s, label=label: label, fn))

    def rollout_label(args, stack):
        model = args[0]
        inside_replay = any(frame[0] == "ADO replays" for frame in stack)
        return f"rollout {model.name} ({'replay' if inside_replay else 'planner'})"

    for cls in {type(m) for m in library}:
        cls.rollout = timers.wrap(rollout_label, cls.rollout)


def run_episode(env, action: int, seed: int) -> tuple[int, str]:
    """One episode of the fixed ``action``: (decisions, outcome)."""
    from bench_fused import drive

    decisions, _, outcome = drive(env, action, seed)
    return decisions, outcome


def gemm_ms(library, k: int, h: int, repeats: int = 15) -> dict[str, float]:
    """Median ms (CPU clock) of each headed model's GEMM chain at k x h."""
    from bench_fused import gemm_chain

    out = {}
    with torch.inference_mode():
        for model in library:
            chain = gemm_chain(model, k, h)
            if chain is None:
                continue
            chain()
            times = []
            for _ in range(repeats):
                start = time.process_time()
                chain()
                times.append(1000 * (time.process_time() - start))
            out[model.name] = statistics.median(times)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="ADOOffroad-v0")
    parser.add_argument("--action", type=int, default=2, help="fixed model index (2 = M3)")
    parser.add_argument("--max-seconds", type=float, default=8.0, help="episode cap, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    args = parser.parse_args()
    if args.max_seconds <= 0 or args.threads < 1:
        parser.error("--max-seconds must be > 0 and --threads >= 1")
    torch.set_num_threads(args.threads)
    import gymnasium as gym

    import ado_gym  # noqa: F401 - registers the ids
    from ado_gym import numerics
    from ado_gym.dynamics.library import load_library

    timers = Timers()
    library = load_library()
    install(timers, library)

    start = time.perf_counter()
    env = gym.make(args.env_id, max_seconds=args.max_seconds)
    first = run_episode(env, args.action, args.seed)
    first_s = time.perf_counter() - start
    timers.on = True
    cpu0, start = time.process_time(), time.perf_counter()
    second = run_episode(env, args.action, args.seed)
    second_s, cpu_s = time.perf_counter() - start, time.process_time() - cpu0
    timers.on = False
    planner = env.unwrapped._loop.planner.config  # the MPPI of the episode just run
    env.close()

    print(
        f"{args.env_id}, action {args.action}, seed {args.seed}, episodes capped at "
        f"{args.max_seconds:g} s; torch {torch.__version__}, {args.threads} thread(s), "
        f"fused rollouts {'on' if numerics.FAST_ROLLOUTS else 'off'}\n"
    )
    print("| episode | wall s | decisions | outcome |\n|---|---:|---:|---|")
    print(f"| first (make + episode) | {first_s:.1f} | {first[0]} | {first[1]} |")
    print(f"| second (reset + episode) | {second_s:.1f} | {second[0]} | {second[1]} |")
    print(f"\nfirst-episode penalty: {first_s - second_s:+.1f} s\n")

    print(f"Second episode: {cpu_s:.1f} CPU s\n")
    print("| part | CPU s | share | calls | ms per call |\n|---|---:|---:|---:|---:|")
    for label, own in sorted(timers.own.items(), key=lambda kv: -kv[1]):
        calls = timers.calls[label]
        print(
            f"| {label} | {own:.2f} | {100 * own / cpu_s:.1f} % | {calls} | "
            f"{1000 * own / calls:.2f} |"
        )
    untimed = cpu_s - sum(timers.own.values())
    share = 100 * untimed / cpu_s
    print(f"| reset, and the loop outside env.step | {untimed:.2f} | {share:.1f} % | - | - |")
    # A part never called means the code moved away from ``PARTS`` (a renamed method):
    # say so rather than print a table that silently leaves it out.
    idle = sorted({label for label, *_ in PARTS} - set(timers.calls))
    if idle:
        print(f"\nnot called in this episode: {', '.join(idle)}")

    gemms = gemm_ms(library, planner.samples, planner.horizon)
    print(f"\nPlanner rollouts against their GEMM chains ({planner.samples} x {planner.horizon})\n")
    print("| model | planner rollouts | rollout ms | GEMM-chain ms | rollout / GEMMs |")
    print("|---|---:|---:|---:|---:|")
    saved = 0.0
    for model in library:
        label = f"rollout {model.name} (planner)"
        calls = timers.calls.get(label, 0)
        if not calls:
            continue
        ms = 1000 * timers.own[label] / calls
        if model.name in gemms:
            saved += timers.own[label] - calls * gemms[model.name] / 1000
            print(f"| {model.name} | {calls} | {ms:.2f} | {gemms[model.name]:.2f} | "
                  f"{ms / gemms[model.name]:.2f} |")  # fmt: skip
        else:
            print(f"| {model.name} | {calls} | {ms:.2f} | - | - |")
    rollouts = sum(v for k, v in timers.own.items() if k.endswith("(planner)"))
    print(
        f"\nIf every planner rollout of a headed model cost its GEMM chain: "
        f"{cpu_s - saved:.1f} CPU s, {cpu_s / (cpu_s - saved):.2f}x faster; if the planner's "
        f"rollouts cost nothing: {cpu_s / (cpu_s - rollouts):.2f}x."
    )


if __name__ == "__main__":
    main()
