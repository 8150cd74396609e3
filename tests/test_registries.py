"""The learner and method registries, and the one range-check mechanism of config classes."""

from __future__ import annotations

import dataclasses
from typing import Annotated

import numpy as np
import pytest

from dirl_cli.algos import LEARNERS, learner
from dirl_cli.cli import app
from dirl_cli.core.errors import ConfigError, DirlError
from dirl_cli.files.dataclass_yaml import NotAbove, Range, WeightsFit, fill_checked
from dirl_cli.files.dataclass_yaml import field_problems as problems
from dirl_cli.files.yamlio import load_yaml
from dirl_cli.lifecycle.train import override
from dirl_cli.methods import METHODS, method
from dirl_cli.methods.base import Method
from dirl_cli.task.config import load_task

TASK = "env: rooms9\nspec: reach(1, 0)\n"


def write(tmp_path, text):
    (tmp_path / "envs").mkdir(exist_ok=True)
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    (tmp_path / "envs" / "rooms9.yaml").write_text((root / "envs" / "rooms9.yaml").read_text())
    p = tmp_path / "t.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_every_learner_loads_and_its_defaults_pass_their_checks(name):
    entry = learner(name)
    assert callable(entry.learn_fn())
    assert problems(entry.config_class()()) == []


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_satisfies_the_protocol(name):
    m = method(name)
    assert m.name == name
    for attr in ("check", "train", "verify", "load_policy", "path_policies"):  # the Method seam
        proto = getattr(Method, attr).__code__.co_varnames[
            : getattr(Method, attr).__code__.co_argcount
        ]
        impl = getattr(type(m), attr).__code__
        assert impl.co_varnames[: impl.co_argcount] == proto, attr


def test_unknown_names_suggest():
    with pytest.raises(ConfigError, match="did you mean `ars`"):
        learner("arss")
    with pytest.raises(ConfigError, match="did you mean `dirl`"):
        method("dril")


def test_task_file_method_and_learner_sections(tmp_path):
    t = load_task(write(tmp_path, TASK + "train: {method: dirl, ars: {directions: 8, top: 4}}\n"))
    assert t.train.method == "dirl" and t.learner.directions == 8
    assert t.resolved()["train"]["ars"]["directions"] == 8
    with pytest.raises(ConfigError, match="unknown method `dril`; did you mean `dirl`"):
        load_task(write(tmp_path, TASK + "train: {method: dril}\n"))
    with pytest.raises(ConfigError, match=r"`top` \(9\) cannot exceed `directions` \(8\)"):
        load_task(write(tmp_path, TASK + "train: {ars: {directions: 8, top: 9}}\n"))
    with pytest.raises(ConfigError, match=r"`tau` must be in \(0, 1\]"):
        load_task(write(tmp_path, TASK + "train: {algo: td3, td3: {tau: 0}}\n"))
    with pytest.raises(ConfigError, match="`steps_per_edge` must be at least 1"):
        load_task(write(tmp_path, TASK + "train: {steps_per_edge: 0}\n"))
    with pytest.raises(ConfigError, match="`horizon` must be at least 1"):
        load_task(write(tmp_path, TASK + "eval: {horizon: 0}\n"))
    with pytest.raises(ConfigError, match=r"not `train\.ars\.episodes`"):
        load_task(write(tmp_path, TASK + "train: {ars: {episodes: 5}}\n"))


def test_declared_ranges_are_checked_in_one_place():
    from dirl_cli.algos.ars import ARSConfig

    bad = dataclasses.replace(ARSConfig(), noise=0.0, stop_success=1.5, check_every=0)
    assert [f for f, _ in problems(bad)] == ["noise", "stop_success", "check_every"]
    assert problems(dataclasses.replace(ARSConfig(), stop_success=None)) == []


@dataclasses.dataclass
class Toy:
    most: int = 4
    least: Annotated[int, NotAbove("most")] = 2
    width: Annotated[tuple[int, ...], WeightsFit(1, 8, "for a toy", ("most",))] = (8,)


def test_bounds_between_fields_are_declared_beside_the_fields(tmp_path):
    """A bound another field takes part in is a mark on the field's type, like a range: no
    learner or method defines a check method of its own, and a new config class gets the
    mark's check from YAML (located at the field) and in Python alike."""
    for name in LEARNERS:
        assert not hasattr(learner(name).config_class(), "cross_problems"), name

    assert problems(Toy()) == []
    assert [f for f, _ in problems(Toy(most=1))] == ["least"]
    huge = Toy(width=(40_000, 40_000))
    assert [f for f, _ in problems(huge)] == ["width"]
    assert "with 4 most needs" in problems(huge)[0][1]
    path = tmp_path / "toy.yaml"
    path.write_text("toy:\n  most: 3\n  least: 5\n")
    loc = load_yaml(path)
    with pytest.raises(ConfigError, match=r"`least` \(5\) cannot exceed `most` \(3\)") as e:
        fill_checked(Toy, loc.data["toy"], loc, ("toy",))
    assert "toy.yaml:3:10" in str(e.value)


