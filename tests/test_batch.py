"""solve_many: every executor gives the caller's own results to the bit; failures keep
their types and fields; dead workers and Ctrl-C end the batch, never hang it; the CLI's
many-file mode."""

import contextlib
import io as _io
import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
import threading
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import jerkocp as jk
from jerkocp import batch, cli

T = np.linspace(0.0, 1.0, 11)
LIM = jk.Limits(max_velocity=2.0, max_acceleration=12.0)
SRC = str(Path(__file__).resolve().parent.parent / "src")


def kinematic(k):
    """Small kinematic problems with varied boundary data (two joints)."""
    rng = np.random.default_rng(100 + k)
    return jk.JerkProblem(T, rng.uniform(-0.3, 0.3, 2), rng.uniform(0.2, 1.0, 2),
                          rng.uniform(-0.2, 0.2, 2), 0.0, limits=LIM,
                          a_start=0.0 if k % 2 else None)


def infeasible():
    """Too far for the velocity limit in 1 s: an InfeasibleError with min_duration."""
    return jk.JerkProblem(T, [0.0, 0.0], [3.0, 0.5], limits=LIM)


def mixed():
    """Both grid problems and the waypoint problems."""
    return [kinematic(0), kinematic(1),
            jk.TimeJerkProblem([0.0, 0.6, 1.0], time_weight=2.0,
                               limits=jk.Limits(max_velocity=1.5)),
            jk.TimeOptimalProblem([[0.0, 0.0], [0.5, -0.2], [1.0, 0.3]],
                                  limits=jk.Limits(max_velocity=1.0, max_jerk=20.0)),
            kinematic(2)]


def assert_same(a, b):
    """Two Solutions the same to the bit (times aside)."""
    assert type(a) is type(b) is jk.Solution
    for arr in ("c", "x"):
        x, y = getattr(a.trajectory, arr), getattr(b.trajectory, arr)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
    assert np.asarray(a.jerk_cost).tobytes() == np.asarray(b.jerk_cost).tobytes()
    assert a.objective == b.objective
    assert (a.status, a.iterations, a.refinements, a.method, a.solver, a.joint_names) == \
        (b.status, b.iterations, b.refinements, b.method, b.solver, b.joint_names)
    assert a.check.ratios == b.check.ratios
    assert {k: v.tobytes() for k, v in a.check.peaks.items()} == \
        {k: v.tobytes() for k, v in b.check.peaks.items()}
    if a.waypoint_times is None:
        assert b.waypoint_times is None
    else:
        assert a.waypoint_times.tobytes() == b.waypoint_times.tobytes()


def assert_same_error(a, b):
    assert type(a) is type(b)
    assert str(a) == str(b) and a.status == b.status
    assert getattr(a, "min_duration", None) == getattr(b, "min_duration", None)


def serial(problems):
    out = []
    for p in problems:
        try:
            out.append(p.solve())
        except jk.JerkOCPError as exc:
            out.append(exc)
    return out


def within(seconds, fn, *args, **kwargs):
    """``fn(*args)`` in a thread, failing the test if it takes longer than ``seconds``
    (a hung batch must fail, not block the suite)."""
    box = {}

    def target():
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - handed to the test's thread
            box["error"] = exc

    thread = threading.Thread(target=target, daemon=True)  # a hung one cannot block exit
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        pytest.fail(f"{getattr(fn, '__name__', fn)} still running after {seconds} s")
    if "error" in box:
        raise box["error"]
    return box["value"]


class KillsItsWorker(jk.JerkProblem):
    """A member whose worker process dies (SIGKILL) when it is solved; with a marker
    path, only the first time (the marker is created)."""

    marker = None

    def solve(self, *args, **kwargs):
        if self.marker is None or not os.path.exists(self.marker):
            if self.marker is not None:
                Path(self.marker).touch()
            os.kill(os.getpid(), signal.SIGKILL)
        return super().solve(*args, **kwargs)


# --- the default path and other executors -----------------------------------------------

