"""The fair comparison: tuned gaits against a shared mapping at matched speeds, the speed
envelope and the walk-trot crossing, from ``cpg-mj evaluate --gaits`` run folders.

    cpg-mj tune --out T && cpg-mj evaluate --gaits T/gaits.toml --out MT
    cpg-mj tune --speeds 0.8,1.0,1.2 --budget 120 --out F && cpg-mj evaluate --gaits F/gaits.toml --out MF
    cpg-mj tune --params frequency_hz --budget 48 --set mapping.shape=sine --set tune.slip_max=10 --out S
    cpg-mj evaluate --gaits S/gaits.toml --out MS
    python experiments/fair_comparison.py --tuned MT MF --shared MS --out DIR

Per speed both sides' cheapest eligible mode (stability a constraint: upright in every
fresh seed, on speed, straight) with its CoT and 95% interval, and the change. Per mode
its speed envelope: the fastest target speed at which its tuned gait is eligible on the
fresh seeds, with the Froude number ``v^2 / (g l)`` (l the hip height), and the next speed
tried (not eligible) as the bracket's upper end. The walk -> trot energetic crossing: the
speed where walk's CoT(v) crosses trot's, from their paired differences seed by seed at
each speed where both are eligible (interval: the bracketing speeds; resolved when both
sides' 95% intervals exclude 0). Horses switch at Froude 0.35 (Griffin, Main and Farley
2004). Writes ``comparison.json`` and ``comparison.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if (ROOT / "cpg_mj").is_dir() and str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cpg_mj.metrics.physics import G  # noqa: E402
from cpg_mj.robots.registry import get_robot  # noqa: E402
from cpg_mj.studies.matched import crossing  # noqa: E402
from cpg_mj.util import io  # noqa: E402


def read(folder: Path) -> dict:
    p = folder / "matched.json"
    try:
        return io.decode_non_finite(json.loads(p.read_text()))
    except (OSError, ValueError) as e:
        raise SystemExit(f"fair_comparison: cannot read {p}: {e}") from None


def merged(runs: list[dict]) -> dict:
    """The speeds of several matched runs of one robot, in order (a speed in two runs: the first)."""
    robots = {r["robot"] for r in runs}
    if len(robots) != 1:
        raise SystemExit(f"fair_comparison: the runs are of different robots ({', '.join(sorted(robots))})")
    speeds = {}
    for r in runs:
        for s in r["speeds"]:
            speeds.setdefault(s["speed_mps"], s)
    return {"robot": robots.pop(), "seeds": runs[0]["seeds"], "hip_height_m": runs[0].get("hip_height_m"),
            "speeds": [speeds[v] for v in sorted(speeds)]}


def cheapest(s: dict) -> dict | None:
    sel = s["selection"]
    r = next((r for r in s["rows"] if r["mode"] == sel["selected"]), None)
    return None if r is None else {"mode": r["mode"], "cot": r["cot"], "tie": sel["tie"], "decided": sel["decided"],
                                   "slip_ratio": r["slip_ratio"][0]}


def per_speed(tuned: dict, shared: dict) -> list[dict]:
    by = {s["speed_mps"]: s for s in shared["speeds"]}
    out = []
    for s in tuned["speeds"]:
        a = cheapest(s)
        b = cheapest(by[s["speed_mps"]]) if s["speed_mps"] in by else None
        out.append({"speed_mps": s["speed_mps"], "tuned": a, "shared": b, "shared_run": s["speed_mps"] in by,
                    "change": a["cot"][0] / b["cot"][0] - 1.0 if a and b else math.nan,
                    "eligible_tuned": [r["mode"] for r in s["rows"] if r["eligible"]],
                    "eligible_shared": ([r["mode"] for r in by[s["speed_mps"]]["rows"] if r["eligible"]]
                                        if s["speed_mps"] in by else [])})
    return out


def envelope(tuned: dict, hip: float) -> dict:
    modes = list(dict.fromkeys(r["mode"] for s in tuned["speeds"] for r in s["rows"]))
    out = {}
    for m in modes:
        ok = [s["speed_mps"] for s in tuned["speeds"] for r in s["rows"] if r["mode"] == m and r["eligible"]]
        fast = max(ok) if ok else math.nan
        above = [s["speed_mps"] for s in tuned["speeds"] if s["speed_mps"] > (fast if ok else -1)
                 and any(r["mode"] == m and not r["eligible"] for r in s["rows"])]
        measured = next((r["speed_mps"][0] for s in tuned["speeds"] for r in s["rows"]
                         if r["mode"] == m and r["eligible"] and s["speed_mps"] == fast), math.nan)
        out[m] = {"fastest_target_mps": fast, "measured_mps": measured,
                  "froude": measured * measured / (G * hip) if math.isfinite(measured) else math.nan,
                  "next_tried_mps": min(above) if above else None}
    return out


def text(c: dict) -> str:
    def cell(x, run=True):
        if not run:
            return "not run"
        if x is None:
            return "none eligible"
        tie = [t for t in x["tie"] if t != x["mode"]]
        return (f"{x['mode']}{' (tie: ' + ', '.join(tie) + ')' if tie else ''}, {x['cot'][0]:.3f} +- "
                f"{x['cot'][1]:.3f} (slip {x['slip_ratio']:.2f})")

    lines = ["| speed m/s | tuned gaits: cheapest, CoT | shared mapping: cheapest, CoT | change |", "|---|---|---|---|"]
    for r in c["speeds"]:
        ch = f"{100 * r['change']:+.1f}%" if math.isfinite(r["change"]) else "-"
        lines.append(f"| {r['speed_mps']:g} | {cell(r['tuned'])} | {cell(r['shared'], r.get('shared_run', True))} | {ch} |")
    lines += ["", "| mode | fastest eligible m/s (measured) | Froude | next speed tried, not eligible (- none tried) |",
              "|---|---|---|---|"]
    for m, e in c["envelope"].items():
        nxt = "-" if e["next_tried_mps"] is None else f"{e['next_tried_mps']:g}"
        fast = "-" if not math.isfinite(e["fastest_target_mps"]) else \
            f"{e['fastest_target_mps']:g} ({e['measured_mps']:.3f})"
        fr = "-" if not math.isfinite(e["froude"]) else f"{e['froude']:.2f}"
        lines.append(f"| {m} | {fast} | {fr} | {nxt} |")
    cr = c["walk_trot"]
    lines.append("")
    if cr["crossings"]:
        for x in cr["crossings"]:
            lines.append(f"Walk and trot CoT cross at {x['speed_mps']:.2f} m/s (Froude {x['froude']:.2f}), between "
                         f"{x['between_mps'][0]:g} and {x['between_mps'][1]:g} m/s (Froude {x['froude_between'][0]:.2f}"
                         f"-{x['froude_between'][1]:.2f}); {x['cheaper_below']} is cheaper below; "
                         f"{'resolved' if x['resolved'] else 'not resolved'} by the 95% intervals. Horses: Froude "
                         f"{cr['biological_froude']}.")
    else:
        sp = ", ".join(f"{p['speed_mps']:g} ({p['diff'][0]:+.3f} +- {p['diff'][1]:.3f})" for p in cr["points"])
        lines.append(f"Walk minus trot CoT where both are eligible: {sp or 'nowhere'}; no crossing in the measured "
                     f"range. Horses switch at Froude {cr['biological_froude']}.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tuned", type=Path, nargs="+", required=True, help="evaluate --gaits run folders, tuned gaits")
    ap.add_argument("--shared", type=Path, nargs="+", required=True, help="the same, the shared mapping's gaits")
    ap.add_argument("--out", type=Path, default=None, help="folder for comparison.json and comparison.md")
    a = ap.parse_args(argv)
    tuned, shared = merged([read(p) for p in a.tuned]), merged([read(p) for p in a.shared])
    if tuned["robot"] != shared["robot"]:
        raise SystemExit("fair_comparison: the tuned and shared runs are of different robots")
    hip = tuned["hip_height_m"] or get_robot(tuned["robot"]).hip_height
    c = {"robot": tuned["robot"], "seeds": tuned["seeds"], "hip_height_m": hip, "speeds": per_speed(tuned, shared),
         "envelope": envelope(tuned, hip), "walk_trot": crossing(tuned["speeds"], hip)}
    print(text(c), end="")
    if a.out is not None:
        out = io.ensure_dir(a.out)
        io.write_json(out / "comparison.json", io.json_safe(c))
        io.write_text(out / "comparison.md", text(c))
    return 0


if __name__ == "__main__":
    sys.exit(main())
