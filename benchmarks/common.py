"""Helpers the benchmark scripts share: timing compiled calls and writing result tables."""

from __future__ import annotations

import datetime
import json
import platform
import re
import time
from pathlib import Path

import jax
import jax.numpy as jnp

RESULTS = Path(__file__).resolve().parent / "results"


def device_name() -> str:
  d = jax.devices()[0]
  return getattr(d, "device_kind", d.platform)


def timed(compiled, *args):
  """Runs an already compiled function once; returns (outputs, seconds)."""
  start = time.perf_counter()
  out = jax.block_until_ready(compiled(*args))
  return out, time.perf_counter() - start


def compile_timed(fn, *args):
  """AOT-compiles ``jax.jit(fn)`` for ``args``; returns (compiled, seconds)."""
  start = time.perf_counter()
  compiled = jax.jit(fn).lower(*args).compile()
  return compiled, time.perf_counter() - start


def shim_device_put_replicated() -> None:
  """Gives jax back ``device_put_replicated`` (removed in jax 0.11), which brax 0.14's
  trainers call, for one device: a stacked copy per device, all on the first. Call it before
  running a brax trainer."""
  if not hasattr(jax, "device_put_replicated"):
    jax.device_put_replicated = lambda x, devices: jax.tree.map(
        lambda a: jax.device_put(jnp.stack([a] * len(devices)), devices[0]), x)


def markdown_table(headers: list[str], rows: list[list]) -> str:
  lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
  lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
  return "\n".join(lines)


def card_name(device: str) -> str:
  """The card part of a results file's name: ``NVIDIA H100 80GB HBM3`` -> ``h100``,
  ``NVIDIA H200`` -> ``h200``, ``cpu`` -> ``cpu``; devices joined by ``+`` (numbers collected
  from several) card by card, ``h200+h100``. The vendor and the memory size are dropped."""
  cards = []
  for one in device.split("+"):
    words = one.replace("_", " ").split()
    if words[:1] == ["NVIDIA"]:
      words = words[1:]
    words = [w for w in words if not re.fullmatch(r"\d+GB|HBM\w*", w)]
    cards.append(re.sub(r"[^a-z0-9]+", "_", " ".join(words).lower()).strip("_") or "device")
  return "+".join(cards)


def save_results(name: str, title: str, table: str, data: dict, command: str,
                 made_on: tuple[str, str, int] | None = None) -> Path:
  """Writes ``benchmarks/results/<name>-<card>.{md,json}`` (``card_name``), replacing the
  files of an earlier run of the same benchmark, task and card (git keeps them; the date is
  inside the files), and returns the md path. ``name`` is the benchmark and its task (and a
  tag, where one benchmark measures several things on a task).

  ``made_on``: (date, device kind, device count) of numbers this process only collects
  (runs made earlier, elsewhere); default: today, on this process's devices."""
  RESULTS.mkdir(parents=True, exist_ok=True)
  date, device, count = made_on or (datetime.date.today().isoformat(), device_name(),
                                    len(jax.devices()))
  stem = f"{name}-{card_name(device)}"
  software = ("" if made_on else
              f" jax {jax.__version__}, Python {platform.python_version()}.")
  # a precision the user set (JAX_DEFAULT_MATMUL_PRECISION) changes GPU numbers: say it
  precision = None if made_on else jax.config.jax_default_matmul_precision
  said = f", matmul precision {precision}" if precision else ""
  header = (f"# {title}\n\nDate: {date}. Device: {count}x {device}{said}.{software}\n"
            f"Command: `{command}`\n\n")
  md = RESULTS / f"{stem}.md"
  md.write_text(header + table + "\n")
  (RESULTS / f"{stem}.json").write_text(json.dumps(
      {"date": date, "device": device, **({"matmul_precision": precision} if precision else {}),
       "command": command, **data}, indent=2) + "\n")
  return md
