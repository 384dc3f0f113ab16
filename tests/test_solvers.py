"""Solver plumbing: CasADi's complaints about options become a ValueError naming them,
any other CasADi exception a SolverError, and nothing CasADi dumps reaches the user."""

import numpy as np
import pytest

from jerkocp import JerkProblem, Limits, SolverError, TimeJerkProblem
from jerkocp.ocp.solvers import SolverSpec, casadi_reason, solver_errors


@pytest.fixture(scope="module")
def problem():
    return JerkProblem(np.linspace(0.0, 2.0, 11), 0.2, 0.8, limits=Limits(max_velocity=0.4))


@pytest.mark.parametrize("kwargs, names, reason", [
    (dict(foo=1), "`foo`", "No such IPOPT option: foo"),
    (dict(max_iter="abc"), "`max_iter`", "type mismatch"),
    (dict(solver="qpoases", bogus=1), "`bogus`", "Unknown option: bogus (did you mean"),
    # HiGHS reads its options only when called, and CasADi then dumps the inputs
    (dict(solver="highs", highs={"bogus": 1}), "`highs`", "option type for 'bogus'"),
])
def test_bad_solver_options_name_themselves(problem, capfd, kwargs, names, reason):
    solver = kwargs.get("solver", "ipopt")
    with pytest.raises(ValueError) as info:
        problem.solve(**kwargs)
    msg = str(info.value)
    assert msg.startswith(f"`solver={solver!r}` does not accept the options given ({names}): ")
    assert reason in msg and "casadi/" not in msg and "\n" not in msg
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # no banner, no dump of the problem's inputs
    assert problem.solve().status == "Solve_Succeeded"  # the problem is still usable


def test_time_problem_options_too():
    prob = TimeJerkProblem(np.array([[0.0], [0.5], [1.0]]), time_weight=1.0)
    with pytest.raises(ValueError, match="options given \\(`bogus_opt`\\): No such IPOPT"):
        prob.solve(bogus_opt=3)


def test_other_casadi_failures_are_solver_errors():
    with pytest.raises(SolverError) as info:
        with solver_errors(SolverSpec("ipopt", {})):
            raise RuntimeError(
                "Error in Function::call for 'f' [MXFunction] at .../casadi/core/function.cpp:"
                "1655:\n.../casadi/core/x.cpp:12: the evaluation went wrong")
    assert str(info.value).startswith("ipopt failed: the evaluation went wrong")
    assert info.value.status == "exception"
    with pytest.raises(KeyError):  # not CasADi's: untouched
        with solver_errors(SolverSpec("ipopt", {"tol": 1e-9})):
            raise KeyError("x")


def test_casadi_reason():
    text = (".../casadi/core/options.cpp:255: Unknown option: bogus\n\n"
            "Did you mean one of the following?\n"
            '> "schur"          [OT_BOOL]      "Use Schur"\n'
            '> "cache"          [OT_DICT]      "Prepopulate"\n')
    assert casadi_reason(RuntimeError(text)) == "Unknown option: bogus (did you mean schur, cache?)"
    text = ('.../casadi/core/generic_type.cpp:437: Assertion "is_double()" failed:\n'
            "type mismatch")
    assert casadi_reason(RuntimeError(text)) == "type mismatch"


def test_torque_problem_options_too():
    """The torque NLP is built by its own route (compiled kernels): same error."""
    import jerkocp as jk

    model = jk.robots.appendix_a()
    lim = jk.Limits.from_model(model, max_torque=[420, 4900, 675, 400, 100, 9.5])
    prob = JerkProblem(np.linspace(0.0, 3.0, 6), [0, -0.3, 0.4, 0, 0.3, 0],
                       [1.2, -1.1, 1.2, 1.5, -0.8, 2.0], robot=model, limits=lim)
    with pytest.raises(ValueError, match="options given \\(`bogus`\\): No such IPOPT option"):
        prob.solve(bogus=1)


@pytest.mark.parametrize("name", ["osqp", "daqp", "qrqp", "proxqp"])
def test_plugins_that_cannot_solve_are_refused(problem, name):
    with pytest.raises(ValueError, match=f"`solver='{name}'` is not supported: .*'highs', "
                                         "'qpoases'"):
        problem.solve(solver=name)
