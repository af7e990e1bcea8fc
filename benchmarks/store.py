"""The campaign store at scale: 100,000 short flights on 2 workers, then killed and resumed.

    python benchmarks/store.py [--flights 100000] [--workers 2] [--duration 10]
                               [--summaries 3] [--no-warm]

Prints: wall time of the uninterrupted campaign, files in the store after it (it compacts
itself at the end), peak memory (RSS) of the driver and of the largest worker, the time of
a summary of the whole store (pyarrow streaming, as ``sweep`` does; DuckDB's same query
beside it; the median over ``--summaries`` fresh processes; ``quadmpc sweep --limit 0``,
which lists the stored ids and rewrites the summary, in a fresh process), and then the same
campaign interrupted twice by SIGKILL (first a worker and then the driver, then the driver
again) and resumed: row count and values against the uninterrupted run. Flights: the
paper's lpv-mpc on the paper plant (circle, disturbed), the cheapest compiled flight.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadmpc.cli_arguments import whole_number

_DRIVER = """
import json, resource, sys, time
from pathlib import Path
from quadmpc.experiments.campaign import load_campaign
from quadmpc.experiments.sweep import sweep
campaign = load_campaign(sys.argv[1])
t0 = time.perf_counter()
result = sweep(campaign, Path(sys.argv[2]), workers=int(sys.argv[3]), progress=False)
wall = time.perf_counter() - t0
print(json.dumps({"flights": result.stored, "wall": wall, "files": len(result.store.files()),
                  "parent_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "worker_mib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""

_SUMMARY = """
import json, sys, time
from pathlib import Path
t0 = time.perf_counter()
from quadmpc.experiments.campaign import SUMMARY_COLUMNS, Tally, load_campaign
from quadmpc.experiments.store import ResultStore
from quadmpc.experiments.sweep import campaign_filter
campaign = load_campaign(sys.argv[1])
store = ResultStore(Path(sys.argv[2]))
t1 = time.perf_counter()
tally = Tally()
for batch in store.dataset().to_batches(columns=list(SUMMARY_COLUMNS),
                                        filter=campaign_filter(campaign)):
    tally.add(batch)
summary = tally.summary(campaign.grid)
t2 = time.perf_counter()
out = {"pyarrow_s": t2 - t1, "rows": int(summary["flights"].sum())}
try:
    import duckdb
    files = [str(p) for p in store.files()]
    t3 = time.perf_counter()
    duckdb.sql(
        "SELECT scenario, controller, wind, fault, count(*) AS flights, "
        "avg((status <> 'ok')::DOUBLE) AS failure_rate, "
        "avg(rmse_3d) FILTER (status = 'ok') AS mean, "
        "quantile_cont(rmse_3d, 0.95) FILTER (status = 'ok') AS p95, "
        "max(rmse_3d) FILTER (status = 'ok') AS max "
        f"FROM read_parquet({files!r}) GROUP BY ALL").fetchall()
    out["duckdb_s"] = time.perf_counter() - t3
except ImportError:
    pass
print(json.dumps(out))
"""


def env() -> dict:
    """The environment of the processes it starts: the quadmpc this script imports (the
    installed package; the checkout's ``src`` where none is), so that they load that
    package's compiled kernels instead of compiling a fresh checkout's (the suite's smoke
    run of this script, after a fresh install: 6 min of compiling under load)."""
    try:
        import quadmpc
        root = Path(quadmpc.__file__).resolve().parents[1]
    except ImportError:
        root = Path(__file__).resolve().parents[1] / "src"
    return {**os.environ, "PYTHONPATH": str(root), "OPENBLAS_NUM_THREADS": "1"}


def write_campaign(folder: Path, flights: int, duration: float) -> Path:
    path = folder / "store-bench.toml"
    path.write_text(f'name = "store-bench"\nseeds = {flights}\nduration = {duration}\n'
                    '[grid]\ncontroller = ["lpv-mpc"]\nscenario = ["circle-disturbed"]\n')
    return path


def python(code: str, *args) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], check=True,
                         capture_output=True, text=True, env=env()).stdout
    return json.loads(out.strip().splitlines()[-1])


def stored(out: Path) -> int:
    from quadmpc.experiments.store import ResultStore

    return ResultStore(out).count()


def children(pid: int) -> list[int]:
    try:
        return [int(c) for c in open(f"/proc/{pid}/task/{pid}/children").read().split()]
    except OSError:
        return []


def interrupted_run(campaign: Path, out: Path, workers: int, kill_at: int,
                    kill_worker_after: float | None) -> dict:
    """Start the CLI sweep, SIGKILL it once ``kill_at`` rows are stored (and one of its
    workers ``kill_worker_after`` seconds after the start); returns what the kill left."""
    cmd = [sys.executable, "-m", "quadmpc.cli", "sweep", str(campaign), "--out", str(out),
           "--workers", str(workers), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=env())
    killed_worker, start = None, time.perf_counter()
    while proc.poll() is None and stored(out) < kill_at:
        if kill_worker_after is not None and killed_worker is None \
                and time.perf_counter() - start >= kill_worker_after and children(proc.pid):
            killed_worker = children(proc.pid)[0]
            os.kill(killed_worker, signal.SIGKILL)
        time.sleep(0.2)
    finished = proc.poll() is not None
    if not finished:
        os.kill(proc.pid, signal.SIGKILL)
    err = proc.communicate(timeout=120)[1]
    time.sleep(1.5)  # the workers notice the driver is gone (they poll every second)
    return {"rows_after_kill": stored(out), "finished_before_kill": finished,
            "worker_killed": killed_worker is not None,
            "pool_restarted": "restarting the pool" in err}


def compare(a: Path, b: Path) -> tuple[int, int, bool]:
    from quadmpc.experiments.store import ResultStore
    from quadmpc.experiments.sweep import TIMING_COLUMNS

    ra, rb = ResultStore(a).read(), ResultStore(b).read()
    ra, rb = (r.drop(columns=list(TIMING_COLUMNS)) for r in (ra, rb))
    same = len(ra) == len(rb) and ra.equals(rb)
    return len(ra), int(rb["flight_id"].nunique()), same


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=100_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--summaries", type=whole_number(1), default=3,
                        help="fresh processes timing the store's summary (the median)")
    parser.add_argument("--warm", action=argparse.BooleanOptionalAction, default=True,
                        help="load (or compile) the kernels in an untimed sweep first "
                             "(the suite's smoke run leaves it out: it reads no timing)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as tmp:
        tmp = Path(tmp)
        campaign = write_campaign(tmp, args.flights, args.duration)
        if args.warm:  # compile (or load) the kernels once, untimed
            (tmp / "warm").mkdir()
            python(_DRIVER, write_campaign(tmp / "warm", 4, 2.0), tmp / "warm" / "out", 1)
        full = python(_DRIVER, campaign, tmp / "full", args.workers)
        print(f"## Store: {args.flights:,} flights x {args.duration:g} s, "
              f"{args.workers} workers\n")
        print(f"uninterrupted: {full['wall']:.1f} s wall "
              f"({full['flights'] / full['wall']:.0f} flights/s), {full['flights']:,} rows, "
              f"{full['files']} files after compaction; peak RSS driver "
              f"{full['parent_mib']:.0f} MiB, largest worker {full['worker_mib']:.0f} MiB")
        summaries = [python(_SUMMARY, campaign, tmp / "full") for _ in range(args.summaries)]
        med = statistics.median(s["pyarrow_s"] for s in summaries)
        line = (f"summary of the whole store (median of {len(summaries)} fresh processes): "
                f"pyarrow {med:.2f} s")
        if "duckdb_s" in summaries[0]:
            line += f", DuckDB {statistics.median(s['duckdb_s'] for s in summaries):.2f} s"
        print(line)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "quadmpc.cli", "sweep", str(campaign), "--out",
                        str(tmp / "full"), "--limit", "0", "--quiet"], check=True,
                       stdout=subprocess.DEVNULL, env=env())
        print(f"quadmpc sweep --limit 0 (list the stored ids, summary, figures, report): "
              f"{time.perf_counter() - t0:.1f} s\n")
        out = tmp / "killed"
        t0 = time.perf_counter()
        first = interrupted_run(campaign, out, args.workers, args.flights * 3 // 10,
                                0.1 * full["wall"])
        second = interrupted_run(campaign, out, args.workers, args.flights * 6 // 10, None)
        final = python(_DRIVER, campaign, out, args.workers)
        rows, unique, same = compare(tmp / "full", out)
        print(f"interrupted twice by SIGKILL and resumed ({time.perf_counter() - t0:.1f} s "
              f"in all): first kill {first}, second kill {second}; resumed run flew the rest "
              f"in {final['wall']:.1f} s, {final['files']} files")
        print(f"rows {rows:,} (uninterrupted) vs {final['flights']:,} (resumed), "
              f"{unique:,} distinct ids; values equal to the uninterrupted run "
              f"(all but the timing columns): {same}")


if __name__ == "__main__":
    main()
