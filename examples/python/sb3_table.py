"""Prints the rows of ``sb3_baseline.py``'s CSV as a Markdown table (the one in RESULTS.md).

    python examples/python/sb3_table.py examples/python/results.csv
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

WORLD_ORDER = ["Round", "Maze", "Circuit2", "Circuit1"]


def steps_k(text: str) -> str:
    return f"{int(text) // 1000}K" if text else "-"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("csv", type=Path)
    rows = list(csv.DictReader(p.parse_args().csv.open(newline="")))
    rows.sort(key=lambda r: (r["algo"], int(r["seed"]), WORLD_ORDER.index(r["world"])))
    print("| algo | world | seed | first perfect test: steps | wall time | "
          "3 perfect in a row: steps | wall time | budget | train steps/s | perfect tests | "
          "last test reward |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        within = f"none within {steps_k(r['budget'])}"
        fp = steps_k(r["steps_to_first_perfect"]) if r["steps_to_first_perfect"] else within
        sv = steps_k(r["steps_to_solve"]) if r["steps_to_solve"] else within
        fpw = f"{r['wall_s_to_first_perfect']} s" if r["wall_s_to_first_perfect"] else "-"
        svw = f"{r['wall_s_to_solve']} s" if r["wall_s_to_solve"] else "-"
        tests = [t.split(":") for t in r["tests"].split()]  # step:reward:crashes
        perfect = sum(1 for t in tests if t[2] == "0")
        last = f"{tests[-1][1]} ({tests[-1][2]} crashes)" if tests else "-"
        print(f"| {r['algo'].upper()} | {r['world']} | {r['seed']} | {fp} | {fpw} | {sv} | "
              f"{svw} | {steps_k(r['budget'])} | {r['train_steps_per_s']} | {perfect} of {len(tests)} | "
              f"{last} |")


if __name__ == "__main__":
    main()
