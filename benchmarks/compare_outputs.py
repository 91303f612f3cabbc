"""Compare two output trees of `jackdem run` (before and after a change), file by file,
timing and provenance fields aside: `python benchmarks/compare_outputs.py BEFORE AFTER`.
Histories are compared as sets of records (evaluations are journalled as they finish)."""
import json
import sys
from pathlib import Path

import pandas as pd

#: fields that say when, where and how fast a result was made, not what it is
SKIP_KEYS = {"seconds", "wall_s", "timings_s", "versions", "command", "machine", "commit",
             "generation_seconds", "jacking_seconds"}
#: quantities whose names end like a timing but are results
KEEP = {"speed_m_s", "timestep_s", "measured_speed_m_s"}


def timing(key: str) -> bool:
    return key in SKIP_KEYS or ((key.endswith("_s") or key.endswith("_seconds"))
                                and key not in KEEP)


def strip(value):
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if not timing(k)}
    if isinstance(value, list):
        return [strip(v) for v in value]
    return value


def diff(a, b, path=""):
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'after' if k not in a else 'before'}")
            else:
                out += diff(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            out += diff(x, y, f"{path}[{i}]")
    elif a != b and not (a != a and b != b):
        out.append(f"{path}: {str(a)[:80]!r} -> {str(b)[:80]!r}")
    return out


def record_key(record: dict) -> str:
    return json.dumps([record.get(k) for k in ("type", "index", "batch", "phase")], default=str)


def compare(pa: Path, pb: Path) -> list[str]:
    """Differences between two files of one name (empty: equal, timings aside)."""
    if pa.suffix == ".json":
        return diff(strip(json.loads(pa.read_text())), strip(json.loads(pb.read_text())))
    if pa.suffix == ".jsonl":
        ra = [strip(json.loads(line)) for line in pa.read_text().splitlines() if line.strip()]
        rb = [strip(json.loads(line)) for line in pb.read_text().splitlines() if line.strip()]
        # evaluations are journalled as they finish: on a pool of 2 the order varies
        return diff(sorted(ra, key=record_key), sorted(rb, key=record_key))
    if pa.suffix == ".csv":
        fa, fb = pd.read_csv(pa), pd.read_csv(pb)
        drop = [c for c in fa.columns if c in ("wall_s", "seconds")]
        try:
            pd.testing.assert_frame_equal(fa.drop(columns=drop), fb.drop(columns=drop),
                                          check_exact=True)
        except AssertionError as exc:
            return [f"CSV differs: {str(exc)[:300]}"]
        return []
    return [f"bytes differ ({pa.suffix})"]


def main(before: Path, after: Path) -> None:
    files_a = {p.relative_to(before) for p in before.rglob("*") if p.is_file()}
    files_b = {p.relative_to(after) for p in after.rglob("*") if p.is_file()}
    print("only before:", sorted(map(str, files_a - files_b)))
    print("only after:", sorted(map(str, files_b - files_a)))
    identical = equal = 0
    for rel in sorted(files_a & files_b):
        pa, pb = before / rel, after / rel
        if pa.read_bytes() == pb.read_bytes():
            identical += 1
            continue
        found = compare(pa, pb)
        if found:
            print(f"{rel}: {len(found)} differences:", *found[:8], sep="\n   ")
        else:
            equal += 1
    print(f"{identical} files byte-identical, {equal} equal apart from timing/provenance "
          f"fields, of {len(files_a & files_b)}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
