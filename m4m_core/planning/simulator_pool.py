"""Where push validation's simulations run: the `SimulatorPool` port and the process pool.

`m4m_core.planning.push_validation.PushValidation` decides what is simulated, in which order,
which candidate is chosen and whether a simulation still fits in the time left; a
`SimulatorPool` only runs the simulations. Two implementations share this port:

- `ProcessSimulatorPool` (here): one simulator in this process for the candidates simulated one
  after the other and for whole plans, and, for batches simulated side by side, a pool of
  worker processes holding one simulator each (``m4m plan --workers``, the benchmark);
- ``m4m_ros.validator_pool.ValidatorNodePool``: the ``sim_validator`` nodes of the ROS suite.

Every simulation is a `PushTask`, judged by `evaluate` wherever it runs, so a candidate gets
the same outcome from either pool. A simulator keeps a snapshot of the world after each
committed push (`m4m_core.sim.validator`) and resumes from it; a simulator that did not see the
committed prefix replays it from the start, with the same result.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.sim.report import PushOutcome, SimulationReport


class PlanSimulator(Protocol):
    """Simulates pushes in isolation and plans from the initial state (`Validator`)."""

    def run(self, steps: Sequence[PlanStep], *, stop_at_first: bool = False) -> SimulationReport:
        """Execute the steps in order, each followed by the settle; report every violation."""
        ...

    def simulate_push(
        self,
        scene_poses: Mapping[int, Pose],
        arm_start: Sequence[float],
        trajectory: JointTrajectory,
        pushed_object_id: int,
    ) -> PushOutcome:
        """Simulate one push from the given object poses with the arm teleported to its start."""
        ...


class ResumingSimulator(PlanSimulator, Protocol):
    """A `PlanSimulator` that resumes runs from snapshots and tells how far (`Validator`)."""

    def resumable_steps(self, steps: Sequence[PlanStep]) -> int:
        """How many leading steps ``run(steps)`` would resume from a snapshot, not simulate."""
        ...


SimulatorFactory = Callable[[], ResumingSimulator]
"""A picklable callable building one simulator (e.g. ``functools.partial(Validator, scene)``)."""


@dataclass(frozen=True, slots=True)
class PushTask:
    """One candidate push to simulate after the committed ones (picklable).

    Attributes:
        committed: the pushes already in the plan, replayed first from the scene's initial
            state.
        trajectory: the candidate push (approach, push, retreat).
        object_id: the movable object the candidate pushes.
        poses: every non-shelf object's pose after the committed pushes; the pushed object's
            displacement is measured from here, and a first push starts from these poses.
        min_displacement: least displacement of the pushed object of a valid push, metres.
        world: the world simulated: 0 the nominal scene, k > 0 the k-th perturbed one
            (`m4m_core.sim.uncertainty`).
    """

    committed: tuple[PlanStep, ...]
    trajectory: JointTrajectory
    object_id: int
    poses: Mapping[int, Pose]
    min_displacement: float
    world: int = 0

    @property
    def steps(self) -> tuple[PlanStep, ...]:
        """The committed pushes, then this candidate."""
        push = PlanStep(StepKind.PUSH, self.trajectory, object_id=self.object_id)
        return (*self.committed, push)


def evaluate(simulator: PlanSimulator, task: PushTask) -> PushOutcome:
    """The outcome of one candidate push (paper §IV-C, SimulatePush; docs/reference.md §2.5).

    A push with nothing committed before it is simulated alone, from the task's poses with the
    arm at the trajectory's start (the reference's check). A later push is simulated by
    replaying the committed pushes before it from the scene's initial state, exactly as the
    finished plan is replayed (``m4m simulate``): there the arm carries the small tracking error
    of the earlier trajectories, and pushes that were valid in isolation were seen to touch the
    shelf in the replay.
    """
    if not task.committed:
        arm_start = task.trajectory.arm_positions(0)
        return simulator.simulate_push(task.poses, arm_start, task.trajectory, task.object_id)
    report = simulator.run(task.steps, stop_at_first=True)
    return PushOutcome.judge(
        report, task.object_id, task.poses[task.object_id], task.min_displacement
    )


class SimulatorPool(Protocol):
    """The transport of push validation: runs `PushTask` simulations and whole plans."""

    @property
    def parallel(self) -> int:
        """How many simulations run side by side (1: `PushValidation` sends one at a time)."""
        ...

    def resumable_steps(self, steps: Sequence[PlanStep], world: int = 0) -> int:
        """How many leading steps the simulator of the next `simulate` or `run` would resume."""
        ...

    def simulate(self, task: PushTask) -> PushOutcome:
        """Simulate one candidate and wait for its outcome."""
        ...

    def submit(self, task: PushTask) -> concurrent.futures.Future[PushOutcome]:
        """Start one candidate's simulation beside others; cancelling the future skips it."""
        ...

    def run(self, steps: Sequence[PlanStep], world: int = 0) -> SimulationReport:
        """Simulate a whole plan from a world's initial state, reporting every violation."""
        ...

    def close(self) -> None:
        """Release the simulators; pending simulations are dropped."""
        ...


