"""The layout the code keeps: the data layer below the host (so a demo or an expert can be
read and written without the run machinery), and no module past 350 lines."""

import ast

from conftest import ROOT

MAX_LINES = 350


def imported_modules(path) -> set[str]:
  """The cgail_jax modules a file imports by name (``from cgail_jax import x`` counts as
  ``cgail_jax.x``, a module or a package's name), at any depth of the file."""
  out = set()
  for node in ast.walk(ast.parse(path.read_text())):
    if isinstance(node, ast.Import):
      out |= {a.name for a in node.names if a.name.startswith("cgail_jax")}
    elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cgail_jax"):
      out.add(node.module)
      out |= {f"{node.module}.{a.name}" for a in node.names}
  return out


def module_file(name: str):
  base = ROOT.joinpath(*name.split("."))
  for candidate in (base.with_suffix(".py"), base / "__init__.py"):
    if candidate.is_file():
      return candidate
  return None  # a name imported from a module, not a module


def test_the_data_layer_reaches_nothing_of_the_host_even_through_other_modules():
  todo = [p for p in (ROOT / "cgail_jax" / "data").glob("*.py")]
  seen, paths = set(), {}
  while todo:
    path = todo.pop()
    for name in imported_modules(path):
      target = module_file(name)
      if target is None or name in seen:
        continue
      seen.add(name)
      paths[name] = path.relative_to(ROOT)
      todo.append(target)
  host = {name: str(paths[name]) for name in seen if name.startswith("cgail_jax.host")}
  assert not host, f"the data layer reaches the host: {host} (module: the file importing it)"
  assert "cgail_jax.checkpoint" in seen and "cgail_jax.provenance" in seen  # the walk works


def test_no_module_is_longer_than_350_lines():
  files = [p for folder in ("cgail_jax", "experiments", "benchmarks", "tests")
           for p in (ROOT / folder).rglob("*.py")]
  assert len(files) > 100
  long = {str(p.relative_to(ROOT)): n for p in files
          if (n := len(p.read_text().splitlines())) > MAX_LINES}
  assert not long, f"modules past {MAX_LINES} lines, asking to be split: {long}"


def test_the_training_program_is_built_without_the_host_loop():
  # build.py makes the algorithm the chunk compiles (step.make_chunk); the host loop only
  # runs compiled chunks, so building one must not reach it
  assert "cgail_jax.host.loop" not in imported_modules(ROOT / "cgail_jax" / "host" / "build.py")
  assert "cgail_jax.host.loop" not in imported_modules(ROOT / "cgail_jax" / "step.py")


def test_no_host_function_keeps_state_in_its_attributes():
  # state lives in named objects (runner.Evaluations, expert_run.Kept), where a reader finds
  # it, not in attributes set on a function (evaluate.seen) and probed with hasattr
  found = []
  for path in (ROOT / "cgail_jax" / "host").glob("*.py"):
    tree = ast.parse(path.read_text())
    functions = {n.name for n in ast.walk(tree)
                 if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    for node in ast.walk(tree):
      targets = node.targets if isinstance(node, ast.Assign) else (
          [node.target] if isinstance(node, (ast.AugAssign, ast.AnnAssign)) else [])
      probed = [node.args[0]] if (isinstance(node, ast.Call) and getattr(
          node.func, "id", None) in ("getattr", "hasattr", "setattr") and node.args) else []
      for t in [*targets, *probed]:
        owner = t.value if isinstance(t, ast.Attribute) else t
        if isinstance(owner, ast.Name) and owner.id in functions and (probed or t is not owner):
          found.append(f"{path.name}:{node.lineno}")
  assert not found, f"function attributes keeping state: {found}"
