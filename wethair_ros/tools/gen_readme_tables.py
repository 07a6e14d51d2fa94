"""Regenerate the README's topic and parameter tables from the code's own declarations.

Run ``python -m wethair_ros.tools.gen_readme_tables`` after changing
``wethair_ros/parameters.py`` or ``wethair_ros/interface.py``; ``test/test_docs.py`` fails when
the README is out of date.
"""

import pathlib
import re

from wethair_ros.interface import ENDPOINTS
from wethair_ros.parameters import PARAMETERS

README = pathlib.Path(__file__).resolve().parents[2] / 'README.md'


def _cell(text):
    return str(text).replace('|', '\\|')


def _default(p):
    if isinstance(p.default, bool):
        return 'true' if p.default else 'false'
    if isinstance(p.default, str):
        return f'`"{p.default}"`'
    if isinstance(p.default, tuple):
        return '`[' + ', '.join(f'{v:g}' for v in p.default) + ']`'
    return f'`{p.default:g}`' if isinstance(p.default, float) else f'`{p.default}`'


def _allowed(p):
    if p.choices:
        return ' \\| '.join(f'`{c}`' for c in p.choices)
    if p.range:
        return f'{p.range[0]:g} .. {p.range[1]:g}'
    return ''


def interface_table():
    """Markdown table of topics and services."""
    rows = ['| name | kind | type | QoS | meaning |', '|---|---|---|---|---|']
    for e in ENDPOINTS:
        rows.append(f'| `{e.name}` | {e.kind} | `{e.type}` | {_cell(e.qos)} | '
                    f'{_cell(e.description)} |')
    return '\n'.join(rows)


def parameter_table():
    """Markdown table of every parameter."""
    rows = ['| name | type | default | range | unit | live | meaning |',
            '|---|---|---|---|---|---|---|']
    for p in PARAMETERS:
        rows.append(f'| `{p.name}` | {p.type_name} | {_default(p)} | {_allowed(p)} | '
                    f'{p.unit} | {"no" if p.read_only else "yes"} | {_cell(p.description)} |')
    return '\n'.join(rows)


TABLES = {'interface': interface_table, 'parameters': parameter_table}


def render(text):
    """``text`` with every generated block replaced by its current contents."""
    for key, make in TABLES.items():
        pattern = re.compile(rf'(<!-- {key}:begin -->\n).*?(<!-- {key}:end -->)', re.S)
        if not pattern.search(text):
            raise ValueError(f'README has no <!-- {key}:begin/end --> block')
        text = pattern.sub(lambda m: m.group(1) + make() + '\n' + m.group(2), text)
    return text


if __name__ == '__main__':
    README.write_text(render(README.read_text()))
    print(f'updated {README}')
