"""The library's code stays small enough to hold in one's head (issue 10): no function in
pathtracer/ is longer than 60 lines or takes more than 8 parameters (self and cls not counted),
apart from the click command that declares the renderer's options."""
import ast
import pathlib

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "pathtracer"
EXEMPT = {("cli/__init__.py", "render")}  # paths relative to pathtracer/  # the click command: one parameter per option
MAX_LINES, MAX_PARAMETERS = 60, 8


def _functions():
    paths = sorted(PACKAGE.rglob("*.py"))
    assert len(paths) > 30, "the package's modules were not found"
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield str(path.relative_to(PACKAGE)), node


def test_functions_are_short_and_take_few_parameters():
    too_big = []
    for name, node in _functions():
        a = node.args
        names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs] + [x.arg for x in (a.vararg, a.kwarg) if x]
        parameters = len([n for n in names if n not in ("self", "cls")])
        lines = node.end_lineno - node.lineno + 1
        if (name, node.name) not in EXEMPT and (lines > MAX_LINES or parameters > MAX_PARAMETERS):
            too_big.append(f"{name}:{node.lineno} {node.name}: {lines} lines, {parameters} parameters")
    assert not too_big, "\n".join(too_big)
