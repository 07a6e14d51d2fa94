"""``make demo``: the node and the pose player as two processes, for a fixed time.

Runs ``wethair_node`` (the default scene: 1,000 strands x 12 particles at 60 Hz) and
``wethair_pose_player`` (a head shake, and a wetness cycle dry -> wet -> drying) for
``--seconds`` (20 by default), writes the Rerun recording ``wethair.rrd``, stops both with
SIGINT, prints a summary, the node's share of the cores and how to open the recording. Exits
0 when both processes did.
"""

import argparse
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time

from wethair_ros.tools.processes import child_env, cpu_seconds, stop_process


def summarise(log, simulating):
    """What the node's ``log`` tells a user: its summary, the rate it held, its warnings.

    ``simulating``: seconds from the node's 'simulating' line to its exit. Of the warnings,
    the last of each kind (the same text but for its numbers), at most three.
    """
    lines = []
    summary = re.search(r'\] \[wethair\]: ((\d+) steps, .*)', log)
    lines.append(summary.group(1) if summary else 'the node printed no summary')
    asked = re.search(r'simulating .* at ([0-9.]+) Hz', log)
    if summary and asked and simulating > 0.0:
        # Its steps counted from that line to its exit, over that time (polled: a little long).
        rate = int(summary.group(2)) / simulating
        ratio = re.search(r'sim_time_ratio ([0-9.]+)', summary.group(1))
        lines.append(f'{rate:.0f} steps/s of the {asked.group(1)} Hz asked'
                     + (f', {ratio.group(1)} s simulated per s (sim_time_ratio: the rest was '
                        'carried rigidly with the head)' if ratio else ''))
    latest = {}
    for line in log.splitlines():
        if '[WARN]' in line:
            said = line.split(']: ', 1)[-1]
            kind = re.sub(r'[0-9.]+', '#', said)
            latest.pop(kind, None)              # re-inserted: ordered by the last one
            latest[kind] = said
    lines += [f'the node warned: {said}' for said in list(latest.values())[-3:]]
    return lines


def main(argv=None):
    """Run the demo; returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=20.0, help='how long to simulate')
    ap.add_argument('--recording', default='wethair.rrd', help='Rerun file to write')
    ap.add_argument('--params-file', default=str(pathlib.Path(__file__).resolve().parents[2]
                                                 / 'config' / 'wethair.yaml'))
    ap.add_argument('--motion', default='shake', help='pose player motion')
    args = ap.parse_args(argv)

    env = child_env(42, keep_user_domain=True)
    recording = pathlib.Path(args.recording).resolve()
    if recording.exists():
        recording.unlink()
    node_cmd = [sys.executable, '-m', 'wethair_ros.node', '--ros-args',
                '--params-file', args.params_file, '-p', f'rerun.path:={recording}']
    player_cmd = [sys.executable, '-m', 'wethair_ros.pose_player', '--ros-args',
                  '-p', f'motion:={args.motion}', '-p', 'amplitude_deg:=30.0',
                  '-p', 'frequency_hz:=0.7', '-p', 'wetness_schedule:=cycle',
                  '-p', f'wetness_period:={max(args.seconds, 1.0) * 1.25}']
    print(f'demo: node + pose player for {args.seconds:g} s '
          f"(ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}), recording {recording}", flush=True)
    log = tempfile.NamedTemporaryFile('w+', prefix='wethair_node_', suffix='.log',
                                      delete=False)
    node = subprocess.Popen(node_cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    # The node announces itself once its kernels are compiled; start the motion then.
    deadline = time.monotonic() + 180.0
    simulating_since = None
    while time.monotonic() < deadline and node.poll() is None:
        if 'simulating' in pathlib.Path(log.name).read_text():
            simulating_since = time.monotonic()
            break
        time.sleep(0.2)
    player = subprocess.Popen(player_cmd, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.STDOUT)
    try:
        start, cpu_start = time.monotonic(), cpu_seconds(node.pid)
        end = start + args.seconds
        while time.monotonic() < end and node.poll() is None:
            time.sleep(0.2)
        cpu_used = cpu_seconds(node.pid) - cpu_start if node.poll() is None else None
        wall = time.monotonic() - start
    finally:
        player_status = stop_process(player, 20.0)
        node_status = stop_process(node, 20.0)
        simulating = 0.0 if simulating_since is None else time.monotonic() - simulating_since
    text = pathlib.Path(log.name).read_text()
    for line in summarise(text, simulating):
        print(f'demo: {line}')
    if cpu_used is not None and cpu_used >= 0.0:
        cores = os.cpu_count() or 1
        left = 100 * (1 - cpu_used / (wall * cores))
        print(f'demo: the node used {100 * cpu_used / wall:.0f} % of a core while running, '
              f'{left:.0f} % of the {cores} cores left to the rest')
    if node_status != 0 or player_status != 0 or not recording.exists():
        print(f'demo: FAILED (node exit {node_status}, player exit {player_status}); node log:')
        print(text[-4000:])
        return 1
    size_mb = recording.stat().st_size / 1e6
    print(f'demo: wrote {recording} ({size_mb:.1f} MB)')
    print(f'demo: open it with:  {pathlib.Path(sys.executable).parent / "rerun"} {recording}')
    os.unlink(log.name)
    return 0


if __name__ == '__main__':
    sys.exit(main())
