"""``method="auto"`` on the 20 extreme scenes, beside the methods that completed each in the stability study.

Runs ``pm.solve(scene, method="auto")`` on every scene of
``polyseg_mol.studies.extreme_scenes()``, in this one process, one scene
after another, each under a time limit (``--limit``, default 120 s, through
SIGALRM: a scene past it counts as failed).  Per scene it prints the chain
``auto`` tried (each attempt's method and status), its outcome (the method
that succeeded and the run's stability class: ``ok``, ``mass``,
``partition``, ``negative``, as the stability study classifies a completed
run), its wall time, and the methods that completed the scene (any class
but ``solver_error``, ``timeout``, ``crashed``) in the stability study's
table, comparisons/figures/stability_extremes.csv.  The target: ``auto``
succeeds wherever one of them did.

    python comparisons/auto_extremes.py [--limit 120] [--csv figures/auto_extremes.csv]
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import signal
import time

import polyseg_mol as pm
from polyseg_mol.studies import extreme_scenes
from polyseg_mol.studies._stability import classify

HERE = pathlib.Path(__file__).parent
STABILITY = HERE / "figures" / "stability_extremes.csv"
FAILED = ("solver_error", "timeout", "crashed", "nan")


class SceneTimeout(Exception):
    """The scene ran past ``--limit``."""


def completed_in_study(path=STABILITY) -> dict[str, list[str]]:
    """Scene -> the methods whose run completed it in the stability study's table."""
    done: dict[str, list[str]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            done.setdefault(row["scene"], [])
            if row["class"] not in FAILED:
                done[row["scene"]].append(row["method"])
    return done


def _alarm(signum, frame):
    raise SceneTimeout


def run_scene(scene, limit: float) -> dict:
    """One ``auto`` solve: its outcome, chain and wall time."""
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, limit)
    start = time.perf_counter()
    try:
        result = pm.solve(scene, method="auto")
    except pm.SolverError as exc:
        return {"outcome": "failed", "class": "solver_error", "chain": _chain(exc.attempts),
                "wall": time.perf_counter() - start}
    except SceneTimeout:
        return {"outcome": "failed", "class": "timeout", "chain": f"(past {limit:g} s)",
                "wall": time.perf_counter() - start}
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    wall = time.perf_counter() - start
    record = {"status": "ok", "message": "", "values": result.invariants}
    return {"outcome": result.method, "class": classify(record), "chain": _chain(result.choice.attempts),
            "wall": wall}


def _chain(attempts) -> str:
    return " > ".join(f"{a.method} {a.status}" for a in attempts)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=float, default=120.0, help="seconds per scene")
    parser.add_argument("--csv", default=None, help="also write the table here")
    args = parser.parse_args(argv)
    study = completed_in_study()
    rows = []
    total = time.perf_counter()
    for name, scene in extreme_scenes().items():
        row = {"scene": name, **run_scene(scene, args.limit), "study": ", ".join(study.get(name, [])) or "none"}
        rows.append(row)
        print(f"{name:28} {row['outcome']:>13} {row['class']:>12} {row['wall']:7.2f} s  chain: {row['chain']}  "
              f"| study completed: {row['study']}", flush=True)
    met = sum(1 for r in rows if r["study"] == "none" or r["outcome"] != "failed")
    missed = [r["scene"] for r in rows if r["study"] != "none" and r["outcome"] == "failed"]
    some = sum(1 for r in rows if r["study"] != "none")
    won = sum(1 for r in rows if r["study"] != "none" and r["outcome"] != "failed")
    print(f"auto succeeded on {won} of the {some} scenes some method completed in the study; "
          f"target met on {met} of {len(rows)} scenes{'; missed: ' + ', '.join(missed) if missed else ''}; "
          f"{time.perf_counter() - total:.0f} s in all")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=["scene", "outcome", "class", "wall", "chain", "study"])
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
