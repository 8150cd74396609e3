"""Run generated inputs through the real ``dirl`` entry point (``dirl_cli.cli:app``, the
console script's object), in process, and judge each run: no traceback, exit code 0, 1 or
2, at most :data:`HANG_S` seconds of CPU (wall time on the shared 2-core machine is noisy;
a run is also stopped after :data:`WALL_S` seconds of wall time); the process's peak RSS is
watched across runs."""

from __future__ import annotations

import contextlib
import io
import re
import resource
import shutil
import signal
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from tests.fuzz import generate

HANG_S = 20.0
WALL_S = 120.0
ROOT = generate.ROOT


class Hang(BaseException):
    """Raised by the alarm inside a run that took too long (BaseException: no ``except
    Exception`` in dirl can swallow it)."""


def _alarm(signum, frame):
    raise Hang()


@dataclass
class Outcome:
    seed: int
    kind: str
    code: int | None  # None: an uncaught exception or a hang
    seconds: float  # CPU seconds
    stderr: str
    problem: str = ""  # "traceback: ...", "hang", "exit code N"


@dataclass
class Tally:
    outcomes: list[Outcome] = field(default_factory=list)
    peak_rss_mib: float = 0.0
    rises: list[tuple[float, int, str]] = field(default_factory=list)
    """(MiB, seed, class) of every input during which the peak RSS rose, so that a bound
    broken names the inputs that raised the peak."""

    @property
    def bad(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.problem]

    def summary(self) -> dict:
        kinds: dict[str, dict[str, int]] = {}
        for o in self.outcomes:
            k = kinds.setdefault(o.kind, {"inputs": 0, "accepted": 0, "refused": 0, "bad": 0})
            k["inputs"] += 1
            k["bad" if o.problem else "accepted" if o.code == 0 else "refused"] += 1
        return {
            "inputs": len(self.outcomes),
            "tracebacks": sum(o.problem.startswith("traceback") for o in self.outcomes),
            "hangs": sum(o.problem == "hang" for o in self.outcomes),
            "bad_exit_codes": sum(o.problem.startswith("exit code") for o in self.outcomes),
            "accepted": sum(o.code == 0 and not o.problem for o in self.outcomes),
            "max_cpu_seconds": round(max((o.seconds for o in self.outcomes), default=0.0), 3),
            "over_10s_cpu": sum(o.seconds > 10 for o in self.outcomes),
            "peak_rss_mib": round(self.peak_rss_mib, 1),
            "largest_rises_mib": [
                {"mib": round(m, 1), "seed": seed, "class": kind}
                for m, seed, kind in sorted(self.rises, reverse=True)[:5]
            ],
            "by_class": kinds,
        }


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


_OWN_TRACEBACK = re.compile(r"^Traceback \(most recent call last\)", re.M)


def run_cli(args: list[str], hang_s: float = HANG_S) -> tuple[int | None, str, str, str]:
    """(exit code or None, stdout, stderr, problem) of ``dirl ARGS`` run in process."""
    from dirl_cli.cli import app

    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm), signal.signal(signal.SIGPROF, _alarm)
    signal.setitimer(signal.ITIMER_PROF, hang_s)  # CPU time of this process
    signal.setitimer(signal.ITIMER_REAL, max(hang_s, WALL_S))
    code: int | None = 0
    problem = ""
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            app(args, prog_name="dirl")
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except Hang:
        code, problem = None, "hang"
    except BaseException as e:  # exactly what the fuzzer looks for
        code = None
        problem = "traceback: " + "".join(traceback.format_exception_only(e)).strip()[:300]
        problem += "\n" + "".join(traceback.format_tb(e.__traceback__)[-3:])
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old[0])
        signal.signal(signal.SIGPROF, old[1])
    if not problem and code not in (0, 1):
        problem = f"exit code {code}"
    # dirl's own traceback would start a line; a user module's (a `kind: gymnasium` env that
    # fails to import or to build) is shown indented under the one-line dirl error, by design
    if not problem and _OWN_TRACEBACK.search(err.getvalue() + out.getvalue()):
        problem = "traceback: printed"
    return code, out.getvalue(), err.getvalue(), problem


def workspace(tmp: Path) -> Path:
    """A folder holding a copy of the shipped env files, where each case gets a subfolder."""
    shutil.copytree(ROOT / "envs", tmp / "envs", dirs_exist_ok=True)
    (tmp / "cases").mkdir(exist_ok=True)
    return tmp / "cases"


class WouldRunJobs(BaseException):
    """Raised instead of running a sweep's jobs: a command that gets this far accepted its
    arguments (exit code 0 for the tally); the fuzzer never trains."""


@contextlib.contextmanager
def no_jobs():
    import dirl_cli.sweep as sweep

    def refuse(*args, **kwargs):
        raise WouldRunJobs()

    real, sweep.run_sweep = sweep.run_sweep, refuse
    try:
        yield
    finally:
        sweep.run_sweep = real


def case_args(c: generate.Case, target: Path, where: Path) -> list[str]:
    if c.args is None:
        return ["check", str(target)]
    return [a.replace("{target}", str(target)).replace("{dir}", str(where)) for a in c.args]


def check_case(seed: int, cases: Path) -> Outcome:
    c = generate.case(seed)
    where = cases / f"c{seed}"
    target = generate.write(c, where)
    t0 = time.process_time()
    with no_jobs():
        code, _, err, problem = run_cli(case_args(c, target, where))
    if problem.startswith("traceback: ") and "WouldRunJobs" in problem.splitlines()[0]:
        code, problem = 0, ""
    dt = time.process_time() - t0
    shutil.rmtree(where, ignore_errors=True)
    return Outcome(seed, c.kind, code, dt, err[-500:], problem)


def run_many(seeds, cases: Path, tally: Tally | None = None) -> Tally:
    tally = tally or Tally()
    for s in seeds:
        before = rss_mib()
        tally.outcomes.append(check_case(s, cases))
        after = rss_mib()
        if after > before:
            tally.rises.append((after - before, s, tally.outcomes[-1].kind))
        tally.peak_rss_mib = max(tally.peak_rss_mib, after)
    return tally