class ProcessSimulatorPool:
    """`SimulatorPool` in this process, with worker processes for batches side by side.

    Args:
        factory: builds the nominal world's simulator: once for this process (on first use),
            and once per worker process that simulates it.
        workers: simulations side by side (>= 1; 1: no worker processes).
        worlds: builds the simulator of perturbed world k at index k - 1, the same way.
    """

    def __init__(
        self,
        factory: SimulatorFactory,
        workers: int = 1,
        worlds: Sequence[SimulatorFactory] = (),
    ) -> None:
        if workers < 1:
            msg = f'ProcessSimulatorPool.workers must be >= 1, got {workers}'
            raise ValueError(msg)
        self._factories = (factory, *worlds)
        self._workers = workers
        self._simulators: dict[int, ResumingSimulator] = {}
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None

    @property
    def parallel(self) -> int:
        """The number of worker processes a batch is spread over."""
        return self._workers

    def _local(self, world: int) -> ResumingSimulator:
        return _simulator_of(self._simulators, self._factories, world)

    def resumable_steps(self, steps: Sequence[PlanStep], world: int = 0) -> int:
        """See `SimulatorPool`: this process's simulator of the world answers."""
        return self._local(world).resumable_steps(steps)

    def simulate(self, task: PushTask) -> PushOutcome:
        """See `SimulatorPool`: simulated by this process's simulator of the task's world."""
        return evaluate(self._local(task.world), task)

    def submit(self, task: PushTask) -> concurrent.futures.Future[PushOutcome]:
        """See `SimulatorPool`: simulated by a worker process."""
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=self._workers,
                mp_context=multiprocessing.get_context('spawn'),
                initializer=_init_worker,
                initargs=(self._factories,),
            )
        return self._pool.submit(_simulate, task)

    def run(self, steps: Sequence[PlanStep], world: int = 0) -> SimulationReport:
        """See `SimulatorPool`: simulated by this process's simulator of the world."""
        return self._local(world).run(steps)

    def close(self) -> None:
        """Stop the workers: pending simulations are cancelled, running ones finish unwaited."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
        self._simulators = {}


def _simulator_of(
    built: dict[int, ResumingSimulator], factories: Sequence[SimulatorFactory], world: int
) -> ResumingSimulator:
    """The simulator of ``world`` among ``built``, built by its factory on first use."""
    if not 0 <= world < len(factories):
        msg = f'world {world} is not simulated here (worlds 0-{len(factories) - 1})'
        raise ValueError(msg)
    if world not in built:
        built[world] = factories[world]()
    return built[world]


_worker_factories: tuple[SimulatorFactory, ...] = ()
"""The world factories of this worker process (set by `_init_worker`)."""

_worker_simulators: dict[int, ResumingSimulator] = {}
"""The simulators this worker process built, by world."""


def _init_worker(factories: tuple[SimulatorFactory, ...]) -> None:
    global _worker_factories  # one set of simulators per worker process, by design
    _worker_factories = factories


def _simulate(task: PushTask) -> PushOutcome:
    if not _worker_factories:
        msg = 'pool worker used before its initializer ran'
        raise RuntimeError(msg)
    return evaluate(_simulator_of(_worker_simulators, _worker_factories, task.world), task)
