"""Time the README's command table on this machine and write the times into its "run time" column.

Each row's command runs as a fresh child process (imports included, as a user runs it) in the
repository, its outputs sent to a temporary folder, one after the other; the wall time is taken with the machine's load average
(1 min, sampled before and after) and its CPU count and model. With ``--write`` the README's time
column and the footnote's measurement line are rewritten from these numbers (never edited by hand);
without it the table is printed only.

    python experiments/bench_readme.py                 # every row (~10 min on 2 shared cores)
    python experiments/bench_readme.py --rows lab      # the rows whose command contains "lab"
    python experiments/bench_readme.py --write         # and rewrite README.md's column and footnote
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: A table row: | `command` | files | time |
ROW = re.compile(r"^\| `(?P<cmd>(?:run|analyze|python -m flexarm_mj\.sweep) [^`]*)` \| (?P<files>.*) \| (?P<time>[^|]*) \|$",
                 re.M)
#: The footnote's measurement sentence, rewritten by --write.
FOOT = re.compile(r"Measured (?:on a\s+2-core machine|by `experiments/bench_readme\.py` on)[^:]*:", re.S)


def argv_of(cmd: str, out: Path) -> list[str]:
    """The child's argv for a row's command, its outputs sent to ``out``."""
    words = shlex.split(cmd)
    if words[0] == "run":
        words = ["-m", "flexarm_mj.run", *words[1:]]
    elif words[0] == "analyze":
        words = ["-m", "flexarm_mj", "analyze", *words[1:]]
    else:
        words = words[1:]                      # python -m flexarm_mj.sweep …
    if "--out" in words:
        k = words.index("--out")
        words[k + 1] = str(out / Path(words[k + 1]).name)
    else:
        words += ["--out", str(out)]
    return [sys.executable, *words]


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores ({model})"


def fmt(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 100 else f"{seconds / 60:.1f} min"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", default=None, help="time only the rows whose command contains this text")
    ap.add_argument("--write", action="store_true", help="rewrite README.md's time column and footnote")
    args = ap.parse_args(argv)
    text = README.read_text()
    rows = [m for m in ROW.finditer(text) if args.rows is None or args.rows in m["cmd"]]
    if not rows:
        print("no README row matches", file=sys.stderr)
        return 2
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    times, loads = {}, []
    for m in rows:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = argv_of(m["cmd"], Path(tmp))
            loads.append(os.getloadavg()[0])
            t0 = time.perf_counter()
            rc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)       # in the repository: the README's paths are its
            wall = time.perf_counter() - t0
            loads.append(os.getloadavg()[0])
        if rc.returncode != 0:
            print(f"{m['cmd']}: exit {rc.returncode}: {rc.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
            return 1
        times[m["cmd"]] = wall
        print(f"{fmt(wall):>8}  {m['cmd']}", flush=True)
    where = (f"Measured by `experiments/bench_readme.py` on {machine()} at load average "
             f"{min(loads):.0f}–{max(loads):.0f} (1 min, other jobs sharing it):")
    print(where)
    if args.write:
        def row(m):
            if m["cmd"] not in times:
                return m[0]
            return f"| `{m['cmd']}` | {m['files']} | {fmt(times[m['cmd']])} |"
        new = ROW.sub(row, text)
        if args.rows is None:
            new, n = FOOT.subn(where, new, count=1)
            if n != 1:
                print("README footnote's measurement sentence not found; column written only", file=sys.stderr)
        README.write_text(new)
        print(f"written: {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
