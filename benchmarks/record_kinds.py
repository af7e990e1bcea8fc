"""Compile time, cache behaviour and call cost of one kernel taking its plumbing four ways.

    python benchmarks/record_kinds.py [--runs 3] [--variants abcd]

The kernel stands in for the plant's extended RK4 as it was (``_rk4_extended`` with 18
arguments: 12 arrays, floats, an int and a bool; a few loops of arithmetic over them) and
takes them (a) as 18 positional arguments, (b) as one ``typing.NamedTuple``, (c) as one numpy
structured record (the arrays as sub-array fields of fixed shape), (d) as one
``numba.experimental.structref``. Each variant is compiled in a fresh process on an empty
numba cache (cold), then loaded in a second process from that cache (warm;
``NUMBA_DEBUG_CACHE=1`` tells whether it loaded rather than compiled). The compile time is the
module's import (a structref's proxy compiles its constructor then) plus the first calls of
the kernel and of a compiled loop calling it; the call cost is the mean of 20,000 calls from
Python and of one compiled loop making 20,000 calls. Prints a Markdown table (medians over
``--runs`` process pairs).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap

KERNEL = '''
import time, numpy as np, numba
from numba import njit
from typing import NamedTuple

def body(c, s0, omega0, cmd, tau, tau_down, rate_limit, motor_on, mix, spin, geom, aero,
         fe, wb, h, n, wind, drag):
    s = s0.copy()
    k = np.empty(12)
    for step in range(n):
        for i in range(12):
            acc = c[i % c.shape[0]] * s[i] + fe[i % 3] + wb[i % 6] + wind[step, i % 3] * drag[i % 3]
            for j in range(4):
                acc += mix[j, i % 4] * cmd[j] * spin[j] + geom[j, i % 3] * aero[i % 6] * omega0[j]
            if motor_on:
                acc -= (acc - s[i]) * h / (tau + tau_down) if rate_limit > 0.0 else 0.0
            k[i] = acc
        for i in range(12):
            s[i] = s[i] + h * k[i]
    return s
'''

BY_ATTRIBUTE = '''
@njit(cache=True)
def kernel(rec):
    r = RECORD
    return body_j(r.c, r.s0, r.omega0, r.cmd, r.tau, r.tau_down, r.rate_limit, r.motor_on,
                  r.mix, r.spin, r.geom, r.aero, r.fe, r.wb, r.h, r.n, r.wind, r.drag)

@njit(cache=True)
def loop(rec, calls):
    total = 0.0
    for _ in range(calls):
        total += kernel(rec)[0]
    return total

def call(rec):
    return kernel(rec)
'''
"""The kernel, loop and call of the variants that read their record's fields by name
(``RECORD``: the named tuple and the structref are the record, a structured array's
first element is)."""

VARIANTS = {
    "a": '''
@njit(cache=True)
def kernel(c, s0, omega0, cmd, tau, tau_down, rate_limit, motor_on, mix, spin, geom, aero,
           fe, wb, h, n, wind, drag):
    return body_j(c, s0, omega0, cmd, tau, tau_down, rate_limit, motor_on, mix, spin, geom,
                  aero, fe, wb, h, n, wind, drag)

@njit(cache=True)
def loop(args, calls):
    total = 0.0
    for _ in range(calls):
        total += kernel(*args)[0]
    return total

def call(args):
    return kernel(*args)
def pack(args):
    return args
''',
    "b": '''
class Rk4Args(NamedTuple):
    c: np.ndarray
    s0: np.ndarray
    omega0: np.ndarray
    cmd: np.ndarray
    tau: float
    tau_down: float
    rate_limit: float
    motor_on: bool
    mix: np.ndarray
    spin: np.ndarray
    geom: np.ndarray
    aero: np.ndarray
    fe: np.ndarray
    wb: np.ndarray
    h: float
    n: int
    wind: np.ndarray
    drag: np.ndarray

''' + BY_ATTRIBUTE.replace("RECORD", "rec") + '''def pack(args):
    return Rk4Args(*args)
''',
    "c": '''
DTYPE = np.dtype([("c", "f8", 20), ("s0", "f8", 12), ("omega0", "f8", 4), ("cmd", "f8", 4),
                  ("tau", "f8"), ("tau_down", "f8"), ("rate_limit", "f8"), ("motor_on", "b1"),
                  ("mix", "f8", (4, 4)), ("spin", "f8", 4), ("geom", "f8", (4, 3)),
                  ("aero", "f8", 6), ("fe", "f8", 3), ("wb", "f8", 6), ("h", "f8"),
                  ("n", "i8"), ("wind", "f8", (5, 3)), ("drag", "f8", 3)], align=True)

''' + BY_ATTRIBUTE.replace("RECORD", "rec[0]") + '''def pack(args):
    rec = np.zeros(1, DTYPE)
    for name, value in zip(DTYPE.names, args):
        rec[name][0] = value
    return rec
''',
    "d": '''
from numba.core import types
from numba.experimental import structref

@structref.register
class Rk4Type(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)

class Rk4(structref.StructRefProxy):
    pass

NAMES = ("c", "s0", "omega0", "cmd", "tau", "tau_down", "rate_limit", "motor_on", "mix",
         "spin", "geom", "aero", "fe", "wb", "h", "n", "wind", "drag")
structref.define_proxy(Rk4, Rk4Type, list(NAMES))

''' + BY_ATTRIBUTE.replace("RECORD", "rec") + '''def pack(args):
    return Rk4(*args)
''',
}

DRIVER = '''
import sys, time, json, numpy as np
sys.path.insert(0, HERE)
t0 = time.perf_counter()
import mod_VARIANT as m
imported = time.perf_counter() - t0
rng = np.random.default_rng(0)
args = (rng.random(20), rng.random(12), rng.random(4), rng.random(4), 0.05, 0.06, 1.0, True,
        rng.random((4, 4)), np.array([1.0, -1.0, 1.0, -1.0]), rng.random((4, 3)), rng.random(6),
        rng.random(3), rng.random(6), 0.004, 5, rng.random((5, 3)), rng.random(3))
packed = m.pack(args)
t0 = time.perf_counter()
first = m.call(packed)
m.loop(packed, 1)
compile_s = time.perf_counter() - t0
calls = 20000
t0 = time.perf_counter()
for _ in range(calls):
    m.call(packed)
python_us = (time.perf_counter() - t0) / calls * 1e6
t0 = time.perf_counter()
m.loop(packed, calls)
loop_us = (time.perf_counter() - t0) / calls * 1e6
print("RESULT " + json.dumps({"import": imported, "compile": imported + compile_s,
                              "python_us": python_us, "loop_us": loop_us,
                              "value": float(first[0])}))
'''


def one(variant: str, folder: str, cache: str) -> tuple[dict, str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, NUMBA_DEBUG_CACHE="1")
    code = DRIVER.replace("HERE", repr(folder)).replace("VARIANT", variant)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    result = json.loads(out.split("RESULT ", 1)[1])
    return result, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--variants", default="abcd", help="which of a, b, c, d to measure")
    args = parser.parse_args(argv)
    rows = {}
    for variant, source in VARIANTS.items():
        if variant not in args.variants:
            continue
        cold, warm, loaded = [], [], []
        for _ in range(args.runs):
            with tempfile.TemporaryDirectory() as folder:
                cache = os.path.join(folder, "cache")
                with open(os.path.join(folder, f"mod_{variant}.py"), "w") as f:
                    f.write(KERNEL + "body_j = njit(cache=True, inline='always')(body)\n"
                            + textwrap.dedent(source))
                first, _ = one(variant, folder, cache)
                second, log = one(variant, folder, cache)
                cold.append(first)
                warm.append(second)
                loaded.append(log.count("data loaded") >= 2 and "data saved" not in log)
        med = {key: statistics.median(r[key] for r in cold) for key in cold[0]}
        wmed = {key: statistics.median(r[key] for r in warm) for key in warm[0]}
        rows[variant] = (med, wmed, all(loaded), {r["value"] for r in cold + warm})
    print("| variant | cold: import + first call (s) | warm: the same on the cache (s) |"
          " cache hit | call from Python (us) | call in a compiled loop (us) |\n"
          "|---|---|---|---|---|---|")
    names = {"a": "(a) positional, 18 args", "b": "(b) typing.NamedTuple",
             "c": "(c) structured record", "d": "(d) structref"}
    for variant, (med, wmed, hit, values) in rows.items():
        print(f"| {names[variant]} | {med['compile']:.2f} | {wmed['compile']:.3f} | "
              f"{'yes' if hit else 'NO'} | {wmed['python_us']:.2f} | {wmed['loop_us']:.3f} |")
    print("same result:", len(set().union(*(r[3] for r in rows.values()))) == 1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
