"""Campaign speed: a windy run against a calm one, and 2 local workers against 1.

    python benchmarks/campaign.py [--runs 6] [--duration 10]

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

with the machine and its load average before and after (benchmarks/machine_info.py). Every
campaign runs into a fresh temporary folder. Targets (issue 10): windy <= 1.3 x calm; two
workers >= 1.35 x one on a 2-core machine.
"""

import argparse
import resource
import tempfile
import time
from pathlib import Path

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
    args = parser.parse_args()
    print(machine())
    print(f"load average before: {load_average()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        calm = campaign_file(tmp, "calm", args.runs, args.duration, None)
        windy = campaign_file(tmp, "windy", args.runs, args.duration, 6.0)
        calm_1 = timed(calm, tmp / "calm_1", 1)
        windy_1 = timed(windy, tmp / "windy_1", 1)
        sampled = campaign_file(tmp, "sampled", args.runs, args.duration, 6.0, drag_update="sampled")
        sampled_1 = timed(sampled, tmp / "sampled_1", 1)
        calm_2 = timed(calm, tmp / "calm_2", 2)
    n = f"{args.runs} runs of {args.duration:g} s of case A"
    print(f"\ncampaigns of {n} (wall | CPU of the workers):")
    print(f"  calm, 1 worker       {calm_1[0]:7.2f} s | {calm_1[1]:7.2f} s")
    print(f"  windy, 1 worker      {windy_1[0]:7.2f} s | {windy_1[1]:7.2f} s")
    print(f"  windy, sampled drag  {sampled_1[0]:7.2f} s | {sampled_1[1]:7.2f} s")
    print(f"  calm, 2 workers      {calm_2[0]:7.2f} s | {calm_2[1]:7.2f} s")
    print(f"  windy / calm         {windy_1[0] / calm_1[0]:7.2f}   | {windy_1[1] / calm_1[1]:7.2f}    (target <= 1.3)")
    print(f"  sampled / calm       {sampled_1[0] / calm_1[0]:7.2f}   | {sampled_1[1] / calm_1[1]:7.2f}")
    print(f"  2 workers / 1: speed-up {calm_1[0] / calm_2[0]:.2f} on wall time (target >= 1.35)")
    print(f"load average after: {load_average()}")


if __name__ == "__main__":
    main()
