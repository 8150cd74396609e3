"""Every method in ``registry.METHODS`` keeps the same promises, so a new method gets this
test for free (the toy method of ``straight_line.py``, registered by one line, is one).

For each method on a tiny task, in each env kind where it applies (rooms; the gymnasium
point mass of ``dirl_cli/examples``): it trains; interrupted after its first save and
resumed it gives the same files, bit for bit, and the same record as an uninterrupted run;
its run holds only the run files and the folders its registry entry declares; ``dirl
eval`` runs its policy; ``dirl export`` writes it or refuses in one line; each declared
folder replaced by a symlink out of the run is refused by a resume and by eval, with no
outside file changed; a truncated run file is a one-line error (or, where the command does not
read that file, no error), never a traceback; and a
method that promises it trains and evaluates with torch unimportable. Fetch is left out:
building its simulator takes mujoco and seconds per run (tests/test_fetch_smoke.py).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from dirl_cli.cli import app
from dirl_cli.core.errors import CheckpointError, DirlError
from dirl_cli.core.registry import METHODS
from dirl_cli.lifecycle.evaluate import evaluate, load_run
from dirl_cli.lifecycle.train import train
from dirl_cli.run import layout
from dirl_cli.run.callbacks import TrainCallback
from dirl_cli.run.checkpoint import read_manifest
from dirl_cli.task.config import load_task
from tests.methods import straight_line

ROOT = Path(__file__).resolve().parents[2]
TOY = "straight"
NAMES = [*METHODS, TOY]

ENVS = {
    "rooms": {"env": str(ROOT / "envs" / "rooms9.yaml"), "spec": "reach(2, 0) or reach(0, 2)"},
    "pointmass": {
        "env": str(ROOT / "envs" / "pointmass.yaml"),
        "spec": "near(2, 0) or near(0, -2)",
    },
}
TRUST = {"rooms": False, "pointmass": True}  # a gymnasium env in a run imports code

RM = {"env_steps": 600, "eval_every": 200, "eval_episodes": 5, "learning_starts": 100,
      "train_every": 100, "gradient_steps": 5, "hidden": [8, 8]}  # fmt: skip
ARS = {"iterations": 4, "eval_every": 2, "eval_episodes": 10, "directions": 4, "top": 2}
TINY: dict[str, dict] = {
    "dirl": {"episodes_per_edge": 300, "estimate_episodes": 20},
    "spectrl": {"spectrl": ARS},
    "tltl": {"tltl": ARS},
    "qrm": {"qrm": RM},
    "crm": {"crm": RM},
    "hrm": {"hrm": RM},
    "ravi": {"ravi": {"outer_iterations": 2, "option_episodes": 150, "smdp_rollouts": 5,
                      "sample_rollouts": 10, "region_samples": 10, "eval_episodes": 5}},
    "ravi-plus": {"ravi-plus": {"outer_iterations": 2, "option_episodes": 150, "smdp_rollouts": 5,
                                "sample_rollouts": 10, "region_samples": 10, "eval_episodes": 5}},
}  # fmt: skip
"""What makes each shipped method's run tiny; a method not listed runs on its defaults."""

VOLATILE = ("wall", "created", "versions")


@pytest.fixture(scope="module", autouse=True)
def toy_registered():
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(METHODS, TOY, straight_line.ENTRY)  # the one registry line
        yield


class InterruptAfterSave(TrainCallback):
    """Ctrl-C at the first progress event (a finished edge, a curve row) after the method
    saved a file and then its record: where a user's Ctrl-C lands, in the display."""

    def __init__(self):
        self.saved = self.recorded = False

    def on_edge_trained(self, edge, rec, files):
        self.saved = True

    def on_tensors(self, rel, tensors, hashes):
        self.saved = True

    def on_files(self, files):
        self.saved = True

    def on_checkpoint(self, manifest):
        self.recorded = self.saved

    def on_edge_end(self, edge, rec):
        if self.recorded:
            raise KeyboardInterrupt

    def on_curve(self, row):
        if self.recorded:
            raise KeyboardInterrupt


