"""`drake-pfl reproduce` as a user first meets it and as it runs again: wall and CPU time.

    python benchmarks/reproduce.py [--rounds 1] [--jobs N]

Each round runs the whole `reproduce` (every scenario, `--force`) twice in a fresh process, into
a fresh temporary folder:

  fresh install   numba's cache empty (NUMBA_CACHE_DIR a new folder): every kernel is compiled,
                  as on the first run after `pip install`
  cache warm      the same cache folder again: the kernels are loaded

and prints for each the wall time, the CPU time of the command and its workers (RUSAGE_CHILDREN),
the CPU time over the wall time (2.0 is both cores busy throughout), and the share of the
machine's CPU time its host took away while it ran (steal, from /proc/stat: on a shared VM the
same run takes longer when the host is busy; an idle machine shows 0-2 %). The target (issue 10):
at most 150 s on an idle 2-core machine. With the machine (benchmarks/machine_info.py) and its
load average before and after.
"""

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine_info import load_average, machine

TARGET_S = 150.0


def cpu_ticks() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs, or None where /proc/stat is missing."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal guest guest_nice (guest is in user already)
    return fields[7], sum(fields[:8])


def run(out: Path, cache: Path, jobs: int | None) -> dict:
    command = [sys.executable, "-c", "import sys; from drake_pfl.apps.entry import main; sys.exit(main())"]
    command += ["reproduce", "--force", "--out", str(out)] + ([] if jobs is None else ["--jobs", str(jobs)])
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    before, ticks = resource.getrusage(resource.RUSAGE_CHILDREN), cpu_ticks()
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after, ticks_after = resource.getrusage(resource.RUSAGE_CHILDREN), cpu_ticks()
    if done.returncode != 0:
        raise SystemExit(f"reproduce failed ({done.returncode}):\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    steal = None
    if ticks is not None and ticks_after is not None and ticks_after[1] > ticks[1]:
        steal = (ticks_after[0] - ticks[0]) / (ticks_after[1] - ticks[1])
    return dict(wall=wall, cpu=cpu, steal=steal, headline=done.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=None, help="reproduce --jobs (default: its own)")
    args = parser.parse_args()
    print(f"machine: {machine()}; load average {load_average()}")
    print("  round  run              wall [s]  CPU [s]  CPU / wall  host steal")
    rows = {"fresh install": [], "cache warm": []}
    for r in range(args.rounds):
        with tempfile.TemporaryDirectory(prefix="drake-pfl-bench-") as folder:
            cache = Path(folder) / "numba_cache"
            for name in rows:
                m = run(Path(folder) / name.replace(" ", "_"), cache, args.jobs)
                rows[name].append(m)
                steal = "unknown" if m["steal"] is None else f"{100 * m['steal']:.0f} %"
                share = m["cpu"] / m["wall"]
                print(f"  {r + 1:5d}  {name:15s} {m['wall']:9.1f} {m['cpu']:8.1f} {share:11.2f}  {steal:>10s}")
    print(f"  headline of the last run: {m['headline']}")
    for name, ms in rows.items():
        best = min(m["wall"] for m in ms)
        verdict = "met" if best <= TARGET_S else "NOT met"
        print(f"target <= {TARGET_S:g} s wall ({name}): best {best:.1f} s, {verdict}")
    print(f"machine load average after: {load_average()}")


if __name__ == "__main__":
    main()