def test_default_processes_identical_to_serial():
    probs = mixed()
    ref = serial(probs)
    got = within(120, jk.solve_many, probs)
    assert len(got) == len(probs)
    for a, b in zip(ref, got, strict=True):
        assert_same(a, b)


def test_thread_pool_and_process_pool_mixed_batch():
    probs = [kinematic(3), infeasible(), kinematic(4)]
    ref = serial(probs)
    assert isinstance(ref[1], jk.InfeasibleError) and ref[1].min_duration > 1.0
    with ThreadPoolExecutor(2) as pool:
        got = jk.solve_many(probs, executor=pool, errors="return")
    # an executor of the caller's (not shut down by solve_many), started without fork
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        got2 = within(120, jk.solve_many, probs, executor=pool, errors="return")
        assert pool.submit(abs, -1).result() == 1
    for g in (got, got2):
        assert_same(ref[0], g[0])
        assert_same(ref[2], g[2])
        assert_same_error(ref[1], g[1])
    with ThreadPoolExecutor(2) as pool, pytest.raises(jk.InfeasibleError) as err:
        jk.solve_many(probs, executor=pool)
    assert_same_error(ref[1], err.value)
    assert "problems[1]" in " ".join(getattr(err.value, "__notes__", ["problems[1]"]))


def test_per_problem_options_and_solve_options():
    probs = [kinematic(5), kinematic(6)]
    ref = [probs[0].solve(check_density=40, max_iter=500),
           probs[1].solve(solver="highs", check_density=40)]
    with ThreadPoolExecutor(2) as pool:
        got = jk.solve_many([(probs[0], {"max_iter": 500}), (probs[1], {"solver": "highs"})],
                            executor=pool, check_density=40)
    assert got[1].solver == "highs"
    for a, b in zip(ref, got, strict=True):
        assert_same(a, b)


def test_errors_return_keeps_value_errors_of_members():
    with ThreadPoolExecutor(1) as pool:
        got = jk.solve_many([kinematic(7)], executor=pool, errors="return",
                            no_such_ipopt_option=1)
    assert type(got[0]) is ValueError and "no_such_ipopt_option" in str(got[0])


def test_worker_killed_in_own_pool_fails_clearly():
    probs = [kinematic(8), kinematic(9), KillsItsWorker(T, 0.0, 0.5, limits=LIM)]
    with pytest.raises(jk.BatchError, match=r"worker process died .* problems\[") as err:
        within(120, jk.solve_many, probs, executor=2)
    exc = err.value
    assert 2 in exc.unfinished and len(exc.results) == 3
    assert isinstance(exc.__cause__, Exception)
    for k in range(3):
        assert (k in exc.unfinished) == (exc.results[k] is None)


def test_keyboard_interrupt_cancels_and_terminates_workers(tmp_path):
    script = tmp_path / "interrupt.py"
    script.write_text(textwrap.dedent(f"""
        import os, signal, sys, threading, time
        import numpy as np
        import jerkocp as jk

        DIR = {str(tmp_path)!r}

        class Slow(jk.JerkProblem):
            def solve(self, **kw):
                with open(os.path.join(DIR, f"pid-{{os.getpid()}}"), "w"):
                    pass
                time.sleep(60)

        def interrupt_when_started():
            while not any(n.startswith("pid-") for n in os.listdir(DIR)):
                time.sleep(0.05)
            os.kill(os.getpid(), signal.SIGINT)

        if __name__ == "__main__":
            probs = [Slow(np.linspace(0, 1, 5), 0.0, 1.0) for _ in range(4)]
            threading.Thread(target=interrupt_when_started, daemon=True).start()
            t0 = time.monotonic()
            try:
                jk.solve_many(probs, executor=2)
            except KeyboardInterrupt:
                print("KeyboardInterrupt after", round(time.monotonic() - t0, 1))
            time.sleep(0.5)
            pids = [int(n[4:]) for n in os.listdir(DIR) if n.startswith("pid-")]
            alive = []
            for pid in pids:
                try:
                    os.kill(pid, 0)
                    alive.append(pid)
                except ProcessLookupError:
                    pass
            print("workers", len(pids), "alive", alive)
    """))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [SRC] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    assert "KeyboardInterrupt after" in r.stdout, r.stdout + r.stderr
    assert "alive []" in r.stdout and "workers 0" not in r.stdout, r.stdout


