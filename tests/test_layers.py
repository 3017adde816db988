"""Dependencies point one way: protocol <- controller <- world <- emulator <- sim, and the
`kobot` command (cli/) above them all. No module imports a layer above its own, not even inside a
function, and no module imports another module's private (underscored) name."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = ("protocol", "controller", "world", "emulator", "sim", "cli")   # each may import those before it


def _imported_layers(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") in (
                "import_module", "find_spec") and node.args \
                and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            names = [node.args[0].value]   # importlib.import_module("kobot.x.y")
        for name in names:
            parts = name.split(".")
            if len(parts) >= 2 and parts[0] == "kobot" and parts[1] in ORDER:
                yield parts[1], node.lineno


def test_every_layer_exists_as_a_folder_with_modules():
    for layer in ORDER:
        assert any((ROOT / layer).rglob("*.py")), layer


def test_no_module_imports_a_layer_above_its_own():
    upward = []
    for rank, layer in enumerate(ORDER):
        for path in sorted((ROOT / layer).rglob("*.py")):
            for other, line in _imported_layers(path):
                if ORDER.index(other) > rank:
                    upward.append(f"{path.relative_to(ROOT)}:{line} imports kobot.{other}")
    assert not upward, "imports against the layer order: " + "; ".join(upward)


def test_the_check_sees_an_upward_import(tmp_path):
    """The checker itself: a function-level import of a higher layer is found."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from kobot.sim import engine\n    return engine\n")
    assert list(_imported_layers(probe)) == [("sim", 2)]


