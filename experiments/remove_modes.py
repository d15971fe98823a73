"""A mode's scenario thresholds do not depend on which other modes are in the study.

Compares the ``robustness.json`` of two ``cpg-mj evaluate --scenario all`` run folders of
one robot, one with more modes than the other, threshold by threshold for every mode they
share, and prints (and with ``--out`` writes ``remove_modes.json``) how many are identical.

    cpg-mj evaluate --scenario all --no-video --out A
    cpg-mj evaluate --scenario all --no-video --set 'modes=["walk","trot","bound","mode1","mode2","mode3"]' --out B
    python experiments/remove_modes.py A B --out DIR
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if (ROOT / "cpg_mj").is_dir() and str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cpg_mj.util import io  # noqa: E402


def read(folder: Path) -> dict:
    try:
        return json.loads((folder / "robustness.json").read_text())
    except (OSError, ValueError) as e:
        raise SystemExit(f"remove_modes: cannot read {folder / 'robustness.json'}: {e}") from None


def compare(full: dict, fewer: dict) -> dict:
    rows, same, total = [], 0, 0
    for name, sc in fewer["scenarios"].items():
        th_f = (full["scenarios"].get(name) or {}).get("thresholds")
        if not sc.get("thresholds") or not th_f:
            continue
        for mode, by in sc["thresholds"].items():
            for key, t in by.items():
                u = th_f[mode][key]
                eq = t == u
                same += eq
                total += 1
                rows.append({"scenario": name, "mode": mode, "key": key, "identical": eq})
    modes_full = list(full["overall"]["scores"])
    modes_fewer = list(fewer["overall"]["scores"])
    return {"modes_full": modes_full, "modes_fewer": modes_fewer,
            "removed": [m for m in modes_full if m not in modes_fewer],
            "thresholds_compared": total, "identical": same, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("full", type=Path, help="run folder with every mode")
    ap.add_argument("fewer", type=Path, help="run folder with some modes removed")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    c = compare(read(a.full), read(a.fewer))
    print(f"removed {', '.join(c['removed']) or 'nothing'}: {c['identical']} of {c['thresholds_compared']} "
          f"thresholds of the other modes identical")
    if a.out is not None:
        io.write_json(io.ensure_dir(a.out) / "remove_modes.json", c)
    return 0 if c["identical"] == c["thresholds_compared"] else 1


if __name__ == "__main__":
    sys.exit(main())