# --- arguments ----------------------------------------------------------------------------

BAD = [
    (dict(errors="ignore"), ValueError, r"^`errors` must be 'raise' or 'return', got 'ignore'"),
    (dict(progress="yes"), TypeError, r"^`progress` must be True or False"),
    (dict(executor="local"), TypeError, r"^`executor` must be None, a number of local"),
    (dict(executor=0), ValueError, r"^`executor` must be at least 1, got 0"),
    (dict(executor=True), TypeError, r"^`executor` must be None"),
    (dict(executor=2.0), TypeError, r"^`executor` must be None"),
    (dict(torque_samples=-1), ValueError, r"torque_samples"),
    (dict(problems="ab"), TypeError, r"^`problems` must be a sequence of problems, got str"),
    (dict(problems=5), TypeError, r"^`problems` must be a sequence of problems, got int"),
    (dict(problems=kinematic(0)), TypeError, r"got a single JerkProblem \(wrap it in a list"),
    (dict(problems=[kinematic(0), 1.0]), TypeError,
     r"^`problems\[1\]` must be a JerkProblem, TimeJerkProblem or TimeOptimalProblem, got float"),
    (dict(problems=[(kinematic(0), 3)]), TypeError,
     r"^`problems\[0\]` must be a problem or a \(problem, options dict\) pair"),
    (dict(problems=[(kinematic(0), {"torque_samples": -2})]), ValueError,
     r"^`problems\[0\]`: .*torque_samples"),
]


@pytest.mark.parametrize("kwargs, exc, match", BAD, ids=[f"bad-{k}" for k in range(len(BAD))])
def test_incorrect_inputs(kwargs, exc, match):
    kwargs = dict(kwargs)
    problems = kwargs.pop("problems", [kinematic(0)])
    with pytest.raises(exc, match=match):
        jk.solve_many(problems, **kwargs)


def test_empty_batch_and_progress_bar():
    assert jk.solve_many([]) == []
    err = _io.StringIO()
    with ThreadPoolExecutor(1) as pool, contextlib.redirect_stderr(err):
        jk.solve_many([kinematic(0), infeasible()], executor=pool, errors="return",
                      progress=True)
    last = err.getvalue().strip().splitlines()[-1]
    assert last.startswith("solve_many [") and " 2/2 (1 failed) " in last


def test_progress_line():
    bar = batch.Progress(4, "x", file=_io.StringIO())
    bar.update()
    assert bar.line().startswith("x [######..................] 1/4 ")
    assert bar.line().endswith(" left")


# --- Dask ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dask_client():
    pytest.importorskip("dask")
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def torque_problem():
    model = jk.robots.load("ur5")
    lim = jk.Limits.from_model(model)
    return jk.JerkProblem(np.linspace(0.0, 1.5, 31), np.zeros(6),
                          [0.6, -0.5, 0.8, 0.3, -0.4, 0.5], robot=model, limits=lim,
                          a_start=0.0, a_end=0.0)


def test_dask_identical_to_serial(dask_client):
    probs = mixed() + [torque_problem(), infeasible()]
    ref = serial(probs)
    got = within(240, jk.solve_many, probs, executor=dask_client, errors="return")
    for a, b in zip(ref, got, strict=True):
        if isinstance(a, Exception):
            assert_same_error(a, b)
        else:
            assert_same(a, b)
    tq = got[len(probs) - 2]
    assert tq.joint_names[0] == "shoulder_pan_joint" and tq.dynamics is probs[-2]._dynamics
    assert np.array_equal(tq.torque([0.1, 0.7]), ref[-2].torque([0.1, 0.7]))
    with pytest.raises(jk.InfeasibleError) as err:
        within(120, jk.solve_many, probs[-2:], executor=dask_client)
    assert_same_error(ref[-1], err.value)


