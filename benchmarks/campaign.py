"""Campaign speed: a windy run against a calm one, and 2 local workers against 1.

    python benchmarks/campaign.py [--runs 6] [--duration 10] [--repeats 3]

Campaigns around case A (diagrams/case_a.yaml, PFL-C, true state) of `--runs` runs of
`--duration` s each, identical but for the wind: none (calm), or a steady 6 m/s towards +x over
the whole run (windy: the drag on platform and load at every derivative evaluation, the
default `wind.drag_update: continuous`; and windy, sampled: `drag_update: sampled`, the drag
held over each controller period). Printed:

  windy / calm    wall time of the windy campaign over the calm one, one worker, and the CPU
                  time of that worker process (RUSAGE_CHILDREN) over the calm one's; for both
                  drag updates
  2 / 1 workers   the calm campaign's wall time on one worker over that on two (a speed-up;
                  the machine's cores bound it)

The four campaigns run in turn, `--repeats` rounds: each ratio is printed as the median of the
rounds' own ratios (the campaigns of a round back to back, so a slow spell of the host tends to
hit a round whole) and from the best time of each. A single round's figures move by more than
the target's margin on this shared host (1.14 and 1.51 back to back).

with the machine and its load average before and after (benchmarks/machine_info.py). Every
campaign runs into a fresh temporary folder. Targets (issue 10): windy <= 1.3 x calm; two
workers >= 1.35 x one on a 2-core machine.
"""

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
from machine_info import load_average, machine

from drake_pfl.studies.campaign import run_campaign

CASE_A = Path(__file__).resolve().parent.parent / "diagrams" / "case_a.yaml"


def campaign_file(
    folder: Path, name: str, runs: int, duration: float, wind_speed: float | None, drag_update: str = "continuous"
) -> Path:
    base = folder / f"{name}_base.yaml"  # case A with the drag update
    base.write_text(f"{CASE_A.read_text()}\nwind:\n  drag_update: {drag_update}\n")
    wind = (
        ""
        if wind_speed is None
        else f"  wind_speed: {{distribution: fixed, value: {wind_speed}}}\n"
        "  wind_direction_deg: {distribution: fixed, value: 0.0}\n"
    )
    path = folder / f"{name}.yaml"
    path.write_text(
        f"base: {base.name}\nruns: {runs}\nseed: 0\nduration: {duration}\nmax_final_abs_q: 1.0\nperturbations:\n{wind}"
        "  initial_q_std: 0.05\n"
    )
    return path


def timed(path: Path, out: Path, workers: int) -> tuple[float, float]:
    """(wall, CPU of the worker processes) of one campaign."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    rows = run_campaign(path, out, workers=workers, progress=lambda *_: None)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if any(r["diverged"] for r in rows):
        raise SystemExit(f"{path.name}: a run diverged: {[r['reason'] for r in rows]}")
    return wall, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=6)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument(
        "--repeats", type=int, default=3, help="rounds of the four campaigns, run in turn (medians and best kept)"
    )
    args = parser.parse_args()
    print(machine())
    print(f"load average before: {load_average()}")
    kinds = ("calm, 1 worker", "windy, 1 worker", "windy, sampled drag", "calm, 2 workers")
    rounds = []  # per round {kind: (wall, CPU)}: the four back to back, so a slow spell hits a round whole
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = {
            "calm, 1 worker": (campaign_file(tmp, "calm", args.runs, args.duration, None), 1),
            "windy, 1 worker": (campaign_file(tmp, "windy", args.runs, args.duration, 6.0), 1),
            "windy, sampled drag": (
                campaign_file(tmp, "sampled", args.runs, args.duration, 6.0, drag_update="sampled"),
                1,
            ),
        }
        files["calm, 2 workers"] = (files["calm, 1 worker"][0], 2)
        for k in range(args.repeats):
            rounds.append(
                {
                    kind: timed(path, tmp / f"{k}_{i}", workers)
                    for i, (kind, (path, workers)) in enumerate(files.items())
                }
            )
    n = f"{args.runs} runs of {args.duration:g} s of case A"
    print(f"\ncampaigns of {n}, {args.repeats} rounds of the four in turn (wall | CPU of the workers, best of each):")
    best = {kind: tuple(min(r[kind][j] for r in rounds) for j in (0, 1)) for kind in kinds}
    for kind in kinds:
        print(f"  {kind:20s} {best[kind][0]:7.2f} s | {best[kind][1]:7.2f} s")

    def ratios(num, den, j):
        return [r[num][j] / r[den][j] for r in rounds]

    for label, num, den, j, target in (
        ("windy / calm, CPU", "windy, 1 worker", "calm, 1 worker", 1, "(target <= 1.3)"),
        ("windy / calm, wall", "windy, 1 worker", "calm, 1 worker", 0, ""),
        ("sampled / calm, CPU", "windy, sampled drag", "calm, 1 worker", 1, ""),
    ):
        values = ratios(num, den, j)
        print(
            f"  {label:20s} median of the rounds {np.median(values):.2f} (range {min(values):.2f}-{max(values):.2f}); "
            f"best of each {best[num][j] / best[den][j]:.2f} {target}"
        )
    speedups = [r["calm, 1 worker"][0] / r["calm, 2 workers"][0] for r in rounds]
    print(
        f"  2 workers / 1: speed-up on wall time, median of the rounds {np.median(speedups):.2f} "
        f"(range {min(speedups):.2f}-{max(speedups):.2f}) (target >= 1.35)"
    )
    print(f"load average after: {load_average()}")


if __name__ == "__main__":
    main()
