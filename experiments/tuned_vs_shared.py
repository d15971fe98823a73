"""Tuned gaits against one shared mapping, each at matched speeds, on fresh seeds.

Reads the run folders of two ``cpg-mj evaluate --gaits`` runs (the same robot and speeds):
one whose gaits ``cpg-mj tune`` searched in full (hip amplitude, knee lift, duty factor,
frequency) and one whose gaits share the robot's mapping and only had their frequency set
to reach each speed (``cpg-mj tune --params frequency_hz``). Prints, per speed, each
side's cheapest eligible mode with its CoT and interval, and the change; writes the same
as ``comparison.json`` (and ``comparison.md``) into ``--out``.

    cpg-mj tune --out T && cpg-mj evaluate --gaits T/gaits.toml --no-video --out MT
    cpg-mj tune --params frequency_hz --set mapping.shape=sine --out S
    cpg-mj evaluate --gaits S/gaits.toml --no-video --out MS
    python experiments/tuned_vs_shared.py --tuned MT --shared MS --out DIR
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

from cpg_mj.util import io  # noqa: E402


def _read(folder: Path) -> dict:
    p = folder / "matched.json"
    try:
        return io.decode_non_finite(json.loads(p.read_text()))
    except (OSError, ValueError) as e:
        raise SystemExit(f"tuned_vs_shared: cannot read {p}: {e}") from None


def _best(speed_entry: dict) -> dict | None:
    sel = speed_entry["selection"]["selected"]
    return next((r for r in speed_entry["rows"] if r["mode"] == sel), None)


def compare(tuned: dict, shared: dict) -> dict:
    if tuned["robot"] != shared["robot"]:
        raise SystemExit(f"tuned_vs_shared: the runs are of different robots ({tuned['robot']}, {shared['robot']})")
    by_speed = {s["speed_mps"]: s for s in shared["speeds"]}
    rows = []
    for s in tuned["speeds"]:
        v = s["speed_mps"]
        if v not in by_speed:
            continue
        a, b = _best(s), _best(by_speed[v])
        row = {"speed_mps": v,
               "tuned": {"mode": a["mode"], "cot": a["cot"], "tie": s["selection"]["tie"]} if a else None,
               "shared": ({"mode": b["mode"], "cot": b["cot"], "tie": by_speed[v]["selection"]["tie"]}
                          if b else None)}
        row["change"] = (a["cot"][0] / b["cot"][0] - 1.0) if a and b else math.nan
        row["eligible"] = {"tuned": [r["mode"] for r in s["rows"] if r["eligible"]],
                           "shared": [r["mode"] for r in by_speed[v]["rows"] if r["eligible"]]}
        rows.append(row)
    return {"robot": tuned["robot"], "speeds": rows, "walk_trot": tuned.get("walk_trot"),
            "seeds": tuned["seeds"]}


def text(c: dict) -> str:
    lines = [f"{c['robot']}: the cheapest eligible mode per speed, fresh seeds {c['seeds'][0]}..{c['seeds'][-1]}",
             "", "| speed m/s | tuned: mode, CoT | shared mapping: mode, CoT | change |", "|---|---|---|---|"]
    for r in c["speeds"]:
        def cell(x):
            if x is None:
                return "none eligible"
            tie = f" (tie: {', '.join(t for t in x['tie'] if t != x['mode'])})" if len(x["tie"]) > 1 else ""
            return f"{x['mode']}{tie}, {x['cot'][0]:.3f} +- {x['cot'][1]:.3f}"
        ch = f"{100 * r['change']:+.1f}%" if math.isfinite(r["change"]) else "-"
        lines.append(f"| {r['speed_mps']:g} | {cell(r['tuned'])} | {cell(r['shared'])} | {ch} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tuned", type=Path, required=True, help="run folder of evaluate --gaits (tuned gaits)")
    ap.add_argument("--shared", type=Path, required=True, help="run folder of evaluate --gaits (shared mapping)")
    ap.add_argument("--out", type=Path, default=None, help="folder for comparison.json and comparison.md")
    a = ap.parse_args(argv)
    c = compare(_read(a.tuned), _read(a.shared))
    print(text(c), end="")
    if a.out is not None:
        out = io.ensure_dir(a.out)
        io.write_json(out / "comparison.json", c)
        io.write_text(out / "comparison.md", text(c))
    return 0


if __name__ == "__main__":
    sys.exit(main())
