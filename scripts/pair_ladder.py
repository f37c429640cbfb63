"""Pair the ladder runs of two levers by map and replicate, and test the difference in reactive runs.

    .venv/bin/python scripts/pair_ladder.py A=FILE.jsonl[:LEVER][,FILE.jsonl[:LEVER]...] B=...

Each side is a label and one or more result files of ``scripts/collect_ladder.py`` (rows with ``map``,
``seed``, ``lever``, ``behaviour``, ``return_mean``, ``reactivity_accuracy``), each optionally filtered to one
``lever``. A run's *replicate* is ``seed // 100`` (the ladder's convention: seed ``100 k + m`` on map ``m``),
so runs pair by ``(map, replicate)``; a pair key found twice on one side is an error. Printed: per replicate
the behaviour letters of both sides (R reactive, A avoid, T through, M mixed, in map order), then over all
complete pairs the reactive counts, Fisher's exact test on them (two-sided, ignoring the pairing), the
paired counts (A reactive where B is not: gained; the reverse: lost) with a two-sided sign test on them,
and RT / RCT as mean +- std over the pairs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def fisher_exact(a: int, n_a: int, b: int, n_b: int) -> float:
    """Two-sided Fisher's exact p of ``a`` successes in ``n_a`` against ``b`` in ``n_b``
    (``scipy.stats.fisher_exact``, as ``laqbl_rl.report`` takes its tests from scipy)."""
    from scipy.stats import fisher_exact as fisher

    return float(fisher([[a, n_a - a], [b, n_b - b]]).pvalue)


def sign_test(gained: int, lost: int) -> float:
    """Two-sided sign test: ``2 * P(X <= min(gained, lost))`` for X ~ Binomial(gained + lost, 1/2), at most 1
    (``scipy.stats.binomtest``); 1 when there is no discordant pair."""
    from scipy.stats import binomtest

    n = gained + lost
    return 1.0 if n == 0 else float(binomtest(min(gained, lost), n, 0.5).pvalue)


def load_side(spec: str) -> tuple[str, dict]:
    """``LABEL=FILE[:LEVER][,...]`` -> (label, {(map, replicate): row})."""
    label, sep, sources = spec.partition("=")
    if not sep or not label or not sources:
        raise SystemExit(f"expected LABEL=FILE.jsonl[:LEVER][,...], got {spec!r}")
    rows: dict = {}
    for source in sources.split(","):
        path, _, lever = source.partition(":")
        if not Path(path).is_file():
            raise SystemExit(f"{label}: no result file {path!r} (write one with scripts/collect_ladder.py --out)")
        found = 0
        for line in Path(path).read_text().splitlines():
            row = json.loads(line)
            if lever and row["lever"] != lever:
                continue
            # rows collected before collect_ladder wrote "map" are of runs on their own seed's map
            key = (int(row.get("map", row["seed"])), int(row["seed"]) // 100)
            if key in rows:
                raise SystemExit(f"{label}: two runs on map {key[0]} in replicate {key[1]} (seeds "
                                 f"{rows[key]['seed']} and {row['seed']}); filter by lever or split the files")
            rows[key] = row
            found += 1
        if not found:
            raise SystemExit(f"{label}: no rows in {path}" + (f" with lever {lever!r}" if lever else ""))
    return label, rows


def compare(a: dict, b: dict) -> dict:
    """The paired comparison of two sides' rows (``load_side``'s dicts) over their common keys."""
    keys = sorted(set(a) & set(b), key=lambda k: (k[1], k[0]))
    reactive_a = [a[k]["behaviour"] == "reactive" for k in keys]
    reactive_b = [b[k]["behaviour"] == "reactive" for k in keys]
    gained = sum(x and not y for x, y in zip(reactive_a, reactive_b))
    lost = sum(y and not x for x, y in zip(reactive_a, reactive_b))
    return {"keys": keys, "n": len(keys), "reactive_a": sum(reactive_a), "reactive_b": sum(reactive_b),
            "gained": gained, "lost": lost, "sign_p": sign_test(gained, lost),
            "fisher_p": fisher_exact(sum(reactive_a), len(keys), sum(reactive_b), len(keys))}


def _mean_std(values: list[float], digits: int) -> str:
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{statistics.mean(values):.{digits}f} ± {statistics.stdev(values):.{digits}f}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a", help="LABEL=FILE.jsonl[:LEVER][,...]: the lever under test")
    p.add_argument("b", help="LABEL=FILE.jsonl[:LEVER][,...]: the one it is compared with")
    args = p.parse_args(argv)
    (label_a, a), (label_b, b) = load_side(args.a), load_side(args.b)
    result = compare(a, b)
    if not result["n"]:
        print(f"no (map, replicate) pair is in both {label_a} and {label_b}", file=sys.stderr)
        return 2
    keys = result["keys"]
    width = max(len(label_a), len(label_b))
    for rep in sorted({k[1] for k in keys}):
        ks = [k for k in keys if k[1] == rep]
        print(f"replicate {rep} (seeds {100 * rep} + map): {len(ks)} pairs, maps {[k[0] for k in ks]}")
        for label, rows in ((label_a, a), (label_b, b)):
            print(f"  {label:{width}s} {''.join(rows[k]['behaviour'][0].upper() for k in ks)}")
    print(f"all {result['n']} pairs: {label_a} reactive {result['reactive_a']}, {label_b} reactive "
          f"{result['reactive_b']} (Fisher's exact p = {result['fisher_p']:.4f}); paired: {result['gained']} "
          f"gained, {result['lost']} lost (sign test p = {result['sign_p']:.4f})")
    for label, rows in ((label_a, a), (label_b, b)):
        rt = [rows[k]["return_mean"] for k in keys]
        rct = [100 * rows[k]["reactivity_accuracy"] for k in keys]
        print(f"{label}: RT {_mean_std(rt, 3)}, RCT % {_mean_std(rct, 1)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
