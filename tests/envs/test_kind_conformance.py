"""Every env kind in ``ENV_KINDS`` keeps the same promises, so a new kind gets this test for
free (the toy kind of ``toy_world.py``, registered by one entry, is one).

For each kind, on a tiny task of its own (:data:`CASES`; a kind without a case fails): every
world ability its entry declares is the protocol's (:mod:`dirl_cli.envs.abilities`) and
behaves as the protocol says, and one it does not declare is None; the simulator's
abilities are what its members say; ``dirl check``, ``dirl train`` and ``dirl eval`` run
the task; and every field its definition declares as naming code makes a run of it
untrusted (``--trust-code``), while a kind that declares none opens without it. Fetch runs
where its extra is installed.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.core.codefields import code_fields
from dirl_cli.core.errors import UntrustedCodeError
from dirl_cli.core.extras import missing
from dirl_cli.envs import abilities
from dirl_cli.envs.registry import ENV_KINDS
from dirl_cli.graph import Always
from dirl_cli.run.integrity import code_it_runs, code_modules, require_trust
from dirl_cli.spec.ast import atoms
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task
from tests.conftest import cli
from tests.envs import toy_world

ROOT = Path(__file__).resolve().parents[2]
TOY = toy_world.KIND

CASES = {
    "rooms": {"env": ROOT / "envs" / "rooms9.yaml", "spec": "reach(1, 0)",
              "train": "{episodes_per_edge: 600, estimate_episodes: 20}"},
    "gymnasium": {"env": ROOT / "envs" / "pointmass.yaml", "spec": "near(2, 0)",
                  "train": "{episodes_per_edge: 300, estimate_episodes: 20, steps_per_edge: 30}"},
    "fetch": {"env": ROOT / "envs" / "fetch.yaml", "spec": "NearObj | !NearObj",
              "train": "{algo: td3, episodes_per_edge: 4, steps_per_edge: 5, estimate_episodes: 8,"
                       " td3: {learning_starts: 10, batch_size: 16, hidden: [16, 16],"
                       " train_every: 5, gradient_steps: 5}}"},
    TOY: {"env": "toy.yaml", "spec": "near(3, 0.5)", "train": "{}"},
}  # fmt: skip
"""A tiny task per kind: its env file (relative: written by the test), spec and settings."""
TOY_ENV = "kind: toy\nname: toy\nsize: 6\n"


@pytest.fixture(scope="module", autouse=True)
def toy_registered():
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(ENV_KINDS, TOY, toy_world.ENTRY)  # the one registry entry
        yield


def _installed(kind: str) -> None:
    extra = ENV_KINDS[kind].extra
    if extra is not None and missing(*extra[1]):
        pytest.skip(f"the `{extra[0]}` extra is not installed")


@pytest.fixture
def task_file(request, tmp_path) -> Path:
    kind = request.param
    _installed(kind)
    case = CASES[kind]
    env = Path(case["env"])
    if not env.is_absolute():
        env = tmp_path / env
        env.write_text(TOY_ENV)
    f = tmp_path / "task.yaml"
    f.write_text(
        f"name: tiny-{kind}\nenv: {env}\nspec: {case['spec']}\ntrain: {case['train']}\n"
        "eval: {episodes: 10, horizon: 40}\n"
    )
    return f


KINDS = [*ENV_KINDS, TOY]


def test_every_kind_has_a_tiny_task():
    assert set(ENV_KINDS) | {TOY} == set(CASES), "add a case for each new kind to CASES"


def test_declared_abilities_are_world_abilities():
    names = {a.__name__ for a in abilities.WORLD_ABILITIES}
    for kind, entry in [*ENV_KINDS.items(), (TOY, toy_world.ENTRY)]:
        assert set(entry.abilities) <= names, f"{kind}: {set(entry.abilities) - names}"


def _probe(bound, n: int = 64) -> np.ndarray:
    sim = bound.sim
    s = sim.initial_states(n, np.random.default_rng(0))
    return np.asarray(sim.reset(s))


def _check_route_length(impl, target, safe, starts, horizon: int) -> None:
    steps = impl.route_steps(target, safe, starts)
    if steps is not None:  # the tiny task's target has a route, so no reason is given
        steps = np.asarray(steps, dtype=np.float64)
        assert steps.shape == (len(starts),) and np.isfinite(steps).any() and (steps >= 0).all()
        assert impl.why_unreachable(target, safe, starts) == ""
        way = impl.waypoints(target, safe, starts, horizon)
        assert way is None or all(isinstance(w, str) for w in way)


def _check_region_sampling(impl, sim) -> None:
    rng = np.random.default_rng(1)
    drawn = impl.uniform_states(100, rng)
    assert drawn.shape == (100, sim.state_dim)
    assert np.asarray(impl.in_start(sim.initial_states(50, rng))).all()
    valid = abilities.get(sim, abilities.StateValidity)
    if valid is not None:  # the box holds every state, so some draws are in the world
        assert np.asarray(valid.states_valid(drawn)).any()


def _check_time_scale(impl, kind: str) -> None:
    steps = impl.steps_per_edge()
    assert isinstance(steps, int) and steps > 0
    assert isinstance(impl.describe(), str) and impl.describe()
    measured = ENV_KINDS[kind].train.get("steps_per_edge")
    if measured is not None:
        assert steps == measured, "the time scale is the kind's measured default"


def _check_region_states(name: str, impl, bound, edge) -> None:
    if name == "RegionSampling":
        _check_region_sampling(impl, bound.sim)
        return
    region = bound.pred_fn(bound.graph.target(edge))
    pts = impl.region_starts(region, 16)
    if pts is not None:  # observation rows inside the region, at most as many as asked
        assert 0 < len(pts) <= 16 and (np.asarray(region(pts)) > 0).all()


def _check_atom_scales(impl, bound, edge) -> None:
    sim = bound.sim
    seen, steps = impl.scale_rollouts(sim, 5, np.random.default_rng(0))
    assert seen.ndim == 2 and seen.shape[1] == sim.obs_dim and len(seen) > 0
    assert 0 < steps <= 5 * 64, "a few rollouts of at most 5 steps"
    for a in atoms(bound.graph.target(edge)):  # every atom has a value on every row
        assert np.asarray(bound.fns[a](seen)).shape == (len(seen),)
    again, more = impl.scale_rollouts(sim, 5, np.random.default_rng(0))
    assert more == steps and np.array_equal(again, seen), "one stream, the same rows"


def _check_ability(name: str, impl, bound, tmp_path: Path) -> None:
    """``impl`` behaves as the protocol ``name`` promises, on ``bound``'s task."""
    graph = bound.graph
    edge = graph.edges[0]
    target = bound.pred_fn(graph.target(edge))
    s = edge.safety
    safe = bound.pred_fn(s.pred if isinstance(s, Always) else s.first)
    sim = bound.sim
    obs = _probe(bound)
    starts = sim.get_states()
    if name == "RouteShaping":
        shaped = impl.route_reward(target, safe)
        if shaped is not None:  # the target's value inside, never above it outside
            t, r = np.asarray(target(obs)), np.asarray(shaped(obs))
            assert r.shape == t.shape
            assert np.allclose(r[t > 0], t[t > 0]) and (r <= t + 1e-9).all()
    elif name == "Reachability":
        ok = np.asarray(impl.reachable(target, safe, starts, bound.task.train.steps_per_edge))
        assert ok.shape == (len(starts),) and ok.dtype == bool
        assert ok.any(), "the tiny task's target is reachable"
        never = np.asarray(impl.reachable(target, safe, starts, 0))
        assert never.shape == (len(starts),)
    elif name == "RouteLength":
        _check_route_length(impl, target, safe, starts, bound.task.train.steps_per_edge)
    elif name in ("RegionPoints", "RegionSampling"):
        _check_region_states(name, impl, bound, edge)
    elif name == "RegionEmptiness":
        region = graph.target(edge)
        assert impl.region_empty(region, bound.pred_fn(region)) in (False, None)
    elif name == "EmptinessReason":
        region = graph.target(edge)
        assert impl.why_empty(region, bound.pred_fn(region)) is None  # some state satisfies it
    elif name == "TextMap":
        for text in (impl.text_map(), impl.text_map(bound.task, graph)):
            assert isinstance(text, str) and text.strip()
        assert isinstance(impl.legend(bound.task, graph, {"u1": "x"}), str)
    elif name == "WorldPicture":
        pytest.importorskip("matplotlib")
        out = impl.draw(tmp_path / "world.png", "title", bound.task, graph)
        assert Path(out).stat().st_size > 0
    elif name == "TimeScale":
        _check_time_scale(impl, bound.task.env.kind)
    elif name == "AtomScales":
        _check_atom_scales(impl, bound, edge)
    elif name == "ValueBound":
        b = impl.atom_bound()
        assert b > 0 and (np.abs(np.asarray(target(obs))) <= b).all()
    elif name == "EdgeAdvice":
        t = np.asarray(target(obs), dtype=np.float64)
        k = int(np.argmax(t))
        assert isinstance(impl.closest(float(t[k]), obs[k], obs), str)
        lines = impl.advice(bound, edge, starts)
        assert isinstance(lines, list) and all(isinstance(x, str) for x in lines)
    else:
        raise AssertionError(f"no conformance check for ability {name}: add one")