def task_text(env: str, method: str) -> str:
    train_keys = {"method": method, "ars": {"directions": 4, "top": 2}, **TINY.get(method, {})}
    doc = {**ENVS[env], "name": f"{env}-{method}", "train": train_keys,
           "eval": {"episodes": 5}, "seed": 1}  # fmt: skip
    return yaml.safe_dump(doc, sort_keys=False)


class Runs:
    """One method's runs on one env kind: complete, interrupted, interrupted and resumed
    (or the method's one-line refusal of the task)."""

    def __init__(self, base: Path, env: str, method: str):
        self.env, self.method, self.trust = env, method, TRUST[env]
        base.mkdir(parents=True)
        self.task_file = base / "task.yaml"
        self.task_file.write_text(task_text(env, method))
        self.full, self.stopped, self.resumed = base / "full", base / "stopped", base / "resumed"
        self.refusal: str | None = None
        try:
            train(load_task(self.task_file), self.full)
        except DirlError as e:
            if env == "rooms":
                raise  # every method runs the rooms task
            self.refusal = str(e)
            return
        with pytest.raises(KeyboardInterrupt):
            train(load_task(self.task_file), self.stopped, callback=InterruptAfterSave())
        assert read_manifest(self.stopped).status == "interrupted"
        shutil.copytree(self.stopped, self.resumed)
        train(run_dir=self.resumed, resume=True, trust_code=self.trust)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    cache: dict[tuple[str, str], Runs] = {}

    def get(env: str, method: str) -> Runs:
        if (env, method) not in cache:
            base = tmp_path_factory.mktemp("conf") / f"{env}-{method}"
            cache[env, method] = Runs(base, env, method)
        r = cache[env, method]
        if r.refusal is not None:
            assert "\n" not in r.refusal and not (r.full / "manifest.json").exists()
            pytest.skip(f"{method} refuses the {env} task in one line: {r.refusal}")
        return r

    return get


def strip(obj):
    if isinstance(obj, dict):
        return {k: strip(v) for k, v in obj.items() if not any(w in k for w in VOLATILE)}
    if isinstance(obj, list):
        return [strip(v) for v in obj]
    return obj


def fingerprint(run: Path) -> dict:
    """Every weight and array file's bytes, the record and the curve, without times."""
    files = {
        str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(run.rglob("*"))
        if p.is_file() and p.suffix in (".safetensors", ".npy")
    }
    manifest = strip(json.loads((run / layout.MANIFEST).read_text()))
    curve = [strip(json.loads(line)) for line in (run / layout.CURVE).read_text().splitlines()]
    return {"files": files, "manifest": manifest, "curve": curve}