@pytest.mark.slow
def test_dask_batches_in_a_row_with_a_robot(dask_client):
    """Each batch scatters its robot under keys of its own: under the robot's key of the
    batch before, while the scheduler was still releasing it, about one batch in 40
    (1 of 25, 1 of 80 and once in CI) had its tasks cancelled for "lost dependencies";
    0 of 105 with its own keys."""
    probs = [torque_problem(), kinematic(3)]
    ref = serial(probs)
    for _ in range(40):
        got = within(120, jk.solve_many, probs, executor=dask_client)
        for a, b in zip(ref, got, strict=True):
            assert_same(a, b)


def test_dask_worker_killed_mid_batch_completes(dask_client, tmp_path):
    killer = KillsItsWorker(T, [0.0, 0.1], [0.5, 0.6], limits=LIM)
    killer.marker = str(tmp_path / "killed-once")
    probs = [kinematic(10), kinematic(11), killer, kinematic(12)]
    got = within(180, jk.solve_many, probs, executor=dask_client)
    assert os.path.exists(killer.marker)  # a worker did die
    ref = serial(probs)  # the marker exists: the killer now solves
    for a, b in zip(ref, got, strict=True):
        assert_same(a, b)


# --- the command line ---------------------------------------------------------------------

GOOD = """duration: 1.0
step: 0.1
q_start: [0.0, 0.2]
q_end: [{q}, -0.4]
limits: {{max_velocity: 2.0}}
"""


def _files(tmp_path):
    paths = []
    for k, q in enumerate((0.5, 0.8, 5.0)):  # the last is infeasible
        p = tmp_path / f"p{k}.yaml"
        p.write_text(GOOD.format(q=q))
        paths.append(str(p))
    (tmp_path / "closed.yaml").write_text("duration: 1.0\nstep: 0.25\nq_start: 0\nq_end: 1\n")
    (tmp_path / "bad.yaml").write_text("duration: 1.0\nstep: 0.1\nq_start: 0\n")
    return paths + [str(tmp_path / "closed.yaml"), str(tmp_path / "bad.yaml")]


def _main(argv):
    out, err = _io.StringIO(), _io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def test_cli_many_files(tmp_path):
    files = _files(tmp_path)
    code, _, err = within(180, _main, ["plan", *files, "--out-dir", str(tmp_path / "out"),
                                       "--workers", "2", "--rate", "20"])
    assert code == 2
    lines = err.strip().splitlines()
    assert lines[-1] == f"planned 3 of 5 problems into {tmp_path / 'out'}; 2 failed"
    fails = [ln for ln in lines if ln.startswith("jerkocp plan: error: ")]
    assert len(fails) == 2
    assert f"{files[2]}: no plan: `max_velocity` 2 on joint index 0" in fails[0]
    assert fails[1] == f"jerkocp plan: error: {files[4]}: missing field `q_end`"
    assert sorted(os.listdir(tmp_path / "out")) == ["closed.csv", "p0.csv", "p1.csv"]
    for stem in ("p0", "closed"):  # byte for byte what the one-file mode writes
        single = tmp_path / f"{stem}-single.csv"
        src = files[0] if stem == "p0" else files[3]
        assert _main(["plan", src, "--out", str(single), "--rate", "20"])[0] == 0
        assert (tmp_path / "out" / f"{stem}.csv").read_bytes() == single.read_bytes()
    data = jk.io.read_csv(tmp_path / "out" / "p1.csv")
    assert data is not None


