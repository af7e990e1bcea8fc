"""No function in ``src/quadmpc`` over 60 lines or 10 parameters, but the exceptions listed
here, each with its reason.

Read from the sources with ``ast``: a function's lines run from its ``def`` to its last
line, its docstring left out (a numpydoc docstring documents, it does not add steps to
follow); its parameters are all it names (positional, keyword-only, ``*args``,
``**kwargs``), ``self`` and ``cls`` left out. A function that grows past a limit fails
:func:`test_no_function_is_over_the_limits_but_the_listed_ones`; an exception that no longer
needs its entry fails :func:`test_every_listed_exception_is_still_over_a_limit`, so the
table only shrinks.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "quadmpc"
MAX_LINES = 60
MAX_PARAMETERS = 10

_EQUATION = ("the operands of {what}, named as the equations name them; every caller "
             "passes them from its own arrays (no plumbing between layers to bundle)")
_PAPER = ("the paper's {what}: its operands as the equations name them, also called with "
          "them from Python (twin tests, export/certify_problem.py through _numba.jit.plain); "
          "left as written so the lpv-mpc controller stays the paper's")
_STAGE = ("inlined into each RK4 stage: {what}; the stage computes the attitude's sines and "
          "cosines once and hands them on (one sincos per angle, docs/performance.md)")

EXCEPTIONS = {
    "controllers/lpv_mpc/_actuator_mpc_kernel.py:lag_qp_data": _EQUATION.format(
        what="the lag-augmented QP data (eq 25-34 with the motor lag; also called from "
             "Python by export/certify_problem.py)"),
    "controllers/lpv_mpc/_attitude_mpc_kernel.py:qp_data": _PAPER.format(
        what="eq 25-34 QP data"),
    "controllers/lpv_mpc/_preview_kernel.py:agile_position_law": _EQUATION.format(
        what="the previewing position law (eq 18-24 with closing-speed and acceleration "
             "limits)"),
    "controllers/lpv_mpc/position.py:position_law": _PAPER.format(
        what="position law (eq 18-24)"),
    "estimation/disturbance_channel.py:disturbance_interval": _EQUATION.format(
        what="the EKF's disturbance channel over one interval"),
    "estimation/sensors.py:imu_samples": _EQUATION.format(
        what="the IMU model (path, noise draws, biases and their walks)"),
    "model/dynamics.py:derivative_at_attitude": _STAGE.format(
        what="eq 1-11 at one state, its sines and cosines given"),
    "model/dynamics.py:rk4_trajectory": _EQUATION.format(
        what="the held-input RK4 of eq 1-16 (constants, state, inputs, wrench, step, wind, "
             "drag, path)"),
    "model/dynamics.py:integrate": _EQUATION.format(
        what="the held-input RK4 of eq 1-16, its end state only"),
    "plants/rigid_body.py:_aero_wrench": _STAGE.format(
        what="the rotor aerodynamics at one state, its sines and cosines given"),
    "plants/rigid_body.py:_stage": _STAGE.format(what="one stage's derivative"),
    "simulation/flight.py:fly": "public API, unchanged by the layout's refactoring: the "
                                "flight's settings as keyword-only arguments, each with a "
                                "default",
}
"""``"path:function"`` -> why it is over a limit."""


def function_sizes(source: str) -> dict[str, tuple[int, int]]:
    """``name -> (lines without the docstring, parameters)`` of every function in
    ``source``, methods and nested functions included; of functions sharing a name (methods
    of several classes) the largest lines and the most parameters, so none hides behind
    another."""
    sizes = {}
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        lines = node.end_lineno - node.lineno + 1
        first = node.body[0]
        if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)):
            lines -= first.end_lineno - first.lineno + 1
        a = node.args
        names = [p.arg for p in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
        names += [p.arg for p in (a.vararg, a.kwarg) if p is not None]
        if names and names[0] in ("self", "cls"):
            names = names[1:]
        seen = sizes.get(node.name, (0, 0))
        sizes[node.name] = (max(seen[0], lines), max(seen[1], len(names)))
    return sizes


def offenders(root: Path = PACKAGE) -> dict[str, tuple[int, int]]:
    """``"path:function" -> (lines, parameters)`` of every function over a limit."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        for name, (lines, parameters) in function_sizes(path.read_text()).items():
            if lines > MAX_LINES or parameters > MAX_PARAMETERS:
                found[f"{path.relative_to(root).as_posix()}:{name}"] = (lines, parameters)
    return found


def test_no_function_is_over_the_limits_but_the_listed_ones():
    new = {key: size for key, size in offenders().items() if key not in EXCEPTIONS}
    assert not new, f"over {MAX_LINES} lines or {MAX_PARAMETERS} parameters: {new}"


def test_every_listed_exception_is_still_over_a_limit():
    stale = sorted(set(EXCEPTIONS) - set(offenders()))
    assert not stale, f"within the limits now, drop from EXCEPTIONS: {stale}"


def test_every_exception_gives_a_reason():
    for key, reason in EXCEPTIONS.items():
        assert len(reason.split()) >= 8, key


def test_the_count_sees_lines_and_parameters_but_not_docstrings():
    """The measure itself: 11 parameters and 61 lines are caught, a long docstring is not,
    ``self`` is not a parameter."""
    body = "\n".join(f"    x{i} = {i}" for i in range(60))
    wide = "def wide(a, b, c, d, e, f, g, h, i, j, *k):\n    return a\n"
    long = f"def long():\n{body}\n    return 0\n"
    documented = 'def documented():\n    """' + "doc\n" * 80 + '    """\n    return 0\n'
    method = "class C:\n    def m(self, a, b, c, d, e, f, g, h, i, j):\n        return a\n"
    sizes = function_sizes(wide + long + documented + method)
    assert sizes["wide"] == (2, 11) and sizes["long"] == (62, 0)
    assert sizes["documented"] == (2, 0) and sizes["m"] == (2, 10)


def test_a_long_function_is_seen_behind_a_short_one_of_the_same_name():
    body = "\n".join(f"        x{i} = {i}" for i in range(61))
    source = (f"class A:\n    def step(self):\n{body}\n        return 0\n"
              "class B:\n    def step(self):\n        return 0\n")
    assert function_sizes(source)["step"][0] > MAX_LINES