def _private_imports(path: Path):
    """(module, name, line) for each ``from kobot.x import _name`` in path, the module's own
    names aside (a module may re-import from itself, which nothing does)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "kobot":
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    yield node.module, alias.name, node.lineno


def test_no_module_imports_another_modules_private_name():
    found = []
    for layer in ORDER:
        for path in sorted((ROOT / layer).rglob("*.py")):
            for module, name, line in _private_imports(path):
                found.append(f"{path.relative_to(ROOT)}:{line} imports {module}.{name}")
    assert not found, "private names used across modules (give them a public name or move " \
                      "the caller): " + "; ".join(found)


def test_the_check_sees_a_private_import(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from kobot.world.contacts import _hidden\n    return _hidden\n")
    assert list(_private_imports(probe)) == [("kobot.world.contacts", "_hidden", 2)]


def _module_imports() -> dict[str, set[str]]:
    """kobot module -> the kobot modules it imports (at any level, inside functions too)."""
    modules = {}
    for layer in ORDER:
        for path in (ROOT / layer).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules["kobot." + ".".join(parts)] = path
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names if a.name in modules)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                for a in node.names:
                    target = f"{base}.{a.name}"
                    found.add(target if target in modules else base)
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_two_modules_import_each_other_even_around_a_loop():
    assert _cycles(_module_imports()) == []


def test_the_cycle_check_sees_a_loop():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


# --- Small rooms (issue 24, item 4): no source file over 600 lines, no function over 80 ---------
# Generated code (protocol/generated, firmware/common/generated) and test code are aside. The C
# firmware is held to the same rule by a brace-matching scan (comments and strings blanked first).

MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 80
PY_FOLDERS = ORDER + ("top", "scripts")

# Offenders allowed for now, each owned by the helper who splits it; an entry is removed with the
# split. An entry that is no longer an offender fails the test too, so the list cannot go stale.
# ("file", path) or ("function", path, name). Empty since issue 24's splits: keep it so.
ALLOWED: set[tuple[str, ...]] = set()


def _is_aside(rel: Path) -> bool:
    return "generated" in rel.parts or "test" in rel.parts or "tests" in rel.parts


def _python_sizes(path: Path):
    """("file", lines) and ("function", name, lines) for one Python source; a function's lines
    run from its `def` to its last statement (decorators aside)."""
    text = path.read_text(encoding="utf-8")
    yield ("file", None, len(text.splitlines()))
    for node in ast.walk(ast.parse(text, filename=str(path))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield ("function", node.name, node.end_lineno - node.lineno + 1)


def _blank_c(text: str) -> str:
    """C source with comments, string and character literals replaced by spaces (newlines kept),
    so braces and parentheses inside them do not count."""
    out, i, n = [], 0, len(text)
    while i < n:
        two = text[i:i + 2]
        if two == "/*":
            end = text.find("*/", i + 2)
            end = n if end < 0 else end + 2
        elif two == "//":
            end = text.find("\n", i)
            end = n if end < 0 else end
        elif text[i] in "\"'":
            end = i + 1
            while end < n and text[end] != text[i] and text[end] != "\n":
                end += 2 if text[end] == "\\" else 1
            end = min(end + 1, n)
        else:
            out.append(text[i])
            i += 1
            continue
        out.append("".join(c if c == "\n" else " " for c in text[i:end]))
        i = end
    return "".join(out)


_C_HEAD = re.compile(r"([A-Za-z_]\w*)\s*\([^;{}()]*(?:\([^;{}()]*\)[^;{}()]*)*\)\s*$")


def _c_functions(text: str):
    """(name, lines) for each function definition in C source: a brace at file level whose head
    ends in `name(...)`; a function's lines run from the line of its name to its closing brace.
    Preprocessor lines are read as blank."""
    code = _blank_c(text)
    code = re.sub(r"(?m)^[ \t]*#.*(?:\\\n.*)*$", lambda m: "\n" * m.group(0).count("\n"), code)
    depth, start, head_line, name, found = 0, 0, 0, None, []
    for i, ch in enumerate(code):
        if ch == "{":
            if depth == 0:
                m = _C_HEAD.search(code[start:i])
                name = m.group(1) if m and m.group(1) not in _C_KEYWORDS else None
                if name:
                    head_line = code.count("\n", 0, start + m.start(1)) + 1
            depth += 1
        elif ch == "}":
            depth -= 1
            if depth == 0:
                if name:
                    found.append((name, code.count("\n", 0, i) + 1 - head_line + 1))
                name, start = None, i + 1
        elif ch == ";" and depth == 0:
            start = i + 1
    return found


_C_KEYWORDS = {"if", "while", "for", "switch", "sizeof", "return"}


def _offenders():
    """The set of ("file", path) / ("function", path, name) over the limits, and a readable
    line for each."""
    found = {}
    sources = [p for folder in PY_FOLDERS for p in sorted((ROOT / folder).rglob("*.py"))]
    sources += sorted(p for p in (ROOT / "firmware").rglob("*") if p.suffix in (".c", ".h"))
    for path in sources:
        rel = path.relative_to(ROOT)
        if _is_aside(rel):
            continue
        if path.suffix == ".py":
            sizes = list(_python_sizes(path))
        else:
            text = path.read_text(encoding="utf-8", errors="replace")
            sizes = [("file", None, len(text.splitlines()))]
            sizes += [("function", name, n) for name, n in _c_functions(text)]
        for kind, name, lines in sizes:
            limit = MAX_FILE_LINES if kind == "file" else MAX_FUNCTION_LINES
            if lines > limit:
                key = ("file", str(rel)) if kind == "file" else ("function", str(rel), name)
                found[key] = f"{rel}{'' if name is None else ' ' + name}: {lines} lines > {limit}"
    return found


def test_no_source_file_over_600_lines_and_no_function_over_80():
    found = _offenders()
    new = [found[k] for k in sorted(found) if k not in ALLOWED]
    assert not new, "too large (split into well-named modules/functions; " \
                    "docs/design/recipes.md): " + "; ".join(new)


def test_the_size_allow_list_holds_only_todays_offenders():
    stale = sorted(" ".join(k[1:]) for k in ALLOWED if k not in _offenders())
    assert not stale, "no longer too large: remove from ALLOWED in tests/test_layers.py: " \
                      + "; ".join(stale)


def test_the_c_scan_finds_functions_and_their_lengths():
    src = ('/* main() { */\nstatic const int t[] = { 1, 2 };\nstruct s { int a; };\n'
           'static int\nadd(int a,\n    int (*f)(int))\n{\n    if (a) { return "}"[0]; }\n'
           '    return a;\n}\n#define X(a) { a }\nvoid main(void) { for (;;) { } }\n')
    assert _c_functions(src) == [("add", 6), ("main", 1)]


def test_the_python_scan_counts_a_function_from_def_to_its_last_line(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("@staticmethod\ndef f():\n    x = 1\n\n    return x\n")
    assert list(_python_sizes(probe)) == [("file", None, 5), ("function", "f", 4)]
