"""The core stays easy to enter: in simulation/, controllers/ and plants/ a function is at most 60 lines of code
(its docstring apart) and takes at most 7 parameters, data classes or grouped tuples carrying the rest."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "src" / "mfsmc"
FOLDERS = ("simulation", "controllers", "plants")
MAX_LINES, MAX_PARAMETERS = 60, 7
# Public entry points keep their keyword options, the vocabulary users write (simulate(..., sensor=…));
# the laws' constructors take the thesis's gains by name; the loops' law-step protocol
# step(p, memory, meas, ref, t, dt, n, variant) is what a registered law implements. The batched loop is one
# function: split into helpers it compiled 1.2x slower on every sweep's new drift, law or variant (its docstring).
EXEMPT = {
    ("simulation/_batch.py", "batch_loop"),
    ("simulation/simulate.py", "simulate"),
    ("simulation/batch.py", "simulate_batch"),
    ("simulation/kernels/templates.py", "batch_step"),
    ("controllers/law.py", "model_free_loop_step"),
    ("controllers/law.py", "model_free_batch_step"),
    ("controllers/model_free.py", "__init__"),
    ("controllers/pid.py", "__init__"),
    ("controllers/slotine.py", "__init__"),
}


def _shape(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> tuple[int, int]:
    """Lines of code after the docstring, and the parameters (self and cls not counted)."""
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
        body = body[1:]
    lines = 0 if not body else fn.end_lineno - body[0].lineno + 1
    a = fn.args
    names = [*a.posonlyargs, *a.args, *a.kwonlyargs]
    count = len(names) + (a.vararg is not None) + (a.kwarg is not None)
    if names and names[0].arg in ("self", "cls"):
        count -= 1
    return lines, count


def test_functions_of_the_core_are_short_and_take_few_parameters() -> None:
    too_big, exempt_needed = [], set()
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            where = path.relative_to(ROOT).as_posix()
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    lines, params = _shape(node)
                    if lines <= MAX_LINES and params <= MAX_PARAMETERS:
                        continue
                    if (where, node.name) in EXEMPT:
                        exempt_needed.add((where, node.name))
                    else:
                        too_big.append(f"{where}:{node.lineno} {node.name}: {lines} lines, {params} parameters")
    assert not too_big, "split these, or group their arguments in a data class:\n" + "\n".join(too_big)
    assert exempt_needed == EXEMPT, f"exempt, but within the limits now: {sorted(EXEMPT - exempt_needed)}"


def test_the_shape_check_sees_a_long_function() -> None:
    source = "def f(a, b, c, d, e, f, g, h):\n    '''doc'''\n" + "    x = 1\n" * 61
    fn = ast.parse(source).body[0]
    assert _shape(fn) == (61, 8)