@pytest.mark.parametrize("task_file", KINDS, indirect=True)
def test_declared_abilities_behave_to_their_protocols(task_file, tmp_path):
    task = load_task(task_file)
    bound = bind_task(task)
    declared = ENV_KINDS[task.env.kind].abilities
    for proto in abilities.WORLD_ABILITIES:
        impl = abilities.get(bound, proto)
        if proto.__name__ not in declared:
            assert impl is None, f"{proto.__name__} is not declared, yet given"
            continue
        # the same from the task config and the definition as from the bound task
        assert (abilities.get(task, proto) is None) == (impl is None)
        assert (abilities.get(task.env, proto) is None) == (impl is None)
        if impl is not None:
            assert isinstance(impl, proto)
            _check_ability(proto.__name__, impl, bound, tmp_path)


@pytest.mark.parametrize("task_file", KINDS, indirect=True)
def test_simulator_abilities_are_its_members(task_file):
    sim = bind_task(load_task(task_file)).sim
    members = {
        abilities.StateValidity: "states_valid", abilities.StateOrigins: "origins",
        abilities.ObservedStates: "states_observed", abilities.ObservationNames: "obs_names",
        abilities.ObservationBounds: "obs_bounds",
        abilities.DiscreteActions: "discrete", abilities.PolicyHead: "policy_head",
        abilities.PreferredBatch: "preferred_batch", abilities.ArrayRows: "array_rows",
    }  # fmt: skip
    assert set(members) == set(abilities.SIM_ABILITIES)
    for proto, member in members.items():
        got = abilities.get(sim, proto)
        assert got is (sim if hasattr(sim, member) else None), member
    valid = abilities.get(sim, abilities.StateValidity)
    if valid is not None:
        starts = sim.initial_states(20, np.random.default_rng(0))
        assert np.asarray(valid.states_valid(starts)).all()


