"""Outside check of `uplan export nnf`, with the `nnf` package from PyPI.

Usage: check_nnf.py FILE.nnf LABELS.json QUERIES.jsonl ANSWERS.jsonl

Loads the DNNF with nnf.dsharp (c2d's format), checks it is decomposable, and for every
query prices the literals from the labels (SPEC §2's costs) and computes the minimum-cost
model with nnf.amc.eval (min over OR, sum over AND). Each answer's status and cost from
`uplan plan --json` must match. Prints one summary line; exits 1 on any mismatch.
"""
import json
import sys

from nnf import Var, amc, dsharp

INF = float("inf")


def main() -> int:
    nnf_path, labels_path, queries_path, answers_path = sys.argv[1:5]
    with open(nnf_path) as f:
        sentence = dsharp.load(f)
    labels = json.load(open(labels_path))
    scale = labels["scale"]
    levels = labels["levels"]
    meaning = {i + 1: v for i, v in enumerate(labels["vars"])}
    if not sentence.decomposable():
        print("check_nnf: the exported DNNF is not decomposable")
        return 1
    queries = [json.loads(l) for l in open(queries_path) if l.strip()]
    answers = [json.loads(l) for l in open(answers_path) if l.strip()]
    assert len(queries) == len(answers), "one answer per query"
    bad = 0
    for q, a in zip(queries, answers):

        def price(leaf: Var) -> float:
            if not leaf.true:
                return 0
            m = meaning[leaf.name]
            if m["kind"] == "action":
                return m["cost"]
            if m["kind"] in ("write", "acting"):
                return 0
            if m["level"] == 0:
                return 0 if q["state"][m["var"]] == m["value"] else INF
            if m["level"] == levels and m["var"] in q["goal"]:
                return 0 if q["goal"][m["var"]] == m["value"] else INF
            return 0

        best = amc.eval(sentence, min, lambda x, y: x + y, INF, 0, price)
        want = a["status"]
        got = "unreachable" if best == INF else "plan"
        if got != want or (got == "plan" and best // scale != a["cost"]):
            bad += 1
            print(f"check_nnf: mismatch on {q}: nnf gives {best}, uplan {a}")
    print(f"check_nnf: {len(queries) - bad} passed, {bad} failed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
