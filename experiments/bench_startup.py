"""Start-up cost of every command-line tool: ``--help`` and an argument error, as whole processes,
against the yardstick ``python -c "import numpy, argparse"`` measured in the same run.

The commands run in turn (yardstick, then each tool, round after round), so that a drift of the
machine's speed hits all of them alike; the table gives each one's median wall time over the
rounds and its median ratio to the yardstick of the same round. The target is a ratio ≤ 3.

    python experiments/bench_startup.py            # 7 rounds
    python experiments/bench_startup.py --rounds 15
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

YARDSTICK = ["-c", "import numpy, argparse"]
TOOLS = ("flexarm_mj.run", "flexarm_mj.sweep", "flexarm_mj.mjcf", "flexarm_mj.view", "flexarm_mj.cli.analyze", "flexarm_mj.cli.identify")
LIMIT = 3.0


def wall(args: list[str]) -> float:
    """Wall time [s] of ``python ARGS`` as a whole process (output discarded)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7, help="rounds of every command (default 7)")
    args = ap.parse_args(argv)
    commands = {"yardstick": YARDSTICK}
    for tool in TOOLS:
        commands[f"{tool} --help"] = ["-m", tool, "--help"]
        commands[f"{tool} --bad-flag"] = ["-m", tool, "--bad-flag"]
    for cmd in commands.values():      # warm-up: the file cache, .pyc files
        wall(cmd)
    times = {name: [] for name in commands}
    ratios = {name: [] for name in commands}
    for _ in range(args.rounds):
        base = wall(YARDSTICK)
        times["yardstick"].append(base)
        ratios["yardstick"].append(1.0)
        for name, cmd in commands.items():
            if name != "yardstick":
                t = wall(cmd)
                times[name].append(t)
                ratios[name].append(t / base)
    print(f"{args.rounds} rounds; ratio = wall / yardstick of the same round (median); limit {LIMIT:g}\n")
    print(f"{'command':34} {'median wall [s]':>15} {'ratio':>7} {'max ratio':>9}")
    worst = 0.0
    for name in commands:
        r = statistics.median(ratios[name])
        worst = max(worst, r)
        print(f"{name:34} {statistics.median(times[name]):15.3f} {r:7.2f} {max(ratios[name]):9.2f}")
    print(f"\nworst median ratio {worst:.2f} ({'within' if worst <= LIMIT else 'above'} the limit of {LIMIT:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
