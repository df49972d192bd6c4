"""Chaos under m4m_bringup: nodes SIGKILLed during Retrieve goals, over DDS between processes.

m4m_bringup runs arm_planner, mapf_planner, two sim_validators and the planner, with restarts
for all but the planner (the validators by default, the planning nodes by this suite file). The
commander sends a series of Retrieve goals on level-1 and level-2 reference scenes while a
seeded killer SIGKILLs one random planning node during each. Every goal must end, with success
or an error code, within its budget plus 10 s; bring-up must report every death and restart
the node; and once the restarted nodes serve again, the next goal must succeed.
"""

from __future__ import annotations

import collections
import os
import random
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from commander_harness import Harness  # noqa: E402
from m4m_msgs.action import Retrieve  # noqa: E402
from node_processes import ros_env, wait_for  # noqa: E402

DOMAIN_ID = 32  # distinct per ROS test module (see test/ros/README.md)
SEED = 20261225
BUDGET = 20.0
"""Planning budget of every goal, seconds."""
OVERRUN = 10.0
"""How long after its budget a goal may end at the latest, seconds."""
CHAOS_SCENES = ('100002', '100000', '100011', '200004', '100015')
"""One goal each, with a kill during it (level 1: 5 movables, level 2: 10; all need pushes)."""
FINAL_SCENE = '100002'
"""The goal after the chaos (seed 0, as the first chaos goal; one push)."""
FINAL_BUDGET = 30.0
"""Its budget, seconds: room for a machine under load."""
VICTIMS = ('arm_planner', 'mapf_planner', 'sim_validator_1', 'sim_validator_2')
KILL_AFTER = (0.3, 2.5)
"""A goal's kill comes this many seconds (uniform) after the goal was sent."""
R = Retrieve.Result
CODES = {getattr(R, n): n for n in dir(R) if n.isupper() and isinstance(getattr(R, n), int)}

SUITE = {
    'nodes': [
        {'name': 'arm_planner', 'restart': True, 'max_restarts': 10, 'restart_delay': 0.5},
        {'name': 'mapf_planner', 'restart': True, 'max_restarts': 10, 'restart_delay': 0.5},
        {'name': 'sim_validator', 'count': 2, 'max_restarts': 10, 'restart_delay': 0.5},
        {'name': 'planner', 'args': ['--ros-args', '-p', 'call_margin:=5.0']},
    ]
}


class Suite:
    """m4m_bringup as a process, its log, and the instances' current pids."""

    def __init__(self, tmp: Path) -> None:
        suite = tmp / 'chaos_suite.yaml'
        suite.write_text(yaml.safe_dump(SUITE), encoding='utf-8')
        self.log = tmp / 'bringup.log'
        with self.log.open('wb') as out:
            self.process = subprocess.Popen(
                [sys.executable, '-m', 'm4m_ros.bringup', '--suite', str(suite)],
                env=ros_env(tmp, DOMAIN_ID),
                stdout=out,
                stderr=subprocess.STDOUT,
            )

    def text(self) -> str:
        return self.log.read_text(errors='replace')

    def pids(self) -> dict[str, int]:
        """The latest pid of every instance started or restarted."""
        found = re.findall(r'(?:started|restarted) (\w+) \(pid (\d+)\)', self.text())
        return {name: int(pid) for name, pid in found}

    def serving(self, instance: str) -> bool:
        """True once the instance's latest process says it serves."""
        text = self.text()
        starts = len(re.findall(rf'(?:started|restarted) {instance} \(pid', text))
        ready = len(re.findall(rf'^\[{instance}\] .*serving', text, flags=re.MULTILINE))
        return starts > 0 and ready >= starts

    def stop(self) -> int:
        self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