def tree(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def cli(capsys, *args) -> tuple[int, str]:
    """`dirl ARGS` in this process: (exit code, stderr). An exception that is not a clean
    exit propagates (and fails the test): that would be a traceback."""
    try:
        app([str(a) for a in args])
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    return code, capsys.readouterr().err


CASES = [(env, m) for env in ENVS for m in NAMES]


@pytest.mark.parametrize(("env", "method"), CASES)
def test_an_interrupted_run_resumes_bit_exactly(runs, env, method):
    r = runs(env, method)
    assert read_manifest(r.resumed).complete
    assert fingerprint(r.resumed) == fingerprint(r.full)


@pytest.mark.parametrize(("env", "method"), CASES)
def test_a_run_holds_only_the_declared_files(runs, env, method):
    r = runs(env, method)
    folders = METHODS[method].folders
    for run in (r.full, r.stopped, r.resumed):
        for rel in tree(run):
            assert rel in (*layout.FILES, layout.LOCK) or layout.in_folders(rel, folders), rel


@pytest.mark.parametrize(("env", "method"), CASES)
def test_eval_and_export_or_a_one_line_refusal(runs, env, method, tmp_path):
    r = runs(env, method)
    run = load_run(r.full, trust_code=r.trust)
    try:
        res = evaluate(run, 5, seed=0)
    finally:
        run.close()
    assert res.episodes == 5 and 0 <= res.successes <= 5
    with pytest.raises(DirlError, match="no policy to evaluate"):
        load_run(r.stopped, trust_code=r.trust)
    pytest.importorskip("torch")
    from dirl_cli.export import export_run

    out = tmp_path / "export"
    if METHODS[method].export is None:
        with pytest.raises(DirlError) as e:
            export_run(r.full, out_dir=out, verify=1, trust_code=r.trust)
        assert "\n" not in str(e.value) and not out.exists()
    else:
        export_run(r.full, out_dir=out, verify=1, trust_code=r.trust)
        assert (out / "manifest.json").is_file()


FOLDER_CASES = [
    (env, m, folder)
    for env, m in CASES
    for folder in (straight_line.ENTRY if m == TOY else METHODS[m]).folders
]


@pytest.mark.parametrize(("env", "method", "folder"), FOLDER_CASES)
def test_a_folder_linked_out_of_the_run_is_refused(runs, env, method, folder, tmp_path):
    r = runs(env, method)
    for source, act in (
        (r.stopped, lambda d: train(run_dir=d, resume=True, trust_code=r.trust)),
        (r.full, lambda d: load_run(d, trust_code=r.trust)),
    ):
        run, outside = tmp_path / f"{source.name}-run", tmp_path / f"{source.name}-outside"
        shutil.copytree(source, run)
        if (run / folder).is_dir():
            shutil.move(run / folder, outside)
        else:
            outside.mkdir()
        (outside / "marker").write_text("outside the run")
        os.symlink(outside, run / folder)
        before = tree(outside)
        with pytest.raises(CheckpointError, match="leads out of the run directory"):
            act(run)
        assert tree(outside) == before


@pytest.mark.parametrize(("env", "method"), CASES)
def test_a_truncated_run_file_is_a_one_line_error(runs, env, method, tmp_path, capsys):
    r = runs(env, method)
    trust = ["--trust-code"] if r.trust else []
    for source, args in ((r.full, ["eval", "--episodes", "3"]), (r.stopped, ["train", "-q"])):
        for rel in tree(source):
            if rel == layout.LOCK:
                continue
            run = tmp_path / f"{source.name}-{rel.replace('/', '_')}"
            shutil.copytree(source, run)
            data = (run / rel).read_bytes()
            (run / rel).write_bytes(data[: len(data) // 2])
            where = ["--resume", run] if args[0] == "train" else [run]
            code, err = cli(capsys, args[0], *where, *args[1:], *trust)
            assert "Traceback" not in err, (rel, err)
            if rel in (layout.MANIFEST, layout.TASK, layout.ENV) or code != 0:
                # one line (a located YAML error adds the line it points at, with a caret)
                assert code == 1 and err.startswith("error: "), (rel, err)
                assert err.count("\n") == 1 or err.rstrip().endswith("^"), (rel, err)


TORCH_BLOCKER = """import sys
class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ImportError(f"torch is blocked in this test ({name})")
        return None
sys.meta_path.insert(0, _NoTorch())
"""
RUN_CLI = (
    "import sys; from dirl_cli.core.registry import METHODS; "
    "from tests.methods.straight_line import ENTRY; METHODS['straight'] = ENTRY; "
    "from dirl_cli.cli import app; app(sys.argv[1:])"
)


@pytest.mark.parametrize("method", [m for m in NAMES if m == TOY or METHODS[m].torch_free])
def test_trains_and_evaluates_with_torch_unimportable(runs, method, tmp_path):
    r = runs("rooms", method)
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(TORCH_BLOCKER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    run = tmp_path / "run"
    from importlib.util import find_spec

    tb = ["--tensorboard", tmp_path / "tb"] if find_spec("tensorboard") else []  # torch-free too
    for args in (["train", r.task_file, "--out", run, "-q", *tb], ["eval", run, "--episodes", "3"]):
        p = subprocess.run(
            [sys.executable, "-c", RUN_CLI, *map(str, args)],
            capture_output=True, text=True, cwd=ROOT, env=env, timeout=300,
        )  # fmt: skip
        assert p.returncode == 0, p.stderr
    assert not tb or list((tmp_path / "tb").rglob("events.out.tfevents.*"))
