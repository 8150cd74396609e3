"""`dirl graph FILE --rm`: the compiled reward machine as DOT, JSON and a rich view."""

import json
import re

from dirl_cli.rm import compile_machine
from dirl_cli.rm.dot import to_dot
from dirl_cli.spec import parse_spec
from tests.cli.test_files import write
from tests.conftest import dirl


def test_dot_marks_terminal_sink_and_edge_kinds():
    m = compile_machine(parse_spec("reach(2, 0) ensuring avoid(1, 0)"))
    text = to_dot(m, name="phi4")
    assert text.startswith('digraph "phi4" {') and text.rstrip().endswith("}")
    nodes = re.findall(r"^  (q\d+) \[(.*)\];$", text, flags=re.M)
    assert [n for n, _ in nodes] == [f"q{u}" for u in range(m.n_states)]
    attrs = dict(nodes)
    assert "doublecircle" in attrs[f"q{m.terminal}"] and "shape=box" in attrs[f"q{m.sink}"]
    edges = re.findall(r"^  q(\d+) -> q(\d+) \[label=\"([^\"]*)\"(.*)\];$", text, flags=re.M)
    assert len(edges) == len(m.transitions)
    by_pair = {(int(a), int(b)): (label, rest) for a, b, label, rest in edges}
    label, rest = by_pair[(m.initial, m.terminal)]
    assert label == "reach(2, 0) & avoid(1, 0) / 1" and "bold" in rest
    label, rest = by_pair[(m.initial, m.sink)]
    assert label == "!avoid(1, 0) / 0" and "dashed" in rest
    label, _ = by_pair[(m.initial, m.initial)]
    assert label.endswith("/ q(reach(2, 0) & avoid(1, 0))")


def test_cli_rm_formats(tmp_path):
    r = dirl("graph", "specs/rooms9/phi5.yaml", "--rm", "--format", "json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["initial"] == 0 and data["terminal"] == 3 and data["sink"] is None
    kinds = sorted(t["kind"] for t in data["transitions"])
    assert kinds == ["loop"] * 4 + ["loss"] + ["progress"] * 3
    out = tmp_path / "m.dot"
    r = dirl("graph", "specs/rooms9/phi5.yaml", "--rm", "--dot", "-o", out)
    assert r.returncode == 0 and out.read_text().startswith('digraph "rooms9-phi5"')
    assert "doublecircle" in out.read_text()
    r = dirl("graph", "specs/rooms9/phi4.yaml", "--rm")
    assert r.returncode == 0 and "sink: q2" in r.stdout and "progress" in r.stdout
    spectrl = write(tmp_path, "a; b\n", "two.spectrl")
    r = dirl("graph", spectrl, "--rm", "--format", "dot")
    assert r.returncode == 0 and r.stdout.count(" -> ") == 1 + 5  # start arrow + 5 transitions


def test_cli_rm_bad_input_is_one_line():
    r = dirl("graph", "specs/rooms9/phi5.yaml", "--rm", "-o", "x.txt")
    assert r.returncode == 1 and "-o needs --dot" in r.stderr and "Traceback" not in r.stderr


def test_cli_rm_render(tmp_path):
    import shutil

    out = tmp_path / "m.svg"
    r = dirl("graph", "specs/rooms9/phi4.yaml", "--rm", "--render", out)
    if shutil.which("dot") is None:
        assert r.returncode == 1 and "Graphviz" in r.stderr and not out.exists()
    else:
        assert r.returncode == 0 and out.read_text().lstrip().startswith("<")
