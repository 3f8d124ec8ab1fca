"""Repairs a metrics.csv that a resumed session wrote out of line with its header.

Before commit 5cf0b1f (MetricsLogger reads a resumed run's header with csv), a resumed
run's logger split the CSV header on every comma, quoted per-run names included
("eval/return[k=0,seed=0]" became two names), so the rows it appended have more cells than the
header: the shared columns stay in line up to the first per-run name, the per-run ones were
written blank and time/wall_s last. This rebuilds those rows under the true header, taking the
per-run values from the run's TensorBoard events (the logger wrote every scalar there too,
at the same env step, its name with [ = , ] made _ by tensorboardX). The original file is kept as metrics.csv.orig.

  python results/logs/2026-12-15-cpu-airl-resume/repair_metrics.py runs/reproduce/walker2d/airl
"""

import csv
import re
import struct
import sys
from pathlib import Path

from tensorboardX.proto import event_pb2


def tb_scalars(tb_dir: Path) -> dict[tuple[int, str], float]:
  """(step, tag) -> value over every event file (TFRecord: length, crc, data, crc)."""
  values = {}
  for path in sorted(tb_dir.glob("events.out.tfevents.*")):
    data = path.read_bytes()
    i = 0
    while i + 12 <= len(data):
      (length,) = struct.unpack("<Q", data[i:i + 8])
      event = event_pb2.Event.FromString(data[i + 12:i + 12 + length])
      i += 12 + length + 4
      for v in event.summary.value:
        values[(event.step, v.tag)] = v.simple_value
  return values


def tb_tag(name: str) -> str:
  """The tag tensorboardX stored ``name`` under: eval/return[k=0,seed=0] is
  eval/return_k_0_seed_0_."""
  return re.sub(r"[^-/\w.]", "_", name)


def repair(run_dir: Path) -> int:
  path = run_dir / "metrics.csv"
  text = path.read_text()
  rows = list(csv.reader(text.splitlines()))
  header, body = rows[0], rows[1:]
  naive = text.splitlines()[0].split(",")
  if len(naive) == len(header):
    raise SystemExit(f"error: {path}: no quoted names in the header; nothing to repair")
  tb = tb_scalars(run_dir / "tb")
  fixed, repaired = [], 0
  for n, row in enumerate(body, start=2):
    if len(row) == len(header):
      fixed.append(row)
      continue
    if len(row) != len(naive):
      raise SystemExit(f"error: {path}:{n}: {len(row)} cells, neither {len(header)} nor "
                       f"{len(naive)}")
    by_name = dict(zip(naive, row))
    step = int(float(by_name["env_steps"]))
    out = []
    for name in header:
      if name in by_name:
        out.append(by_name[name])
      elif (step, tb_tag(name)) in tb:
        out.append(f"{tb[(step, tb_tag(name))]:.6g}")
      else:
        raise SystemExit(f"error: {path}:{n}: no value for {name!r} at step {step} in the "
                         "CSV or the TensorBoard events")
    fixed.append(out)
    repaired += 1
  backup = path.with_name("metrics.csv.orig")
  if backup.exists():
    raise SystemExit(f"error: {backup} exists: repaired already?")
  path.rename(backup)
  with open(path, "w", newline="") as f:
    csv.writer(f).writerows([header, *fixed])
  return repaired


if __name__ == "__main__":
  if len(sys.argv) != 2:
    raise SystemExit("usage: repair_metrics.py RUN_DIR")
  print(f"{sys.argv[1]}: {repair(Path(sys.argv[1]))} rows rebuilt")
