"""No import cycle between the modules of the workspace, lazy imports inside functions included: the
arrows run one way (core <- nodes <- tools and demo), so each module can be read after the ones it uses."""
import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def module_name(path, src):
    parts = path.relative_to(src).with_suffix('').parts[1:]        # src/<pkg>/<pkg>/m.py -> <pkg>.m
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def import_graph(src):
    """{module: {workspace modules it imports}} for every <pkg>/<pkg>/*.py below src."""
    files = {module_name(p, src): p for p in sorted(src.glob('*/*/*.py'))}
    graph = {}
    for name, path in files.items():
        package = name if path.name == '__init__.py' else name.rpartition('.')[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ''
                if node.level:
                    base = '.'.join(package.split('.')[:len(package.split('.')) - node.level + 1] + [base]).strip('.')
                for alias in node.names:              # from . import clf imports the module, not the package
                    targets.add(f'{base}.{alias.name}' if f'{base}.{alias.name}' in files else base)
        graph[name] = {t for t in targets if t in files and t != name}
    return graph


def cycles(graph):
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle_between_modules():
    graph = import_graph(ROOT / 'src')
    assert len(graph) > 30 and graph['lcbf_core.filter'] >= {'lcbf_core.clf', 'lcbf_core.dcache'}
    assert cycles(graph) == [], 'import cycles: ' + '; '.join(' <-> '.join(c) for c in cycles(graph))


def test_a_lazy_import_cycle_is_found(tmp_path):
    package = tmp_path / 'pkg' / 'pkg'
    package.mkdir(parents=True)
    (package / '__init__.py').write_text('')
    (package / 'a.py').write_text('from .b import B\n')
    (package / 'b.py').write_text('def f():\n    from .a import A\n')
    (package / 'c.py').write_text('from pkg import a\n')
    graph = import_graph(tmp_path)
    assert graph['pkg.c'] == {'pkg.a'}
    assert cycles(graph) == [['pkg.a', 'pkg.b']]
