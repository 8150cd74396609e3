"""Replay ARS's plateau rule on the per-iteration logs of a rooms.py grid run with the rule
off, to choose its constants without rerunning the grid for each candidate.

    python benchmarks/plateau_replay.py OFF                      # a grid of candidates
    python benchmarks/plateau_replay.py OFF --window 80 --noise 2 --gain 0.2 --floor 0.5

For each candidate it reports which edges the rule would have cut (at which iteration, the
training success there and at the end) and, for the edges that passed the early-stop check,
how close the rule came to cutting them: the smallest optimistic gain over the run, as a
fraction of the failure rate left (the rule fires below ``gain``). Then the same rule on
synthetic success sequences: 60 Bernoulli rollouts per iteration around a slow rise
(0.955 -> 0.99 over 350 iterations, like 16-rooms blocked seed 3's edge 7-9) and flat
plateaus at 0.92 and 0.90. An edge that appears in several runs of a world and seed (the
same edge from the same start states) is counted once.
"""

from __future__ import annotations

import argparse
import json
import statistics as st
from pathlib import Path

import numpy as np

from dirl_cli.algos.ars import ARSConfig, _plateaued


def load_edges(off: Path) -> dict[tuple, list[dict]]:
    edges = {}
    for man in sorted(off.glob("runs/*/manifest.json")):
        run = man.parent
        world, seed = run.name.split("-phi")[0], run.name.rsplit("-s", 1)[1]
        for key, rec in json.loads(man.read_text())["edges"].items():
            k = (world, seed, key, tuple(rec["start_path"]))
            if k not in edges:
                lines = (run / rec["log"]).read_text().splitlines()
                edges[k] = [json.loads(line) for line in lines]
    return edges


def first_cut(rates: list[float], cfg: ARSConfig) -> int | None:
    return next((t for t in range(1, len(rates) + 1) if _plateaued(rates[:t], cfg)), None)


def ratio(rates: list[float], t: int, cfg: ARSConfig) -> float | None:
    """The optimistic gain over the two windows ending at iteration t, over 1 - m2."""
    w = cfg.plateau_window
    a, b = np.asarray(rates[t - 2 * w : t - w]), np.asarray(rates[t - w : t])
    m1, m2 = a.mean(), b.mean()
    if m2 < cfg.plateau_floor or m2 >= 1.0:
        return None
    se = np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / w)
    return float((m2 - m1 + cfg.plateau_noise * se) / (1.0 - m2))


def replay(edges: dict, cfg: ARSConfig, show: bool) -> None:
    w = cfg.plateau_window
    steps_off = steps_on = 0
    cuts, passed_cut, closest = [], [], []
    for k, rows in edges.items():
        rates = [r["success_rate"] for r in rows]
        n, its = len(rows), rows[-1]["iterations"]
        outcome = "gave up" if rows[-1].get("gave_up") else ("full" if n == its else "check")
        t = first_cut(rates, cfg)
        steps_off += rows[-1]["env_steps"]
        if t is not None and t < n:
            steps_on += rows[t - 1]["env_steps"]
            cuts.append((k, outcome, n, t, its, st.mean(rates[t - w : t]), st.mean(rates[-w:])))
            if outcome == "check":
                passed_cut.append(k)
        else:
            steps_on += rows[-1]["env_steps"]
        if outcome == "check":
            rs = [(r, t) for t in range(2 * w, n + 1) if (r := ratio(rates, t, cfg)) is not None]
            if rs:
                closest.append((min(rs), k, n))
    print(
        f"window {w} noise {cfg.plateau_noise} gain {cfg.plateau_gain} floor "
        f"{cfg.plateau_floor}: {len(cuts)} cut ({len(passed_cut)} of them later passed the "
        f"check), env steps {steps_off / 1e6:.2f} -> {steps_on / 1e6:.2f} M"
    )
    if not show:
        return
    for k, outcome, n, t, its, s_cut, s_end in cuts:
        print(
            f"  cut {k[0]} seed {k[1]} edge {k[2]}: off it {outcome} at {n}/{its}, cut at {t} "
            f"({t / its:.2f} of the budget), training success {s_cut:.3f} there, {s_end:.3f} "
            f"over its last {w} iterations off"
        )
    n_check = sum(1 for rows in edges.values() if len(rows) < rows[-1]["iterations"]
                  and not rows[-1].get("gave_up"))  # fmt: skip
    print(f"  {n_check} edges passed the check; {len(closest)} of them were ever tested "
          f"(two windows full, floor met):")  # fmt: skip
    for (r, t), k, n in sorted(closest):
        print(f"  {k[0]} seed {k[1]} edge {k[2]} (passed at {n}): smallest optimistic gain "
              f"{r:.3f} of its gap at iteration {t}, {r / cfg.plateau_gain:.2f} x gain")  # fmt: skip


def synthetic(cfg: ARSConfig, draws: int = 50) -> None:
    def noisy(levels, seed):
        return list(np.random.default_rng(seed).binomial(60, np.asarray(levels)) / 60)

    rise = np.linspace(0.955, 0.99, 350)
    cut_rise = sum(first_cut(noisy(rise, s), cfg) is not None for s in range(draws))
    out = [f"synthetic: slow rise cut in {cut_rise}/{draws} draws"]
    for level in (0.92, 0.90):
        ts = [first_cut(noisy([level] * 500, s), cfg) for s in range(draws)]
        ts = [t for t in ts if t is not None]
        med = f", median iteration {np.median(ts):.0f}" if ts else ""
        out.append(f"flat {level} cut in {len(ts)}/{draws}{med}")
    print("  " + "; ".join(out))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("off", type=Path, help="a rooms.py --out directory run with the rule off")
    ap.add_argument("--window", type=int, nargs="*", default=[40, 60, 80, 100])
    ap.add_argument("--noise", type=float, nargs="*", default=[2.0, 3.0])
    ap.add_argument("--gain", type=float, nargs="*", default=[0.1, 0.2, 0.3])
    ap.add_argument("--floor", type=float, nargs="*", default=[0.5])
    args = ap.parse_args()
    edges = load_edges(args.off)
    print(f"{len(edges)} distinct edges")
    show = all(len(v) == 1 for v in (args.window, args.noise, args.gain, args.floor))
    for w in args.window:
        for z in args.noise:
            for g in args.gain:
                for f in args.floor:
                    cfg = ARSConfig(plateau_window=w, plateau_noise=z, plateau_gain=g,
                                    plateau_floor=f)  # fmt: skip
                    replay(edges, cfg, show)
                    synthetic(cfg)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
