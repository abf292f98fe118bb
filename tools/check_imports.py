#!/usr/bin/env python3
"""Import discipline of the installed packages (contracts, shared, services): pure stdlib.

Three rules (issue 15), one line per violation as `path:line: rule: message`:

- `cycle`: the modules import each other in a circle. Every import counts as an edge:
  module level, function level and `if TYPE_CHECKING:` alike, so moving an import into
  a function (or under TYPE_CHECKING) does not hide a cycle, it only delays it. One line
  per strongly connected component, naming one shortest cycle through it.
- `private`: a module reaches another module's underscore name: `from m import _x`,
  `m._x` on an imported module, or a private module `pkg._m` from outside `pkg`. A
  module's own underscore names are its business; a private module is private to its
  package.
- `function-import`: a function imports a project module. That is how a cycle is
  dodged, so each one must say why it is lazy: `# lazy-import: <reason>` (an optional
  extra, start-up cost) on the import's line or on a comment line above it (with only
  imports and comments in between: one pragma for a group) accepts it. Imports of third-party
  and standard-library modules inside functions are not reported (the optional extras
  are imported where they are used, shared/extras.py).

Scope: the packages pyproject.toml installs. tests/ and scripts/ are leaves: nothing
installed imports them (a `tests`/`scripts` import from an installed module is a
`private` violation: test code is private to the suite), and white-box tests may import
underscore names of what they test.

Violations that other work still has to remove are listed in the allowlist
(tools/import_allowlist.txt): `<key>  # issue N: why`, one per line, the key being the
part of the message after `rule: ` without line numbers. The check fails on a violation
not in the list and on a listed entry that no longer occurs, so the list only shrinks.

Usage: python tools/check_imports.py [--root DIR] [--packages a,b] [--allowlist FILE]
Exit 0: clean; 1: violations (or stale allowlist entries); 2: usage/parse errors.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict, deque
from dataclasses import dataclass
from pathlib import Path

DEFAULT_PACKAGES = ("contracts", "shared", "services")
LEAF_PACKAGES = ("tests", "scripts")
PRAGMA = "# lazy-import:"


@dataclass(frozen=True)
class Violation:
    path: str
    line: int
    rule: str
    key: str  # stable across line moves: what the allowlist matches
    detail: str = ""

    def render(self) -> str:
        extra = f" ({self.detail})" if self.detail else ""
        return f"{self.path}:{self.line}: {self.rule}: {self.key}{extra}"


@dataclass(frozen=True)
class Edge:
    src: str
    dst: str
    path: str
    line: int


def discover(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Module name -> file, for every .py under the given top-level packages."""
    modules: dict[str, Path] = {}
    for pkg in packages:
        base = root / pkg
        if not base.is_dir():
            continue
        for f in sorted(base.rglob("*.py")):
            rel = f.relative_to(root).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts.pop()
            if any(not p.isidentifier() for p in parts):
                continue
            modules[".".join(parts)] = f
    return modules


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__")) and name != "_"


def _private_module_part(target: str, importer: str) -> str | None:
    """The first private component of `target` whose package does not contain `importer`."""
    parts = target.split(".")
    for i, p in enumerate(parts):
        if _is_private(p):
            pkg = ".".join(parts[:i])
            if not (importer == pkg or importer.startswith(pkg + ".")):
                return ".".join(parts[: i + 1])
    return None


