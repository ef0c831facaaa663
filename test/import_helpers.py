"""What a module's source imports, at any depth: a function's lazy import counts too."""

import ast
from pathlib import Path


def imported_modules(source: str, package: str) -> list:
    """
    Return (line, module) for every import in ``source``: statements and literal calls.

    ``package`` is the package the source belongs to, for relative imports. ``from X
    import y`` counts as ``X.y`` (``from .. import bag`` in ``flexjoint_ros.core`` is
    ``flexjoint_ros.bag``); ``importlib.import_module`` / ``__import__`` with anything but
    a string literal is ``<dynamic>``, which no allow-list admits.
    """
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = package.rsplit('.', node.level - 1)[0] if node.level > 1 else package
                base = f'{parent}.{base}' if base else parent
            out += [(node.lineno, base if alias.name == '*' else f'{base}.{alias.name}')
                    for alias in node.names]
        elif isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name in ('import_module', '__import__'):
                arg = node.args[0] if node.args else None
                literal = isinstance(arg, ast.Constant) and isinstance(arg.value, str)
                out.append((node.lineno, arg.value if literal else '<dynamic>'))
    return out


def package_imports(directory: Path, package: str) -> dict:
    """Return {file name: [(line, module), ...]} of every ``*.py`` file of a package."""
    return {path.name: imported_modules(path.read_text(encoding='utf-8'), package)
            for path in sorted(directory.glob('*.py'))}
