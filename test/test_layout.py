"""The runtime does not depend on the development tools beside it (``wethair_ros.tools``)."""

import subprocess
import sys

RUNTIME = ('wethair_ros.node', 'wethair_ros.pose_player', 'wethair_ros.sim',
           'wethair_ros.sim.simulator')


def test_runtime_never_imports_the_tools():
    code = ('import sys\n'
            + ''.join(f'import {name}\n' for name in RUNTIME)
            + "print(sorted(m for m in sys.modules if m.startswith('wethair_ros.tools')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == '[]', out