class _Scanner(ast.NodeVisitor):
    def __init__(self, module: str, path: Path, rel: str, modules: dict[str, Path], is_pkg: bool,
                 top: tuple[str, ...]) -> None:
        self.module, self.rel, self.modules, self.is_pkg, self.top = module, rel, modules, is_pkg, top
        self.lines = path.read_text(encoding="utf-8").splitlines()
        self.edges: list[Edge] = []
        self.violations: list[Violation] = []
        self.func: list[str] = []  # enclosing function/class names
        self.in_function = 0
        #: local name -> project module it is bound to (for `alias._x` attribute access)
        self.aliases: dict[str, str] = {}

    # -- scopes ---------------------------------------------------------------------------
    def _scoped(self, node: ast.AST, name: str, function: bool) -> None:
        self.func.append(name)
        self.in_function += function
        self.generic_visit(node)
        self.in_function -= function
        self.func.pop()

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        self._scoped(node, node.name, True)

    def visit_AsyncFunctionDef(self, node: ast.AsyncFunctionDef) -> None:
        self._scoped(node, node.name, True)

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        self._scoped(node, node.name, False)

    # -- imports --------------------------------------------------------------------------
    def _project(self, name: str) -> bool:
        return name.split(".")[0] in self.top

    def _existing(self, name: str) -> str | None:
        """The longest prefix of `name` that is a project module."""
        parts = name.split(".")
        while parts:
            cand = ".".join(parts)
            if cand in self.modules:
                return cand
            parts.pop()
        return None

    def _edge(self, target: str, node: ast.stmt) -> None:
        if target.split(".")[0] in LEAF_PACKAGES:
            self.violations.append(Violation(self.rel, node.lineno, "private",
                                             f"{self.module} -> {target}",
                                             "installed code must not import the test suite or scripts"))
            return
        dst = self._existing(target)
        if dst is None:
            return
        if dst != self.module:
            self.edges.append(Edge(self.module, dst, self.rel, node.lineno))
        priv = _private_module_part(dst, self.module)
        if priv is not None:
            self.violations.append(Violation(self.rel, node.lineno, "private", f"{self.module} -> {priv}",
                                             "a private module, imported from outside its package"))
        if self.in_function and not self._lazy_pragma(node):
            where = ".".join(self.func)
            self.violations.append(Violation(self.rel, node.lineno, "function-import",
                                             f"{self.module}:{where} -> {dst}",
                                             f"hoist it, or say why it is lazy with '{PRAGMA} <reason>'"))

    def _lazy_pragma(self, node: ast.stmt) -> bool:
        """`# lazy-import: <reason>` with a reason: on one of the statement's lines, or on
        a comment line above it with only imports and comments in between (one pragma
        for a group of lazy imports)."""
        def says_why(line: str) -> bool:
            return PRAGMA in line and bool(line.split(PRAGMA, 1)[1].strip())

        if any(says_why(line) for line in self.lines[node.lineno - 1: node.end_lineno or node.lineno]):
            return True
        k = node.lineno - 2
        while k >= 0:
            text = self.lines[k].strip()
            if text.startswith("#"):
                if says_why(text):
                    return True
            elif not (text.startswith(("from ", "import ")) or text in (")",) or text.endswith(",")):
                return False
            k -= 1
        return False

    def _private_name(self, owner: str, name: str, line: int) -> None:
        if _is_private(name) and owner != self.module:
            self.violations.append(Violation(self.rel, line, "private", f"{self.module} -> {owner}.{name}",
                                             "another module's underscore name: make it public where it lives"))

    def visit_Import(self, node: ast.Import) -> None:
        for a in node.names:
            if not self._project(a.name) and a.name.split(".")[0] not in LEAF_PACKAGES:
                continue
            self._edge(a.name, node)
            if a.asname:
                self.aliases[a.asname] = a.name
            else:
                self.aliases[a.name.split(".")[0]] = a.name.split(".")[0]

    def _resolve_from(self, node: ast.ImportFrom) -> str | None:
        if node.level == 0:
            return node.module
        base = self.module.split(".")
        if not self.is_pkg:
            base = base[:-1]
        if node.level > 1:
            base = base[: len(base) - (node.level - 1)]
        return ".".join(base + ([node.module] if node.module else []))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        src = self._resolve_from(node)
        if not src or (not self._project(src) and src.split(".")[0] not in LEAF_PACKAGES):
            return
        plain = []
        for a in node.names:
            sub = f"{src}.{a.name}"
            if sub in self.modules:  # `from pkg import module`
                self._edge(sub, node)
                self.aliases[a.asname or a.name] = sub
            else:
                plain.append(a.name)
        if plain or not node.names:
            self._edge(src, node)
            owner = self._existing(src)
            for name in plain:
                if owner is not None:
                    self._private_name(owner, name, node.lineno)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        chain: list[str] = []
        cur: ast.expr = node
        while isinstance(cur, ast.Attribute):
            chain.append(cur.attr)
            cur = cur.value
        if isinstance(cur, ast.Name) and cur.id in self.aliases:
            mod = self.aliases[cur.id]
            for attr in reversed(chain):
                if f"{mod}.{attr}" in self.modules:
                    mod = f"{mod}.{attr}"
                    continue
                self._private_name(mod, attr, node.lineno)
                break
            return  # the whole chain is handled; do not revisit its inner Attributes
        self.generic_visit(node)


