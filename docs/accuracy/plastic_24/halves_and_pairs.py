#!/usr/bin/env python3
"""The numbers of this folder's README that the report does not print, from the JSON alone.

Run from the repository root:  python3 docs/accuracy/plastic_24/halves_and_pairs.py

Per (Δ, φ): whether the means over seeds 1–8 are the main study's bit for bit (its runs are
deterministic on a packing), the reference over seeds 1–8 and 9–24, and per method the
G′ error of each half against the same half of the reference (in combined s.e.), and the
paired per-packing difference method − reference (mean ± s.e., relative to the
reference), beside the unpaired floor. Last, the G′ of ../plastic_dt/ (Δt 0.25, 0.3, 8
packings) against this folder's 24-packing reference. Standard library only.
"""
import json
import math

HERE = "docs/accuracy/plastic_24/accuracy.json"
MAIN = "docs/accuracy/accuracy.json"
MORE_DT = "docs/accuracy/plastic_dt/accuracy.json"
KEYS = ["g_storage", "g_loss", "pressure"]


def mean_se(v):
    v = [x for x in v if x is not None and math.isfinite(x)]
    m = sum(v) / len(v)
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1) / len(v))


def main():
    d, main_study = json.load(open(HERE)), json.load(open(MAIN))
    for r in d["plastic_reference"]:
        cell = (r["delta"], r["phi"])
        ref = r["per_seed"]
        mr = next(x for x in main_study["plastic_reference"] if (x["delta"], x["phi"]) == cell)
        print(f"Delta {cell[0]} phi {cell[1]}: reference over {len(ref)} packings")
        same = all(mean_se([p[q] for p in ref[:8]])[0] == mr[KEYS[q]]["mean"] for q in range(3))
        print(f"  reference seeds 1-8 = main study bit for bit: {same}")
        a, b, c = (mean_se([p[0] for p in s]) for s in (ref, ref[:8], ref[8:]))
        print(f"  G' all {a[0]:.4e} +- {a[1]:.1e}, seeds 1-8 {b[0]:.4e} +- {b[1]:.1e}, "
              f"seeds 9-24 {c[0]:.4e} +- {c[1]:.1e}")
        for p in (x for x in d["plastic"] if (x["delta"], x["phi"]) == cell):
            mp = [x for x in main_study["plastic"]
                  if (x["delta"], x["phi"], x["method"], x["dt"]) == (*cell, p["method"], p["dt"])]
            bits = (all(mean_se([s[q] for s in p["per_seed"][:8]])[0] == mp[0][KEYS[q]]["mean"]
                        for q in range(3)) if mp else None)
            halves = []
            for lo, hi in ((0, 8), (8, 24)):
                m, s = mean_se([x[0] for x in p["per_seed"][lo:hi]])
                rm, rs = mean_se([x[0] for x in ref[lo:hi]])
                halves.append(f"{(m - rm) / rm:+.3f} ({abs(m - rm) / math.hypot(s, rs):.1f} s.e.)")
            pairs = []
            for q in range(3):
                rm = r[KEYS[q]]["mean"]
                diff = [(x[q] - y[q]) / rm for x, y in zip(p["per_seed"], ref)
                        if x[q] is not None and y[q] is not None]
                dm, ds = mean_se(diff)
                pairs.append(f"{KEYS[q]} paired {dm:+.2e} +- {ds:.1e} (unpaired floor {p['floor'][q]:.1e})")
            print(f"  {p['method']:9s} dt {p['dt']}: seeds 1-8 = main {bits}; G' halves "
                  f"{halves[0]} | {halves[1]}; " + "; ".join(pairs))

    refs = {(r["delta"], r["phi"]): r for r in d["plastic_reference"]}
    print("plastic_dt (8 packings) against the 24-packing reference, G':")
    for p in json.load(open(MORE_DT))["plastic"]:
        r = refs[(p["delta"], p["phi"])]["g_storage"]
        g = p["g_storage"]
        e = (g["mean"] - r["mean"]) / r["mean"]
        f = math.hypot(g["se"], r["se"]) / r["mean"]
        print(f"  Delta {p['delta']} phi {p['phi']} {p['method']:9s} dt {p['dt']}: {e:+.3f} ({abs(e) / f:.2f} floors)")


if __name__ == "__main__":
    main()
