"""The gravity walk's cost and accuracy on a Hernquist sphere of 10^5 particles (two softenings).

    NUMBA_NUM_THREADS=1 PYTHONPATH=SRC python3 benchmarks/walk_precision.py [--save FILE.npz]

Prints the wall time of ``tree_accelerations`` (median of 5) with every particle, 5,000 and 200
random particles as targets, and the relative force error against direct summation for 3,000
random targets (median, 90 %, 99 %, max).  ``--save`` writes the accelerations and potentials of
every particle, so that two source trees' walks can be compared particle by particle
(``--compare A.npz B.npz``).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def hernquist_set(n: int = 100_000, seed: int = 3):
    """Positions (Hernquist radii, truncated at 50 scale radii), equal masses summing to 1, and
    softenings 0.005 / 0.01 chosen at random."""
    rng = np.random.default_rng(seed)
    radius = np.minimum(1.0 / (1.0 / np.sqrt(rng.random(n)) - 1.0), 50.0)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    return direction * radius[:, None], np.full(n, 1.0 / n), rng.choice([0.005, 0.01], n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--save", help="write every particle's acceleration and potential to this .npz")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two saved .npz files and exit")
    args = parser.parse_args()
    if args.compare:
        a, b = (np.load(name) for name in args.compare)
        acc = np.linalg.norm(a["acc"] - b["acc"], axis=1) / np.linalg.norm(b["acc"], axis=1)
        pot = np.abs(a["pot"] - b["pot"]) / np.abs(b["pot"])
        for label, d in (("acceleration", acc), ("potential", pot)):
            print(f"{label}: relative difference median {np.median(d):.2e}, 99 % {np.percentile(d, 99):.2e}, "
                  f"max {d.max():.2e}")
        return

    from disph.gravity import build_gravity_tree, direct_accelerations, tree_accelerations

    x, m, eps = hernquist_set()
    tree, moments = build_gravity_tree(x, m, eps)
    acc, pot = tree_accelerations(tree, moments, x, m, eps)  # compiles
    rng = np.random.default_rng(4)
    for label, targets in (("every particle", None), ("5,000 targets", rng.choice(x.shape[0], 5000, replace=False)),
                           ("200 targets", rng.choice(x.shape[0], 200, replace=False))):
        walls = []
        for _ in range(5):
            start = time.perf_counter()
            tree_accelerations(tree, moments, x, m, eps, active=targets)
            walls.append(time.perf_counter() - start)
        print(f"walk, {label}: {1e3 * statistics.median(walls):.1f} ms (median of 5)")
    sample = rng.choice(x.shape[0], 3000, replace=False)
    ref, _ = direct_accelerations(x, m, eps, targets=sample)
    error = np.linalg.norm(acc[sample] - ref, axis=1) / np.linalg.norm(ref, axis=1)
    print(f"force error against direct summation (3,000 targets): median {np.median(error):.2e}, "
          f"90 % {np.percentile(error, 90):.2e}, 99 % {np.percentile(error, 99):.2e}, max {error.max():.2e}")
    if args.save:
        np.savez(args.save, acc=acc, pot=pot)


if __name__ == "__main__":
    main()
