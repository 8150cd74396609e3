"""Train TD3 on the first Fetch edge and time it (paper, "Case Study: Fetch").

The edge is the first one of PickAndPlace: from the env's initial distribution to
``NearObj`` (gripper open, 6.5 cm above the block), 40-step episodes, no safety
constraint. Prints the success rate of the final policy on fresh rollouts, the env
steps, the wall time, the gradient steps per second and where the time went (MuJoCo
stepping and the edge monitor vs torch updates).

    python benchmarks/fetch_td3.py --episodes 500
    python benchmarks/fetch_td3.py --collect-only      # simulator and collection steps/s
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dirl_cli.algos.td3 import TD3Config, learn
from dirl_cli.envs.defs import FetchEnvDef
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv, roll_out
from dirl_cli.envs.fetch import FetchSim
from dirl_cli.predicates.fetch import REGISTRY


def first_edge(sim: FetchSim, envdef: FetchEnvDef, rng: np.random.Generator, pool: int = 1000):
    """The edge u0 -> NearObj of PickAndPlace."""
    return EdgeTask(
        sim=sim,
        start_states=sim.initial_states(pool, rng),
        target=REGISTRY.get("NearObj").bind((), envdef),
        safe_first=lambda obs: np.full(len(obs), np.inf),  # `true`: no constraint
        safe_second=None,
        horizon=40,
        needs_step=False,
        name="u0->NearObj",
    )


def success_rate(task: EdgeTask, policy, rollouts: int, rng: np.random.Generator) -> float:
    wins, tried, _ = roll_out(task, policy, rollouts, rng)
    return wins / tried


def collect_only(task: EdgeTask, rng: np.random.Generator, steps: int = 4000) -> None:
    """Env steps/s of edge episodes with a torch actor in the loop (no training)."""
    import torch

    from dirl_cli.algos.nets import init_mlp, to_torch_module

    torch.set_num_threads(1)
    actor = to_torch_module(init_mlp(31, 4, (256, 256), -np.ones(4), np.ones(4), rng))
    for n in (1, 2, 4, 8, 16):
        env, done_steps, t0, t_sim = EdgeVecEnv(task, n), 0, time.perf_counter(), 0.0
        while done_steps < steps:
            obs = env.reset(rng)
            while not env.done.all():
                with torch.no_grad():
                    a = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
                a = np.clip(a + rng.normal(0, 0.15, a.shape), -1, 1)
                before = env.steps_taken
                t1 = time.perf_counter()
                obs, *_ = env.step(a)
                t_sim += time.perf_counter() - t1
                done_steps += env.steps_taken - before
        wall = time.perf_counter() - t0
        print(
            f"n_envs={n:2d}: {done_steps / wall:7.0f} env steps/s "
            f"({1e3 * t_sim / done_steps:.3f} ms/step in EdgeVecEnv.step, "
            f"{1e3 * (wall - t_sim) / done_steps:.3f} ms/step actor + bookkeeping)"
        )


def sim_speed(sim: FetchSim, rng: np.random.Generator, steps: int = 3000) -> None:
    """Raw simulator steps/s: FetchSim.step for a few batch sizes, and gymnasium's env.step."""
    import resource

    for n in (1, 8, 64):
        sim.reset(sim.initial_states(n, rng))
        t0 = time.perf_counter()
        for _ in range(max(1, steps // n)):
            sim.step(rng.uniform(-1, 1, size=(n, 4)))
        rate = n * max(1, steps // n) / (time.perf_counter() - t0)
        print(f"FetchSim.step, {n:2d} copies: {rate:7.0f} steps/s")
    env = sim.env
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, size=4))
    print(f"gymnasium env.step:       {steps / (time.perf_counter() - t0):7.0f} steps/s")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {rss:.0f} MB after 64 copies")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=500, help="training episodes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-envs", type=int, default=TD3Config.n_envs, help="parallel episodes")
    ap.add_argument("--eval", type=int, default=200, help="fresh rollouts for the success rate")
    ap.add_argument("--torch-threads", type=int, default=TD3Config.torch_threads)
    ap.add_argument("--collect-only", action="store_true", help="time collection, no training")
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    envdef = FetchEnvDef()
    sim = FetchSim(envdef)
    task = first_edge(sim, envdef, rng)
    if args.collect_only:
        sim_speed(sim, rng)
        collect_only(task, rng)
        return

    cfg = TD3Config(n_envs=args.n_envs, torch_threads=args.torch_threads)
    t0 = time.perf_counter()

    def progress(info: dict) -> None:
        if info["iteration"] % 100 < args.n_envs:
            print(
                f"  episodes {info['iteration']:5d}  env steps {info['env_steps']:7d}  "
                f"success(last 100) {info['success_rate']:.2f}  wall {info['wall_s']:7.1f} s",
                flush=True,
            )

    res = learn(task, cfg, rng, callback=progress, episodes=args.episodes)
    wall = time.perf_counter() - t0
    last = res.log[-1]
    p = success_rate(task, res.policy, args.eval, np.random.default_rng(args.seed + 1))
    sim_s, train_s = last["sim_s"], last["train_s"]
    print(
        f"episodes            {args.episodes} (n_envs {args.n_envs}, seed {args.seed}, "
        f"torch threads {args.torch_threads})"
    )
    print(f"success             {p:.3f} on {args.eval} fresh rollouts")
    print(f"env steps           {res.env_steps}")
    print(f"gradient steps      {last['gradient_steps']}")
    print(f"wall                {wall:.1f} s")
    print(f"gradient steps/s    {last['gradient_steps'] / max(train_s, 1e-9):.1f} (during updates)")
    print(
        f"time split          torch updates {train_s:.1f} s ({100 * train_s / wall:.0f} %), "
        f"EdgeVecEnv.step (MuJoCo + monitor) {sim_s:.1f} s ({100 * sim_s / wall:.0f} %), "
        f"rest (actor forward, buffer, bookkeeping) {wall - train_s - sim_s:.1f} s"
    )


if __name__ == "__main__":
    main()