CLI_BAD = [
    (["--out", "{d}/o.csv", "--out-dir", "{d}/o"], r"`--out` and `--out-dir` exclude each other"),
    (["--out-dir", "{d}/o", "--workers", "0"], r"`--workers` must be at least 1, got 0$"),
    (["--out-dir", "{d}/o", "--workers", "two"], r"`--workers` must be a whole number"),
    (["--out-dir", "{d}/o", "--scheduler", "http://x:1"], r"`--scheduler` must be a tcp:// or"),
    (["--out-dir", "{d}/o", "--scheduler", "tls://x:1"], r"tls:// needs `--tls-ca-file`"),
    (["--out-dir", "{d}/o", "--scheduler", "tcp://x:1", "--tls-ca-file", "{d}/ca.pem"],
     r"`--tls-ca-file` needs a tls:// `--scheduler` address"),
    (["--out-dir", "{d}/o", "--scheduler", "tls://x:1", "--tls-ca-file", "{d}/none.pem"],
     r"`--tls-ca-file`: no file at"),
    (["--out-dir", "{d}/o", "--scheduler", "tls://x:1", "--tls-ca-file", "{d}/ca.pem",
      "--tls-cert", "{d}/ca.pem"], r"`--tls-key` is needed too"),
    (["--out-dir", "{d}/o", "--workers", "2", "--scheduler", "tcp://x:1"],
     r"`--workers` and `--scheduler` exclude each other"),
    (["--out-dir", "{d}/o", "--format", "txt"], r"`--format` must be csv or json"),
    (["--out-dir", "{d}/o", "--plot", "{d}/p.png"], r"`--plot` needs `--out`"),
    (["--out", "{d}/o.csv", "--workers", "2"], r"`--workers` needs `--out-dir`$"),
    (["{d}/p1.yaml", "--out", "{d}/o.csv"], r"`--out` takes one problem, got 2"),
    (["{d}/sub/p0.yaml", "--out-dir", "{d}/o"], r"would both be written to .*p0.csv"),
    (["{d}/p0.yaml", "--out-dir", "{d}/o"], r"`problem`: .*p0.yaml is given twice$"),
    (["{d}/./p0.yaml", "--out-dir", "{d}/o"], r"`problem`: .*p0.yaml is given twice$"),
]


@pytest.mark.parametrize("extra, match", CLI_BAD, ids=[f"cli-{k}" for k in range(len(CLI_BAD))])
def test_cli_many_bad_invocations(tmp_path, extra, match):
    for name in ("p0.yaml", "p1.yaml", "sub/p0.yaml"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text(GOOD.format(q=0.5))
    (tmp_path / "ca.pem").write_text("not checked here\n")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    argv = ["plan", f"{tmp_path}/p0.yaml"] + [a.format(d=tmp_path) for a in extra]
    code, out, err = _main(argv)
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("jerkocp plan: error: "), err
    assert __import__("re").search(match, err.strip()), err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing written


def test_cli_many_files_on_a_dask_scheduler(dask_client, tmp_path):
    files = _files(tmp_path)[:3]
    address = dask_client.scheduler_info()["address"]
    code, _, err = within(180, _main, ["plan", *files, "--out-dir", str(tmp_path / "out"),
                                       "--scheduler", address, "--format", "json"])
    assert code == 2 and err.strip().endswith("planned 2 of 3 problems into "
                                              f"{tmp_path / 'out'}; 1 failed")
    assert sorted(os.listdir(tmp_path / "out")) == ["p0.json", "p1.json"]


def test_scheduler_security_from_certificate_files(tmp_path):
    pytest.importorskip("distributed")
    for name in ("ca.pem", "cert.pem", "key.pem"):
        (tmp_path / name).write_text("-----BEGIN CERTIFICATE-----\n")
    from jerkocp._plan_many import scheduler_security

    assert scheduler_security("tcp://h:8786") is None
    sec = scheduler_security("tls://h:8786", str(tmp_path / "ca.pem"),
                             str(tmp_path / "cert.pem"), str(tmp_path / "key.pem"))
    assert sec.require_encryption and sec.tls_ca_file == str(tmp_path / "ca.pem")
    assert sec.tls_client_cert == str(tmp_path / "cert.pem")
    assert sec.tls_client_key == str(tmp_path / "key.pem")


def test_versions_mismatch_is_refused():
    data, key = batch._Shipper().payload(kinematic(0), "problems[0]")
    other = tuple((n, "0.0") for n, _ in batch.versions())
    with pytest.raises(RuntimeError, match="runs other library versions"):
        batch.run_task(data, key, {}, other)

