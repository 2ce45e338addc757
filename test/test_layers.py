"""The package's layers depend one way: core <- bag <- ros <- cli, read from the imports.

- ``core`` (the control core) imports nothing of the other layers and no ROS package;
- ``bag`` imports ``core`` and ``cdr`` only;
- ``ros`` imports ``core``, ``bag`` and ``cdr``;
- ``cli`` (the command layer) sits on top and may import anything;
- a module that imports matplotlib (the figures) is imported by the command layer only.

``errors`` and the package's ``__init__`` (the version) are importable from every layer.
Imports inside functions count the same as those at the top of a module.
"""

import ast
from pathlib import Path
import subprocess
import sys

PACKAGE = 'cob_icm_controller'
ROOT = Path(__file__).resolve().parent.parent / PACKAGE

#: which layers each layer may import (besides itself and the shared modules)
MAY_IMPORT = {
    'core': set(),
    'cdr': set(),
    'bag': {'core', 'cdr'},
    'ros': {'core', 'bag', 'cdr'},
    'plots': {'core', 'bag', 'cdr'},
    'cli': {'core', 'bag', 'cdr', 'ros', 'plots'},
}
SHARED = {PACKAGE, f'{PACKAGE}.errors'}
#: the ROS client library and the message packages: never in the control core
ROS_PACKAGES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
                'sensor_msgs', 'nav_msgs', 'trajectory_msgs', 'diagnostic_msgs',
                'rosgraph_msgs', 'tf2_msgs')

#: Imports that break the rules today, each with the reason; the work that removes one
#: also removes its line here (the test fails on a line that no longer matches anything).
ALLOWED: set[tuple[str, str]] = set()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _imports(path: Path):
    """Yield every module name ``path`` imports, relative imports resolved."""
    name = _module_name(path)
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            yield target
            for alias in node.names:      # `from . import convert` imports a module
                candidate = f'{target}.{alias.name}'
                if _is_module(candidate):
                    yield candidate


def _is_module(name: str) -> bool:
    rel = Path(*name.split('.')[1:]) if '.' in name else Path()
    return name.startswith(PACKAGE + '.') and (
        (ROOT / rel).with_suffix('.py').is_file() or (ROOT / rel / '__init__.py').is_file())


def _draws(path: Path) -> bool:
    return any(imp.split('.')[0] == 'matplotlib' for imp in _imports(path))


def _layer(module: str, drawing: set) -> str | None:
    """Return the layer of a package module, None for the shared ones."""
    if module in SHARED or not module.startswith(PACKAGE + '.'):
        return None
    if module in drawing:
        return 'plots'
    first = module.split('.')[1]
    if first in ('core', 'bag', 'ros', 'cli', 'cdr'):
        return first
    if first == 'plots':
        return 'plots'
    raise AssertionError(f'{module}: a module outside every layer; add it to MAY_IMPORT')


def _package_modules():
    files = sorted(ROOT.rglob('*.py'))
    assert len(files) > 20, 'the package was not found'
    return {_module_name(p): p for p in files}


def _owning_module(target: str, modules: dict) -> str:
    """Return the package module a dotted import name falls into."""
    while target not in modules and '.' in target:
        target = target.rpartition('.')[0]
    return target


def _edges():
    modules = _package_modules()
    drawing = {name for name, path in modules.items() if _draws(path)}
    for name, path in modules.items():
        for target in set(_imports(path)):
            yield name, target, modules, drawing


def _violations():
    found = set()
    for name, target, modules, drawing in _edges():
        if not target.startswith(PACKAGE):
            continue
        target = _owning_module(target, modules)
        src, dst = _layer(name, drawing), _layer(target, drawing)
        if src is None or dst is None or src == dst:
            continue
        if dst not in MAY_IMPORT[src]:
            found.add((name, target))
    return found


def test_layers_import_one_way():
    unexpected = sorted(_violations() - ALLOWED)
    assert not unexpected, 'imports against the layers:\n' + '\n'.join(
        f'  {a} imports {b}' for a, b in unexpected)


def test_the_allowed_exceptions_are_still_needed():
    stale = sorted(ALLOWED - _violations())
    assert not stale, 'no longer imported, remove from ALLOWED:\n' + '\n'.join(
        f'  {a} -> {b}' for a, b in stale)


def test_the_core_imports_no_ros_package():
    offenders = sorted(
        (name, target) for name, target, _, _ in _edges()
        if name.startswith(f'{PACKAGE}.core') and target.split('.')[0] in ROS_PACKAGES)
    assert not offenders, offenders


def test_the_core_loads_without_rclpy():
    """Importing every core module in a fresh interpreter loads neither rclpy nor matplotlib."""
    names = [name for name in _package_modules() if name.startswith(f'{PACKAGE}.core')]
    code = ('import importlib, sys\n'
            f'for name in {names!r}: importlib.import_module(name)\n'
            'print(sorted(m for m in sys.modules if m.split(".")[0] in '
            f'{ROS_PACKAGES + ("matplotlib",)!r}))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.strip() == '[]', out


def test_the_reader_resolves_relative_imports(tmp_path):
    """The import reader itself: a relative import of a sibling names the sibling module."""
    names = set(_imports(ROOT / 'ros' / 'demo.py'))
    assert f'{PACKAGE}.ros.convert' in names
    assert f'{PACKAGE}.core.base' in names