def test_method_override(tmp_path):
    t = load_task(write(tmp_path, TASK))
    assert override(t, method="dirl").train.method == "dirl"
    with pytest.raises(DirlError, match="unknown method `spectr`"):
        override(t, method="spectr")


def test_cli_unknown_method_is_one_line(tmp_path, capsys):
    p = write(tmp_path, TASK)
    with pytest.raises(SystemExit) as e:
        app(["train", str(p), "--method", "dril", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert e.value.code == 1 and "did you mean `dirl`" in err and "Traceback" not in err


@dataclasses.dataclass
class ToyConfig:
    """A method's settings, as a new method would declare them."""

    rounds: Annotated[int, Range(1, 1000)] = 3


class StandStill:
    """A RolloutPolicy that never moves and never finishes."""

    def reset(self, obs):
        self.finished = np.zeros(len(obs), dtype=bool)
        self.progress = np.zeros(len(obs), dtype=np.int64)
        self.seen = 1

    def act(self, obs):
        return np.zeros((len(obs), 2))

    def observe(self, obs, stepped):
        self.seen += 1


def test_a_new_method_is_one_registry_line(tmp_path, monkeypatch):
    from dirl_cli.methods import MethodEntry

    monkeypatch.setitem(
        METHODS, "toy", MethodEntry(__name__ + ":StandStill", __name__ + ":ToyConfig", "toy")
    )
    t = load_task(write(tmp_path, TASK + "train: {method: toy, toy: {rounds: 5}}\n"))
    assert t.method_config == ToyConfig(rounds=5) and t.resolved()["train"]["toy"] == {"rounds": 5}
    with pytest.raises(ConfigError, match="`rounds` must be at least 1") as e:
        load_task(write(tmp_path, TASK + "train:\n  method: toy\n  toy: {rounds: 0}\n"))
    assert e.value.line == 5  # located at the method's own section


def test_eval_rolls_any_rollout_policy(tmp_path):
    from dirl_cli.lifecycle.evaluate import LoadedRun, evaluate
    from dirl_cli.lifecycle.train import new_manifest
    from dirl_cli.task.bind import bind_task

    task = load_task(write(tmp_path, TASK))
    bound = bind_task(task)
    run = LoadedRun(tmp_path, new_manifest(task, bound.graph), bound, StandStill())
    res = evaluate(run, 20, seed=0, horizon=7, keep=True)
    assert run.policy.seen == 8  # reset + one observation per step
    assert res.successes == 0 and (res.lengths == 7).all()  # standing in room (0, 0)
    assert np.allclose(res.trajectories[:, 0], res.trajectories[:, -1])
    run.close()


def test_a_methods_settings_import_no_binding_layer():
    """``config.load_task`` loads a method's config class: importing it must not import
    the binding layer (bind -> config would be an import cycle hidden by the entry point)."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom dirl_cli.core.registry import METHODS\n"
        "for name, e in METHODS.items():\n"
        "    e.config_class()\n"
        "    bad = [m for m in ('dirl_cli.task.bind', 'dirl_cli.task.config', 'dirl_cli.lifecycle.train') if m in sys.modules]\n"
        "    print(name, ','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert [line.split(" ")[1:] for line in out.stdout.splitlines()] == [[""]] * len(METHODS)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_entry_declares_valid_plain_data(name):
    from dirl_cli.core.registry import BUDGETS
    from dirl_cli.run import layout

    e = METHODS[name]
    assert e.folders and set(e.folders) <= set(layout.FOLDERS)
    assert e.budget in (*BUDGETS, None)
    assert e.export in ("path", "network", None)
    assert (e.export is None) == bool(e.no_export) and "\n" not in e.no_export
    assert e.colour and [m for m, o in METHODS.items() if o.colour == e.colour] == [name]


def test_a_learners_arithmetic_is_in_its_edge_keys_not_its_streams(tmp_path, monkeypatch):
    """An edge store keyed by a learner's settings alone would hand back edges that the
    learner, its arithmetic since changed, now learns differently (TD3 written out,
    issue 30); the random streams stay, so a result measured with them still stands."""
    import dataclasses

    from dirl_cli.core.registry import LEARNERS
    from dirl_cli.methods.edges import edge_key
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.config import load_task

    f = tmp_path / "t.yaml"
    f.write_text("env: rooms9\nspec: reach(1, 0)\ntrain: {algo: td3}\n")
    b = bind_task(load_task(f))
    edge = b.graph.outgoing(b.graph.initial)[0]
    now = edge_key(b, edge, [], "w")
    assert LEARNERS["td3"].arithmetic >= 1 and now.inputs["learner"]["arithmetic"] >= 1
    monkeypatch.setitem(LEARNERS, "td3", dataclasses.replace(LEARNERS["td3"], arithmetic=0))
    before = edge_key(b, edge, [], "w")
    assert before.key != now.key and before.stream == now.stream
    assert LEARNERS["ars"].arithmetic == 0  # every ARS edge keeps its key


def test_settings_that_do_nothing_stay_out_of_edge_keys(tmp_path):
    """TD3's early-stop fields, off by default, leave every TD3 edge's key and streams as
    they were before the fields existed (the key below is a rooms edge's at commit cdb7547);
    switched on, they are inputs of the key and the streams."""
    from dirl_cli.algos.td3 import TD3Config
    from dirl_cli.files.dataclass_yaml import key_plain, to_plain
    from dirl_cli.methods.edges import edge_key
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.config import load_task

    checks = ("stop_success", "check_every", "check_trigger", "check_episodes", "stall_checks",
              "giveup_window", "giveup_gain")  # fmt: skip
    plain = to_plain(TD3Config())
    assert key_plain(TD3Config()) == {k: v for k, v in plain.items() if k not in checks}
    on = TD3Config(stop_success=0.9)
    assert {"stop_success", "check_every", "stall_checks"} <= set(key_plain(on))
    assert "giveup_window" not in key_plain(on)
    f = tmp_path / "t.yaml"
    f.write_text("env: rooms9\nspec: reach(1, 0)\ntrain: {algo: td3, episodes_per_edge: 20}\n")
    b = bind_task(load_task(f))
    edge = b.graph.outgoing(b.graph.initial)[0]
    from dirl_cli.store import digest, world_identity

    world = digest(world_identity(b.task.env, "restore"))
    k = edge_key(b, edge, [], world)
    assert k.key == "e4ad0cfb5c14196f5c571113466683cb6ca00a25572fd0f91fdaf977f4b53678"
    f.write_text(
        f.read_text().replace(
            "episodes_per_edge: 20", "episodes_per_edge: 20, td3: {stop_success: 0.9}"
        )
    )
    b2 = bind_task(load_task(f))
    k2 = edge_key(b2, b2.graph.outgoing(b2.graph.initial)[0], [], world)
    assert k2.key != k.key and k2.stream != k.stream


@pytest.mark.parametrize("name", sorted(METHODS))
def test_a_method_refuses_a_train_algo_it_does_not_learn_with(tmp_path, name):
    """Every method either learns with any ``train.algo`` (DiRL) or names the ones it uses; a
    task file that names another gets a located error instead of being ignored."""
    allowed = METHODS[name].learners
    for algo in sorted(LEARNERS):
        f = write(tmp_path, TASK + f"train: {{method: {name}, algo: {algo}}}\n")
        if allowed is None or algo in allowed or algo == "ars":  # rooms' default: a copy of
            assert load_task(f).train.algo == algo  # a run's task.yaml names it
            continue
        with pytest.raises(ConfigError, match=rf"t\.yaml:3:\d+: `train\.algo: {algo}` is not "
                           rf"used by `method: {name}`, which learns with"):  # fmt: skip
            load_task(f)
        assert load_task(f, saved=True).train.algo == algo  # a run written before opens
        # a file that names no method serves several (`--method`, a sweep's arms)
        plain = write(tmp_path, TASK + f"train: {{algo: {algo}}}\n")
        assert override(load_task(plain), method=name).train.method == name
    assert load_task(write(tmp_path, TASK + f"train: {{method: {name}}}\n")).train.method == name


@pytest.mark.parametrize("name", sorted(METHODS))
def test_method_on_the_command_line_says_when_the_files_algo_goes_unused(tmp_path, name, capsys):
    """``--method`` over a file that names no method keeps its ``train.algo``; where the method
    does not learn with it, ``dirl train`` says so in one line (the world's default algo, which
    every run's task.yaml names, is not worth a note)."""
    from dirl_cli.cli.train import _note_unused_algo

    allowed = METHODS[name].learners
    for algo in sorted(LEARNERS):
        task = override(
            load_task(write(tmp_path, TASK + f"train: {{algo: {algo}}}\n")), method=name
        )
        _note_unused_algo(task)
        err = capsys.readouterr().err
        if allowed is None or algo in allowed or algo == "ars":
            assert err == ""
        else:
            assert err.startswith(
                f"note: `train.algo: {algo}` of t.yaml is not used: --method {name}"
            )
            assert err.count("\n") == 1