def scan(root: Path, packages: tuple[str, ...]) -> tuple[list[Edge], list[Violation], list[str]]:
    modules = discover(root, packages)
    edges: list[Edge] = []
    violations: list[Violation] = []
    errors: list[str] = []
    for mod, path in modules.items():
        rel = path.relative_to(root).as_posix()
        try:
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
        except SyntaxError as e:
            errors.append(f"{rel}:{e.lineno}: syntax error: {e.msg}")
            continue
        s = _Scanner(mod, path, rel, modules, path.name == "__init__.py", packages)
        s.visit(tree)
        edges += s.edges
        violations += s.violations
    violations += cycles(edges)
    return edges, violations, errors


def _sccs(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative: no recursion limit)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    out.append(sorted(comp))
    return out


def cycles(edges: list[Edge]) -> list[Violation]:
    graph: dict[str, set[str]] = defaultdict(set)
    first: dict[tuple[str, str], Edge] = {}
    for e in edges:
        graph[e.src].add(e.dst)
        graph.setdefault(e.dst, set())
        key = (e.src, e.dst)
        if key not in first or (e.path, e.line) < (first[key].path, first[key].line):
            first[key] = e
    out = []
    for comp in _sccs(graph):
        if len(comp) < 2:
            continue
        members = set(comp)
        start = comp[0]
        # Shortest cycle through `start` inside the component (BFS back to it).
        prev: dict[str, str] = {}
        q = deque([start])
        found = None
        while q and found is None:
            v = q.popleft()
            for w in sorted(graph[v] & members):
                if w == start:
                    found = v
                    break
                if w not in prev:
                    prev[w] = v
                    q.append(w)
        path = [start]
        v = found
        while v is not None and v != start:
            path.insert(1, v)
            v = prev.get(v)
        path.append(start)
        hops = [first[(a, b)] for a, b in zip(path, path[1:], strict=False)]
        via = "; ".join(f"{h.src} -> {h.dst} at {h.path}:{h.line}" for h in hops)
        e0 = hops[0]
        out.append(Violation(e0.path, e0.line, "cycle", "cycle " + " ".join(comp), f"e.g. {via}"))
    return out


def read_allowlist(path: Path) -> tuple[dict[str, int], list[str]]:
    """Allowlisted keys (-> line number) and format errors: every entry names its issue."""
    entries: dict[str, int] = {}
    errors: list[str] = []
    if not path.is_file():
        return entries, errors
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        text = raw.strip()
        if not text or text.startswith("#"):
            continue
        key, sep, comment = text.partition("#")
        key = key.strip()
        if not sep or "issue" not in comment.lower():
            errors.append(f"{path}:{n}: allowlist: entry without '# issue N: why' comment: {key}")
        entries[key] = n
    return entries, errors


def allow_key(v: Violation) -> str:
    """The allowlist's spelling of a violation: `<rule> <key>` (cycles read `cycle ...`)."""
    return v.key if v.rule == "cycle" else f"{v.rule} {v.key}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent)
    ap.add_argument("--packages", default=",".join(DEFAULT_PACKAGES))
    ap.add_argument("--allowlist", type=Path, default=None,
                    help="default: tools/import_allowlist.txt under --root")
    args = ap.parse_args(argv)
    root: Path = args.root.resolve()
    packages = tuple(p for p in args.packages.split(",") if p)
    allow_path = args.allowlist or root / "tools" / "import_allowlist.txt"

    _, violations, errors = scan(root, packages)
    allowed, allow_errors = read_allowlist(allow_path)
    errors += allow_errors

    seen: set[str] = set()
    new = []
    for v in sorted(violations, key=lambda v: (v.path, v.line, v.rule, v.key)):
        k = allow_key(v)
        seen.add(k)
        if k not in allowed:
            new.append(v)
    stale = [(n, k) for k, n in allowed.items() if k not in seen]

    for e in errors:
        print(e)
    for v in new:
        print(v.render())
    for n, k in sorted(stale):
        print(f"{allow_path.name}:{n}: allowlist: no longer occurs, remove the entry: {k}")
    waived = len(seen & set(allowed))
    if errors and not new and not stale:
        return 2
    if new or stale or errors:
        print(f"check-imports: {len(new)} new violation(s), {len(stale)} stale allowlist entr(y/ies), "
              f"{waived} allowlisted", file=sys.stderr)
        return 1
    print(f"check-imports: clean ({waived} allowlisted violation(s) left, {allow_path.name})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
