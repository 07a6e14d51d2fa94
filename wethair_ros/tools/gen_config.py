"""Write config/wethair.yaml from the parameter table (every parameter, with a comment).

Run: ``python -m wethair_ros.tools.gen_config``. ``test/test_docs.py`` fails when the file and the
table disagree.
"""

import pathlib

from wethair_ros.parameters import PARAMETERS

HEADER = """\
# Parameters of the wethair node, every one at its default, with what it means.
# Start: ros2 run wethair_ros wethair_node --ros-args --params-file config/wethair.yaml
# Generated from wethair_ros/parameters.py by wethair_ros/tools/gen_config.py.
/**:
  ros__parameters:
"""


def yaml_value(value):
    """``value`` written as YAML that ROS reads back with the same type."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        text = repr(value)
        return text if ('.' in text or 'e' in text) else text + '.0'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (tuple, list)):
        return '[' + ', '.join(yaml_value(float(v)) for v in value) + ']'

    return '"' + value.replace('"', '\\"') + '"'


def comment(param):
    """The comment line of one parameter."""
    parts = [param.description]
    if param.unit:
        parts.append(f'[{param.unit}]')
    if param.range is not None:
        parts.append(f'range {param.range[0]:g} .. {param.range[1]:g}')
    if param.choices:
        parts.append('one of ' + ' | '.join(param.choices))
    if param.read_only:
        parts.append('(read-only)')
    return ' '.join(parts)


def render():
    """The whole YAML text."""
    lines = [HEADER.rstrip('\n')]
    section = None
    for p in PARAMETERS:
        head = p.name.split('.')[0] if '.' in p.name else ''
        if head != section:
            lines.append('')
            section = head
        lines.append(f'    # {comment(p)}')
        lines.append(f'    {p.name}: {yaml_value(p.default)}')
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    path = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'wethair.yaml'
    path.write_text(render())
    print(f'wrote {path}')