@dataclass
class Tally:
    """What happened, for the report and the assertions."""

    outcomes: collections.Counter[str] = field(default_factory=collections.Counter)
    kills: collections.Counter[str] = field(default_factory=collections.Counter)
    overruns: list[float] = field(default_factory=list)

    def report(self) -> str:
        return (
            f'chaos: {sum(self.outcomes.values())} goals, kills {dict(self.kills)}, '
            f'outcomes {dict(self.outcomes)}, max overrun beyond the budget '
            f'{max(self.overruns, default=0.0):.1f} s'
        )


@pytest.fixture(scope='module')
def suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Suite, Harness]]:
    tmp = tmp_path_factory.mktemp('chaos')
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        running = Suite(tmp)
        harness = Harness(DOMAIN_ID, settle=0.5)
        try:
            instances = (*VICTIMS, 'planner')
            assert wait_for(lambda: all(running.serving(i) for i in instances), 60.0), (
                running.text()[-3000:]
            )
            assert harness.commander.wait_until_ready(30.0)
            yield running, harness
        finally:
            harness.close()
            running.stop()


@pytest.mark.slow
def test_goals_end_with_a_code_while_nodes_are_killed(suite: tuple[Suite, Harness]) -> None:
    running, harness = suite
    commander = harness.commander
    pick = random.Random(SEED)
    tally = Tally()
    for index, scene in enumerate(CHAOS_SCENES):
        ooi = harness.publish(scene)
        victim = pick.choice(VICTIMS)
        delay = pick.uniform(*KILL_AFTER)
        sent = time.monotonic()
        assert commander.retrieve(ooi, budget=BUDGET, seed=index, execute=False), (
            commander.last_error()
        )
        wait_for(commander.is_task_complete, delay)
        killed = 'nothing killed (the goal ended first)'
        if not commander.is_task_complete():
            os.kill(running.pids()[victim], signal.SIGKILL)
            tally.kills[victim] += 1
            killed = f'{victim} killed at {time.monotonic() - sent:.1f} s'
        assert wait_for(commander.is_task_complete, BUDGET + OVERRUN + 20.0), running.text()[
            -3000:
        ]
        ended = time.monotonic() - sent
        code, message = commander.last_error()
        name = CODES.get(code, f'unknown code {code}')
        tally.outcomes[name] += 1
        tally.overruns.append(max(ended - BUDGET, 0.0))
        print(f'goal {index} ({scene}): {killed}; {name} after {ended:.1f} s; {message[:160]}')
        assert code in CODES, message
        assert ended <= BUDGET + OVERRUN, f'goal {index} ({scene}) ended after {ended:.1f} s'
        # The next goal starts once the killed node serves again.
        assert wait_for(lambda: all(running.serving(v) for v in VICTIMS), 60.0), running.text()[
            -3000:
        ]
    time.sleep(2.0)
    ooi = harness.publish(FINAL_SCENE)
    sent = time.monotonic()
    assert commander.retrieve(ooi, budget=FINAL_BUDGET, seed=0, execute=False)
    assert wait_for(commander.is_task_complete, FINAL_BUDGET + OVERRUN + 20.0)
    ended = time.monotonic() - sent
    code, message = commander.last_error()
    tally.outcomes[f'{CODES.get(code, code)} (after the chaos)'] += 1
    tally.overruns.append(max(ended - FINAL_BUDGET, 0.0))
    print(f'final goal ({FINAL_SCENE}): {CODES.get(code, code)} after {ended:.1f} s; {message}')
    print(tally.report())
    text = running.text()
    assert code == R.SUCCESS, (message, text[-3000:])
    assert running.process.poll() is None, text[-3000:]
    assert 'InvalidHandle' not in text
    for victim, count in tally.kills.items():
        deaths = re.findall(rf'{victim} died after [\d.]+ s \(exit code -9\)', text)
        assert len(deaths) == count, (victim, count, text[-3000:])
        assert len(re.findall(rf'restarted {victim} \(pid', text)) == count
    assert sum(tally.kills.values()) >= 3, tally.report()