@pytest.mark.parametrize("task_file", KINDS, indirect=True)
def test_check_train_eval_of_a_tiny_task(task_file, tmp_path, capsys):
    run = tmp_path / "run"
    code, out, err = cli(capsys, "check", task_file)
    assert code == 0, err
    code, out, err = cli(capsys, "train", task_file, "--out", run, "--no-store", "--quiet")
    assert code == 0, err
    trust = ["--trust-code"] if code_it_runs(load_task(task_file).env) else []
    code, out, err = cli(capsys, "eval", run, "--episodes", "5", *trust)
    assert code == 0, err
    assert "success" in out


@pytest.mark.parametrize("task_file", KINDS, indirect=True)
def test_every_declared_code_field_needs_trust(task_file, tmp_path):
    env = load_task(task_file).env
    fields = code_fields(type(env))
    if not fields:
        assert code_it_runs(env) is None and not code_modules(env)
        require_trust(env, tmp_path, trust_code=False)  # opens without --trust-code
    for name, what in fields.items():
        mod = f"dirl_marker_{name}"
        value = f"{mod}:Env-v0" if what == "id" else f"{mod}:Thing"
        old = getattr(env, name)
        bad = dataclasses.replace(
            env, **{name: [value] if isinstance(old, list | tuple) else value}
        )
        assert mod in code_modules(bad), name
        with pytest.raises(UntrustedCodeError, match="pass --trust-code"):
            require_trust(bad, tmp_path, trust_code=False)
        require_trust(bad, tmp_path, trust_code=True)
