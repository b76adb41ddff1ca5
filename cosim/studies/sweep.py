"""`cosim sweep STUDY.yaml`: the cases of a study on Dask, streamed to ``OUT/sweep.csv``.

Two ways to run a case:

replay (open loop: no estimate feeds back into the plant)
    The estimators cannot change the plant's trajectory, so every distinct trajectory
    (the scenario without its estimators) is simulated once, with its seeded
    measurement noise, and every estimator configuration is replayed on all the
    trajectories it applies to in one batched array pass (``R`` runs x ``n`` filters).
cosim (closed loop, or when per-run timeseries are asked for)
    every case is a full co-simulation.

Both give the same numbers for an open-loop case (tests/test_sweep.py checks it bit for
bit). Tasks run on a Dask cluster: a ``LocalCluster`` with one single-threaded worker
process per core started by the command, or an existing scheduler (``--scheduler``).
Rows are appended to ``sweep.csv`` (or Parquet parts under ``sweep/``: :mod:`.ledger`) as
cases finish; a rerun skips the cases already there; a case that fails is a row with its
error. On the replay path a simulated trajectory waits in ``OUT/trajectories/`` until
its cases are replayed, so that a rerun after an interruption does not simulate it again.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import math
import os
import tempfile
import time as clock
import uuid
import zipfile
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..run import metrics as metrics_module
from ..run.estimators import build_estimators, close_estimators
from ..scenario import Document, ScenarioError, load_document, parse_key
from ..progress import Progress
from .ledger import PARTS_FOLDER, Ledger, PartsLedger, column_types, finished_cases, finished_parts, header, \
    results_format
from .study import Case, CaseSpace, Study, case_scenario, expand, load_study


class SweepError(Exception):
    """The sweep cannot run as asked; the message says why."""


class SweepBusy(SweepError):
    """Cases not run because another process is writing their folders; the others' rows kept."""

    def __init__(self, busy: int, cases: int):
        super().__init__(f"{busy} of {cases} cases not run: another process is writing their folders (the workers of "
                         "an earlier sweep still running, or a second sweep into the same --out); the other cases' "
                         "rows are kept, rerun once it has finished")
        self.busy = busy


class ClusterLost(KeyboardInterrupt):
    """The Dask scheduler went away under the sweep: an interruption like Ctrl-C (the finished
    cases stay in the ledger, a rerun resumes), not a failure of the cases it was running."""


# -- work done in the workers ---------------------------------------------------------

_BASES: dict[tuple, Document] = {}


def base_document(base_file: str) -> Document:
    """The study's base scenario, parsed once per process (a worker runs many cases of
    it); read again when the file changes. Cases copy it (:func:`case_document`)."""
    path = Path(base_file)
    try:
        stat = path.stat()
    except OSError:
        return load_document(path)  # its own error: file, what is wrong
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key not in _BASES:
        _BASES.clear()
        _BASES[key] = load_document(path)
    return _BASES[key]


def simulate_trajectory(base_file: str, values: dict, keep: list[str] | None = None) -> dict:
    """The plant trajectory of a case: every recorded column of a run without estimators
    (those named in ``keep`` only, when given: what the replays read)."""
    from ..run import Simulation
    from ..run.recorder import Recorder

    scenario, document = case_scenario(base_document(base_file), Case(0, values, ""))
    scenario = scenario.model_copy(update={"estimators": []})
    simulation = Simulation(scenario, document, [], progress=False)
    with tempfile.TemporaryDirectory() as folder:
        recorder = Recorder(Path(folder) / "raw", simulation.layout.columns)
        try:
            stop = simulation.execute(recorder)
        finally:
            simulation.close()
        table = recorder.close().load()
        columns = {name: table[:, i] for i, name in enumerate(simulation.layout.columns)}
    if stop is not None:
        raise RuntimeError(stop.message)
    return columns if keep is None else {name: columns[name] for name in keep if name in columns}


def cached_trajectory(cache: str, base_file: str, values: dict, keep: list[str] | None = None) -> dict:
    """:func:`simulate_trajectory`, kept in the file ``cache`` (in the sweep's folder) until its
    cases are replayed, so that a sweep interrupted before then does not simulate it again.

    The file is read back when present: ``.npy`` holds the arrays' bytes, so the replays see
    the same bits. Otherwise the trajectory is simulated and written to a temporary name, then
    renamed (a kill leaves no half-written file). A worker that does not see the cache's folder
    (a cluster without a shared filesystem) simulates and keeps nothing."""
    path = Path(cache)
    try:
        with np.load(path, allow_pickle=False) as data:
            return dict(zip(data["names"].tolist(), data["values"]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        pass  # not written yet, or unreadable (then simulated again and rewritten)
    columns = simulate_trajectory(base_file, values, keep)
    if columns and path.parent.is_dir():
        temporary = path.with_name(f"{path.name}.{uuid.uuid4().hex}{PARTIAL_SUFFIX}")
        with open(temporary, "wb") as handle:
            np.savez(handle, names=np.array(list(columns)), values=np.stack(list(columns.values())))
        os.replace(temporary, path)
    return columns


@functools.cache
def _estimator_adapter():
    """The validator of one estimator spec, built once per process (a worker replays many)."""
    from pydantic import TypeAdapter

    from ..scenario.schema import Estimator

    return TypeAdapter(Estimator)


def replay_estimator(spec_json: str, step: float, T2N: float, base_dir: str, trajectories: list[dict],
                     truth: dict[str, np.ndarray] | None = None) -> list[dict]:
    """One estimator configuration replayed on ``R`` trajectories at once; Eq. (15) per run
    (``truth``: the trajectories' true values stacked, :func:`stacked_truth`, when the caller
    has them already)."""
    spec = _estimator_adapter().validate_python(json.loads(spec_json), context={"T2N": T2N})
    estimator = spec.build(step, Path(base_dir))
    u = np.stack([_seen(t, spec.inputs.u) for t in trajectories], axis=1)
    y = np.stack([_seen(t, spec.inputs.y) for t in trajectories], axis=1)
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            result = estimator.run(u, y)
    finally:
        estimator.close()
    truth = stacked_truth(trajectories) if truth is None else truth
    return metrics_module.batch_mean_absolute_errors(truth, estimator.trajectory_columns(result), estimator.labels, T2N)


def stacked_truth(trajectories: list[dict]) -> dict[str, np.ndarray]:
    """The true values Eq. (15) compares with, ``(R, N)`` per variable."""
    return {v: np.stack([np.asarray(t[v], dtype=float) for t in trajectories]) for v in metrics_module.VARIABLES}


def replay_estimators(spec_jsons: list[str], step: float, T2N: float, base_dir: str,
                      trajectories: list[dict]) -> list[list[tuple[bool, dict | str]]]:
    """Several estimator configurations replayed one after another on the same ``R``
    trajectories, in one task: a study of thousands of settings pays the scheduler once per
    group, not per setting. Per configuration, per run ``(True, Eq. (15))`` or ``(False, the
    error's message)``. A batch in which a filter fails is replayed again run by run, so that
    each case gets its own verdict rather than its batch's (the runs of a batch are
    independent: those that complete give the numbers they give in the batch)."""
    truth = stacked_truth(trajectories)
    return [_replay_runs(spec_json, step, T2N, base_dir, trajectories, truth) for spec_json in spec_jsons]


def _replay_runs(spec_json: str, step: float, T2N: float, base_dir: str, trajectories: list[dict],
                 truth: dict[str, np.ndarray] | None) -> list[tuple[bool, dict | str]]:
    try:
        return [(True, absolute) for absolute in replay_estimator(spec_json, step, T2N, base_dir, trajectories, truth)]
    except Exception as exc:  # what the estimator raised (a diverged filter, a setting it refuses)
        if len(trajectories) == 1:
            return [(False, str(exc))]
    return [_replay_runs(spec_json, step, T2N, base_dir, [trajectory], None)[0] for trajectory in trajectories]


def replayed_columns(specs) -> list[str]:
    """The trajectory columns replays of these estimator specs read: their inputs (and the
    noisy copies they see) and the truth they are scored against (Eq. 15)."""
    return sorted({*metrics_module.VARIABLES, *(name for spec in specs for signal in (spec.inputs.u, spec.inputs.y)
                                                for name in (signal, f"{signal}_measured"))})


def _seen(trajectory: dict, name: str) -> np.ndarray:
    """What an estimator sees of a signal: its noisy copy when the scenario adds noise."""
    return trajectory.get(f"{name}_measured", trajectory[name])


def cosimulate_case(base_file: str, values: dict, timeseries: str | None) -> dict:
    """A full co-simulation of one case; returns Eq. (15) for every label."""
    from ..run import run_loaded

    scenario, document = case_scenario(base_document(base_file), Case(0, values, ""))
    with tempfile.TemporaryDirectory() as folder:
        out = Path(timeseries) if timeseries else Path(folder)
        if not timeseries:
            scenario = scenario.model_copy(update={"outputs": scenario.outputs.model_copy(update={"formats": [], "figures": False})})
        result = run_loaded(scenario, document, out=out, progress=False, figures=None if timeseries else False)
    if result.stop is not None and result.stop.interrupted:
        raise KeyboardInterrupt  # Ctrl-C or SIGTERM stops the sweep, not only this case
    if not result.complete:
        raise RuntimeError(result.stop.message)
    return result.absolute


# -- planning --------------------------------------------------------------------------

# The roots of the keys that leave a case's plant trajectory as it is (the trajectory is the
# scenario without them, trajectory_key): cases that differ only there share one trajectory.
SETTING_ROOTS = frozenset({"name", "description", "estimators", "outputs"})
# The roots of the keys that decide the ledger's columns (the estimators' labels) and whether
# an estimate feeds back into the plant (then every case is a co-simulation).
DECIDING_ROOTS = SETTING_ROOTS | {"connections"}


# The estimator settings a sweep remembers as built (their labels, or the error): a study of
# more distinct settings builds one again when it comes back (a few ms), its memory bounded.
BUILT_SETTINGS = 65_536


def key_root(key: str | None):
    """The first part of a scenario key (``estimators`` for ``estimators[0].filter.R``)."""
    try:
        return parse_key(key)[0] if key else None
    except ValueError:
        return None


@dataclass(frozen=True)
class _Refused:
    """A setting whose estimators could not be built: the error, to raise again for every case of it."""

    file: str | None
    key: str | None
    line: int | None
    message: str


@dataclass
class Plan:
    """What a sweep knows before its first case runs, made without making every case.

    The estimators' labels (the ledger's columns), whether the loop is open and the columns
    the replays read depend only on the keys under :data:`DECIDING_ROOTS`: they come from one
    valid case per combination of the values of the axes that set them (the first valid case
    of each combination; a combination refused at one of those keys is refused in all its
    cases), and so do a case's mean samples and filters, for the work estimate. Every other
    case is validated when its turn comes (:meth:`scenario`), its estimators built once per
    distinct setting (the last :data:`BUILT_SETTINGS` remembered)."""

    space: CaseSpace
    base: Document
    deciding: list[str]  # the axes under DECIDING_ROOTS
    trajectory_axes: list[str]  # the others: the axes that change a plant trajectory
    labels: list[str] = field(default_factory=list)
    open_loop: bool = True
    keep: list[str] = field(default_factory=list)  # the trajectory columns the replays read (replayed_columns)
    samples: float = 0.0  # a valid case's samples, the mean over the combinations
    filters: float = 0.0  # its filters (every estimator's members), the same
    _built: dict = field(default_factory=dict)  # digest of (step, T2N, estimators) -> labels or error
    _interned: dict = field(default_factory=dict)  # one tuple per distinct list of labels
    _explicit: list[int] | None = None  # the trajectory number of each explicit case, past the product's

    def scenario(self, case: Case):
        """The case's validated scenario, its estimators built (each checks its own settings)
        once per distinct setting; a case that cannot run raises :class:`ScenarioError`, and
        so does one whose estimators' labels are not among the ledger's columns (possible only
        where a combination's first cases were refused at a deciding key that another axis
        makes valid: its numbers would have nowhere to go)."""
        scenario, labels = self._checked(case)
        missing = [label for label in labels if label not in self.labels]
        if missing:
            raise ScenarioError(self.base.file, None, None, f"the estimators {', '.join(missing)} are not among the "
                                "sweep's columns (no case of their settings was valid when the sweep was planned): "
                                "run this case in a study of its own")
        return scenario

    def _checked(self, case: Case):
        scenario, document = case_scenario(self.base, case)
        digest = hashlib.sha256(json.dumps([scenario.step, scenario.T2N, [spec.model_dump_json() for spec in
                                                                          scenario.estimators]]).encode()).digest()
        if digest not in self._built:  # built to check them, then closed
            if len(self._built) >= BUILT_SETTINGS:
                self._built.clear()
            try:
                estimators = build_estimators(scenario, document)
            except ScenarioError as exc:
                self._built[digest] = _Refused(exc.file, exc.key, exc.line, exc.message)
            else:
                close_estimators(estimators)
                labels = tuple(label for estimator in estimators for label in estimator.labels)
                self._built[digest] = self._interned.setdefault(labels, labels)
        outcome = self._built[digest]
        if isinstance(outcome, _Refused):
            raise ScenarioError(outcome.file, outcome.key, outcome.line, outcome.message)
        return scenario, outcome

    def survey(self) -> None:
        """Find the labels, the loop, the replays' columns and the mean case: for each
        combination, its cases in order until one is valid or one is refused at a deciding key."""
        def candidates():
            for number in range(self.space.combinations(self.deciding) if self.space.product else 0):
                yield self.space.matching(self.deciding, number)
            explicit = {}
            for index in range(self.space.product, len(self.space)):
                values = self.space.values(index)
                combination = _canonical({k: v for k, v in values.items() if key_root(k) in DECIDING_ROOTS})
                explicit.setdefault(combination, []).append(index)
            yield from explicit.values()

        first_with: dict[tuple, int] = {}  # each distinct list of labels: the first case that has it
        reads, found, samples, filters = set(), 0, 0, 0
        for indices in candidates():
            for index in indices:
                try:
                    scenario, labels = self._checked(self.space[index])
                except ScenarioError as exc:
                    if key_root(exc.key) in DECIDING_ROOTS:
                        break
                    continue
                first_with[labels] = min(index, first_with.get(labels, index))
                self.open_loop = self.open_loop and not scenario.connections
                reads.update(replayed_columns(scenario.estimators))
                found, samples = found + 1, samples + scenario.samples
                filters += sum(spec.members for spec in scenario.estimators)
                break
        for labels in sorted(first_with, key=first_with.get):  # in case order
            self.labels += [label for label in labels if label not in self.labels]
        self.keep = sorted(reads)
        self.samples, self.filters = (samples / found, filters / found) if found else (0.0, 0.0)

    def trajectories(self, indices: np.ndarray) -> np.ndarray:
        """A number per case naming its plant trajectory: cases with the same values on the
        :attr:`trajectory_axes` share it (the product's cases: those values' mixed-radix
        number; an explicit case: after them, one number per distinct set of such values)."""
        numbers = self.space.digits(np.minimum(indices, max(self.space.product - 1, 0)), self.trajectory_axes)
        explicit = np.flatnonzero(indices >= self.space.product)
        if len(explicit):
            if self._explicit is None:
                first = self.space.combinations(self.trajectory_axes) if self.space.product else 0
                seen: dict[str, int] = {}
                self._explicit = [first + seen.setdefault(_canonical({
                    k: v for k, v in case.items() if key_root(k) not in SETTING_ROOTS}), len(seen))
                    for case in self.space.explicit]
            numbers[explicit] = [self._explicit[int(indices[i]) - self.space.product] for i in explicit]
        return numbers


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def plan(study: Study, document: Document) -> tuple[Path, Plan]:
    base_file = Path(document.file).resolve().parent / study.base
    space = expand(study)
    todo = Plan(space, load_document(base_file),
                deciding=[key for key in space.keys if key_root(key) in DECIDING_ROOTS],
                trajectory_axes=[key for key in space.keys if key_root(key) not in SETTING_ROOTS])
    todo.survey()
    return base_file, todo


def trajectory_key(scenario) -> str:
    data = scenario.model_dump(mode="json", by_alias=True)
    for key in SETTING_ROOTS:
        data.pop(key, None)
    return json.dumps(data, sort_keys=True)


# -- execution -------------------------------------------------------------------------


@dataclass
class SweepResult:
    folder: Path
    results: Path  # sweep.csv, or the sweep/ folder of Parquet parts
    total: int
    skipped: int
    executed: int
    failed: int
    path: str
    wall_time: float
    detail: str


class _Serial:
    """Runs tasks in this process, in submission order (``--workers 0``)."""

    def submit(self, function, *args, **_):
        return _Done(function, args)

    def argument(self, future):
        """What a later task is given for ``future``'s result: here the result itself."""
        return future.result()

    def failure(self, future) -> BaseException | None:
        """The exception ``future``'s task raised, or None."""
        try:
            future.result()
        except Exception as exc:
            return exc
        return None

    def result(self, future):
        """``future``'s result; the exception its task raised, raised here."""
        return future.result()

    def as_completed(self, futures):
        return iter(futures)

    def stream(self, tasks, window: int):
        """``(tag, future)`` per task of ``tasks`` (``(tag, function, args)``), as they complete;
        here one after another, each made when the last is done."""
        for tag, function, args in tasks:
            yield tag, _Done(function, args)

    def workers(self) -> int:
        return 1

    def check(self, future) -> None:
        """Nothing to lose: the tasks run here."""

    def close(self):
        pass


class _Done:
    """A task of :class:`_Serial`, run when its result is first asked for, then kept."""

    def __init__(self, function, args):
        self.function, self.args = function, args
        self._outcome = None

    def result(self):
        if self._outcome is None:
            try:
                self._outcome = (True, self.function(*self.args))
            except Exception as exc:
                self._outcome = (False, exc)
        ok, value = self._outcome
        if not ok:
            raise value
        return value


class _Dask:
    """A Dask client (and the local cluster it started, if any) with the pool interface."""

    def __init__(self, client, cluster=None, where: str = "the local cluster", quiet: bool = False):
        self.client, self.cluster, self.where = client, cluster, where
        # quiet: a lost scheduler is said once, as an interruption (ClusterLost), not by the
        # client's reconnection attempts logged with their tracebacks (until close)
        # (Dask configures some of its loggers, distributed.client among them, each with a level of its own)
        self._levels = {}
        if quiet:
            for name in ["distributed", *(n for n in logging.root.manager.loggerDict if n.startswith("distributed."))]:
                logger = logging.getLogger(name)
                self._levels[logger] = logger.level
                logger.setLevel(logging.CRITICAL)

    def submit(self, function, *args, **kwargs):
        return self.client.submit(function, *args, **kwargs)

    def argument(self, future):
        """The future itself: a task given it reads the result where it lies, on a worker,
        instead of the result travelling to this process and back."""
        return future

    def failure(self, future) -> BaseException | None:
        return future.exception() if future.status == "error" else None

    def result(self, future):
        """``future``'s result, fetched from the worker holding it; the exception its task
        raised, raised here. A task that finished but whose result cannot be fetched (the
        connection reset as the scheduler or that worker goes away) is the cluster lost, an
        interruption, not a failure of the case: a rerun runs it again."""
        if future.status != "finished":
            return future.result()
        try:
            return future.result()
        except Exception as exc:
            raise ClusterLost(f"(the connection to the Dask cluster was lost: {self.where}, {type(exc).__name__} "
                              "fetching a finished case); the finished cases are kept, run the same command again "
                              "to resume") from exc

    def as_completed(self, futures):
        from dask.distributed import as_completed

        return as_completed(futures, loop=self.client.loop)

    def stream(self, tasks, window: int):
        """``(tag, future)`` per task of ``tasks`` (``(tag, function, args)``), as they complete,
        with at most ``window`` submitted and not yet handed back: a study of 10⁶ cases holds
        ``window`` futures, not 10⁶, and each task is made (its case validated) only when a
        place frees up."""
        from dask.distributed import as_completed

        tasks, tags = iter(tasks), {}
        running = as_completed(loop=self.client.loop)

        def submit_next() -> None:
            for tag, function, args in tasks:
                future = self.client.submit(function, *args, pure=False)
                tags[future] = tag
                running.add(future)
                return

        for _ in range(window):
            submit_next()
        for future in running:
            yield tags.pop(future), future
            submit_next()

    def workers(self) -> int:
        """The threads of the cluster's workers now (a cluster of one's own may still be
        growing); 0 where the scheduler does not answer: the loss then shows in the futures."""
        try:
            return sum(self.client.nthreads().values())
        except (OSError, TimeoutError):
            return 0

    def check(self, future) -> None:
        """Raise :class:`ClusterLost` where ``future`` ended because the scheduler went away: the
        sweep cancels none of its futures, so a cancelled one is Dask's "scheduler-connection-lost"."""
        if future.status == "cancelled":
            raise ClusterLost(f"(the Dask scheduler was lost: {self.where}); the finished cases are kept, "
                              "run the same command again to resume")

    def close(self):
        try:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            for logger, level in self._levels.items():
                logger.setLevel(level)


# Without --workers, a study whose work is estimated below a local cluster's start-up
# (about 1.5 s here for 2 worker processes) runs in this process: parallel it would only
# finish later. The estimate counts the co-simulated samples at a conservative 20 µs each
# (test4's master loop with its MNEKF takes 15 µs per sample on this machine).
SECONDS_PER_SAMPLE = 20e-6
# A replay costs about 0.25 µs per filter and sample in the native kernel (the documentation's
# "replay x64" column), more with the numpy reference: 0.4 µs is the conservative estimate.
SECONDS_PER_REPLAYED_FILTER_SAMPLE = 0.4e-6
CLUSTER_START_S = 2.0
# Replays of one chunk of trajectories (up to 64 runs) go to a task together, up to this many
# settings: each task's result lists every run's metrics, and a task of more settings gains
# little once it is long (below).
SETTINGS_PER_TASK = 8
# A replay task is made long enough that Dask's cost per task is a small share: the scheduler's
# is up to about 1 ms a task (Dask's best practices aim at tasks of 100 ms), and the claims map
# measured about 12 ms of client and scheduler CPU a task (13 CPU-s over 1,104 tasks, each
# depending on up to 64 trajectories; docs, "Benchmarks"). 1 s of estimated work (at the
# conservative SECONDS_PER_REPLAYED_FILTER_SAMPLE, 0.6 s at the kernel's measured speed) keeps
# that near 2 %.
MIN_TASK_SECONDS = 1.0
# ... and short enough that a wave's replays make this many tasks for each worker of the
# cluster (counted when the wave is submitted: a cluster that grows gets smaller tasks), so that
# the workers share them evenly and a worker lost costs the others little.
TASKS_PER_WORKER = 4


def _pool(scheduler: str | None, workers: int | None, work_seconds: float = math.inf):
    if scheduler is None and (workers == 0 or workers is None and work_seconds < CLUSTER_START_S):
        why = "" if workers == 0 else f": about {work_seconds:.1f} s of work, less than starting a cluster"
        return _Serial(), f"serial (in this process){why}"
    from dask.distributed import Client, LocalCluster

    if scheduler:
        scheduler = scheduler_address(scheduler)
        try:
            client = Client(scheduler, set_as_default=False, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc})") from None
        return _Dask(client, where=scheduler, quiet=True), f"Dask scheduler {scheduler}"
    import dask

    count = worker_count(workers)
    # CRITICAL: at shutdown a worker's last heartbeat may find the scheduler gone and log the
    # closed connection with a traceback; a task's failure still reaches us through its future.
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
    return _Dask(Client(cluster, set_as_default=False), cluster), f"Dask LocalCluster, {count} worker processes"


# A worker process of the local cluster holds the interpreter, numpy, fmpy, Dask and a
# case's FMU and arrays: a peak of 180 MiB on the extended sweep (docs, "Benchmarks");
# 256 MiB each keeps room for the scheduler and the machine's own work.
MEMORY_PER_WORKER = 256 * 2**20
WORKERS_PER_CORE = 4  # a case is CPU-bound: more processes than this per core only wait


# Dask starts its workers with MALLOC_TRIM_THRESHOLD_ set, which fixes glibc's mmap threshold
# at 128 KiB: every replay's trajectory arrays (tens of MB) were then mapped, faulted in and
# unmapped again task after task, 22 of the claims map's 98 worker CPU-seconds
# (tests/benchmarks/bench_sweep.py --cpu). Without it glibc keeps the freed blocks for the next
# task; the workers peak at 200 MiB on the claims map. None unsets it (a configuration merges
# with Dask's defaults: a key left out keeps its default); the docs give the same for a cluster
# of one's own ("Studies", on a cluster).
WORKER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def worker_count(requested: int | None) -> int:
    """The local cluster's worker processes: one per core by default; a request above what
    the machine can hold (its cores, its available memory) is capped, with a warning."""
    import warnings

    cores = os.cpu_count() or 1
    if not requested:
        return cores
    try:
        available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not on every platform
        available = MEMORY_PER_WORKER * WORKERS_PER_CORE * cores
    limit = max(1, min(WORKERS_PER_CORE * cores, available // MEMORY_PER_WORKER))
    if requested > limit:
        warnings.warn(f"--workers {requested}: capped at {limit} (this machine has {cores} cores and "
                      f"{available / 2**30:.1f} GiB available, about {MEMORY_PER_WORKER >> 20} MiB per worker)",
                      stacklevel=2)
        return limit
    return requested


def scheduler_address(scheduler: str) -> str:
    """The address of ``--scheduler``: an address Dask can parse (``tcp://host:port`` or
    ``host:port``), or the scheduler file ``dask scheduler --scheduler-file`` wrote (its
    ``address``: on a shared filesystem, what a batch job's workers and the client meet by).
    Said at once: a Client given a bad address fails only after its timeout, with a traceback
    at exit."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    path = Path(scheduler).expanduser()
    if path.is_file():
        try:
            address = json.loads(path.read_text())["address"]
        except (OSError, UnicodeDecodeError, ValueError, TypeError, KeyError) as exc:
            raise SweepError(f"--scheduler {scheduler}: expected a scheduler file as dask scheduler --scheduler-file "
                             f"writes it, with its address ({type(exc).__name__}: {exc})") from None
        if not isinstance(address, str):
            raise SweepError(f"--scheduler {scheduler}: expected the scheduler's address in the file, got {address!r}")
        return scheduler_address(address)
    try:
        protocol, location = parse_address(scheduler)
        if protocol in ("tcp", "tls"):
            parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise SweepError(f"--scheduler {scheduler}: expected a Dask scheduler address such as "
                         f"tcp://127.0.0.1:8786, or the file dask scheduler --scheduler-file wrote ({exc})") from None
    return scheduler


def run_sweep(study_path: str | Path, out: str | Path | None = None, scheduler: str | None = None,
              workers: int | None = None, limit: int | None = None, progress: bool | None = None) -> SweepResult:
    study, document = load_study(study_path)
    base_file, todo = plan(study, document)
    folder = Path(out) if out else Path(study.outputs.folder or Path("results") / study.name)
    folder.mkdir(parents=True, exist_ok=True)
    columns = header(study, todo.labels)
    try:
        form, form_note = results_format(study.outputs.results, len(todo.space), folder)
    except ValueError as exc:
        raise SweepError(f"{study_path}: {exc}") from None
    results = folder / (PARTS_FOLDER if form == "parquet" else "sweep.csv")
    finished, ledger_note = (finished_parts if form == "parquet" else finished_cases)(results, columns)
    ledger_note = "; ".join(filter(None, [form_note, ledger_note]))
    not_done = np.flatnonzero(~todo.space.done(*finished))
    pending = not_done if limit is None else not_done[:limit]
    use_replay = todo.open_loop and not study.outputs.timeseries
    started = clock.perf_counter()
    pool, where = (None, "") if not len(pending) else _pool(scheduler, workers, _work_seconds(todo, pending, use_replay))
    detail = ""
    try:
        # progress None: on a terminal one line kept up to date, else a line every few seconds
        meter = Progress(len(pending), study.name, progress)
        ledger = PartsLedger(results, columns, column_types(columns, _axis_values(todo.space), todo.labels),
                             meter) if form == "parquet" else Ledger(results, columns, meter)
    except BaseException:
        if pool is not None:
            pool.close()
        raise
    try:
        if len(pending) and use_replay:
            later = todo.trajectories(not_done[len(pending):])  # left for a rerun by --limit
            cache = TrajectoryCache(folder / TRAJECTORY_FOLDER, set(np.intersect1d(later, todo.trajectories(pending))
                                                                    .tolist()))
            detail = _replay_path(pool, base_file, todo, pending, ledger.emit, cache)
            cache.close()  # reached only when every wave is replayed: an interrupted sweep keeps its files
        elif len(pending):
            detail = _cosim_path(pool, base_file, todo, pending, folder if study.outputs.timeseries else None,
                                 ledger.emit)
    finally:
        if pool is not None:
            pool.close()
        ledger.close()
    wall = clock.perf_counter() - started
    path = "replay" if use_replay else "cosim"
    already = len(todo.space) - len(not_done)
    result = SweepResult(folder, results, len(todo.space), already, len(pending), ledger.failed, path, wall,
                         "; ".join(filter(None, [ledger_note, where, detail])))
    (folder / "sweep.json").write_text(json.dumps({
        "study": study.name, "base": str(base_file), "results": results.name + ("/" if form == "parquet" else ""),
        "cases": len(todo.space), "executed": len(pending),
        "already_done": already, "failed": ledger.failed, "path": path, "how": result.detail, "wall_time_s": wall},
        indent=2) + "\n")
    return result


def _axis_values(space: CaseSpace) -> dict[str, list]:
    """Every value each axis (or explicit case's key) takes, for the Parquet columns' types."""
    values = {key: list(axis) for key, axis in zip(space.keys, space.axis_values)}
    for case in space.explicit:
        for key, value in case.items():
            values.setdefault(key, []).append(value)
    return values


def _work_seconds(todo: Plan, pending: np.ndarray, use_replay: bool) -> float:
    """The estimated seconds of work of the pending cases, each the mean case of the study
    (:class:`Plan`): the co-simulated samples, and on the replay path the distinct
    trajectories plus every filter's replayed samples."""
    samples = len(pending) * todo.samples
    if not use_replay:
        return samples * SECONDS_PER_SAMPLE
    trajectories = len(np.unique(todo.trajectories(pending)))
    return trajectories * todo.samples * SECONDS_PER_SAMPLE + \
        samples * todo.filters * SECONDS_PER_REPLAYED_FILTER_SAMPLE


# The replay path goes in waves of up to this many distinct trajectories and WAVE_CASES cases
# (a trajectory with more cases is replayed over several waves): a wave's replays run (and its
# rows are written) while the next wave is simulated, so that an interrupted sweep keeps the
# rows of every finished wave and at most two waves wait in memory (a 6 s trajectory is about
# 0.5 MiB). 64 is the replay's batch of runs (:func:`_replay_tasks`); 4096 cases, 64 settings
# on each of 64 trajectories.
WAVE_TRAJECTORIES = 64
WAVE_CASES = 4096
# On a cluster of more than WAVE_TRAJECTORIES / 2 workers a wave holds this many trajectories
# for each worker (and WAVE_CASES / WAVE_TRAJECTORIES cases for each of those), so that its
# simulations alone keep every worker busy; at most MAX_WAVE_TRAJECTORIES (512 workers' worth:
# a wave's cases are validated and held by the client, about 1 KB each).
WAVE_TRAJECTORIES_PER_WORKER = 2
MAX_WAVE_TRAJECTORIES = 1024


def wave_bounds(workers: int) -> tuple[int, int]:
    """The trajectories and the cases of a wave on a cluster of ``workers`` (threads)."""
    trajectories = min(MAX_WAVE_TRAJECTORIES, max(WAVE_TRAJECTORIES, WAVE_TRAJECTORIES_PER_WORKER * workers))
    return trajectories, WAVE_CASES * trajectories // WAVE_TRAJECTORIES


# The co-simulation path keeps at most this many cases submitted to the cluster and not yet
# written (what the client holds of them: a future and its case), enough to keep hundreds of
# workers busy.
COSIM_WINDOW = 1024


# The folder of the sweep's folder where trajectories wait for their replays (TrajectoryCache),
# and the suffix of a file being written there.
TRAJECTORY_FOLDER = "trajectories"
PARTIAL_SUFFIX = ".partial"


class TrajectoryCache:
    """The files of :func:`cached_trajectory` in ``folder``: one per trajectory (named by a
    hash of its :func:`trajectory_key` and the columns kept), written by the task that
    simulated it and removed once its last cases are replayed, unless cases left for a rerun
    (``--limit``) use it (``kept``: their :meth:`Plan.trajectories` numbers)."""

    def __init__(self, folder: Path, kept: set[int]):
        self.folder, self.kept = folder, kept
        folder.mkdir(exist_ok=True)
        self.read_back = 0

    def path(self, key: str, keep: list[str]) -> Path:
        digest = hashlib.sha256(json.dumps([key, keep]).encode()).hexdigest()[:32]
        return self.folder / f"{digest}.npz"

    def claim(self, key: str, keep: list[str]) -> str:
        """The file of trajectory ``key`` for a simulation task; counts it if already there."""
        path = self.path(key, keep)
        self.read_back += path.is_file()
        return str(path)

    def release(self, number: int, key: str, keep: list[str]) -> None:
        """The replays of trajectory ``number`` (``key``) are done: its file goes, unless kept for later."""
        if number not in self.kept:
            self.path(key, keep).unlink(missing_ok=True)

    def close(self) -> None:
        """Every wave replayed: what tasks lost mid-write left goes too, and the folder once
        empty (a file the project did not write keeps it)."""
        for leftover in self.folder.glob(f"*.npz.*{PARTIAL_SUFFIX}"):
            leftover.unlink(missing_ok=True)
        try:
            self.folder.rmdir()
        except OSError:
            pass  # trajectories kept for a rerun, or files of someone else's


@dataclass
class _Piece:
    """Some of one trajectory's cases, replayed in one wave: per valid case, the batch key of
    each of its estimators (:meth:`validate`); the trajectory's :func:`trajectory_key` (None
    while none of them is valid); ``last`` when no later wave has cases of it."""

    number: int
    unchecked: deque[int]  # the indices of the cases not validated yet, in order
    last: bool
    key: str | None = None
    cases: list[tuple[Case, list[tuple]]] = field(default_factory=list)

    def validate(self, todo: Plan, emit, strings: dict, until_valid: bool = False) -> None:
        """Validate the cases not yet validated, or only up to the first valid one (what the
        trajectory's simulation needs); those that cannot run are rows with their error. Each
        valid case's estimators are keyed for the replay batches (runs of one batch must have
        the same length: the samples are part of the key; its members too, for the task's work
        estimate); ``strings`` interns the settings' JSON."""
        while self.unchecked and not (until_valid and self.cases):
            case = todo.space[self.unchecked.popleft()]
            try:
                scenario = todo.scenario(case)
            except ScenarioError as exc:
                emit(case, "error", "-", str(exc))
                continue
            self.key = trajectory_key(scenario) if self.key is None else self.key
            keys = []
            for spec in scenario.estimators:
                spec_json = json.dumps(spec.model_dump(mode="json", by_alias=True), sort_keys=True)
                keys.append((strings.setdefault(spec_json, spec_json), scenario.step, scenario.T2N, scenario.samples,
                             spec.members))
            self.cases.append((case, keys))


def _waves(numbers: np.ndarray, pending: np.ndarray, bounds: tuple[int, int]):
    """The pending cases cut into waves of up to ``bounds`` = (trajectories, cases): lists of
    :class:`_Piece`, the trajectories in the order of their first case, each one's cases in
    order (a trajectory of more cases over several waves)."""
    most_trajectories, most_cases = bounds
    if not len(pending):
        return
    unique, first, inverse = np.unique(numbers, return_index=True, return_inverse=True)
    rank = np.empty(len(unique), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(unique))
    order = np.argsort(rank[inverse.ravel()], kind="stable")
    ordered_numbers, ordered = numbers[order], pending[order]
    starts = np.flatnonzero(np.r_[True, ordered_numbers[1:] != ordered_numbers[:-1]])
    ends = np.r_[starts[1:], len(ordered)]
    wave, size = [], 0
    for start, end in zip(starts.tolist(), ends.tolist()):
        for piece in range(start, end, most_cases):
            stop = min(piece + most_cases, end)
            if wave and (len(wave) == most_trajectories or size + stop - piece > most_cases):
                yield wave
                wave, size = [], 0
            wave.append(_Piece(int(ordered_numbers[start]), deque(ordered[piece:stop].tolist()), stop == end))
            size += stop - piece
    yield wave


def _replay_path(pool, base_file: Path, todo: Plan, pending: np.ndarray, emit, cache: TrajectoryCache) -> str:
    """Simulate each distinct trajectory once, then replay every estimator on all of its
    trajectories in batches of up to 64 runs (several settings on the same trajectories to a
    task, :func:`_replay_tasks`); a case is emitted when all its estimators are in. The cases
    go in waves (:func:`_waves`, larger on a large cluster: :func:`wave_bounds`, the workers
    counted at the start): a wave's replays are queued, then the next wave's
    simulations behind them, and its cases validated here while the workers run. Each
    trajectory waits in ``cache`` until its last cases are replayed, so that a rerun after an
    interruption reads it back instead of simulating it again."""
    keep = todo.keep
    trajectories: dict[int, tuple[str, object]] = {}  # number -> (key, the replays' argument, or the plant's error)
    waves = _waves(todo.trajectories(pending), pending, wave_bounds(pool.workers()))
    counts = [0, 0, 0, 0]  # trajectories simulated, estimator runs, batched passes, tasks

    def start(wave: list[_Piece]) -> tuple[list[_Piece], dict]:
        """Submit the simulations a wave needs (each after its first valid case), then
        validate its other cases while they run (the settings' JSON interned for the wave)."""
        futures, strings = {}, {}
        for piece in wave:
            if piece.number in trajectories:  # simulated for an earlier wave
                continue
            piece.validate(todo, emit, strings, until_valid=True)
            if piece.key is not None:
                trajectories[piece.number] = (piece.key, None)
                futures[pool.submit(cached_trajectory, cache.claim(piece.key, keep), str(base_file),
                                    piece.cases[0][0].values, keep, pure=False)] = piece.number
        for piece in wave:
            piece.validate(todo, emit, strings)
        return wave, futures

    following = start(next(waves, []))
    while following[0]:
        pieces, futures = following
        for future in pool.as_completed(list(futures)):
            pool.check(future)
            number = futures[future]
            error = pool.failure(future)
            trajectories[number] = (trajectories[number][0], pool.argument(future) if error is None else error)
            counts[0] += error is None
        for piece in pieces:  # a plant that failed: its cases are rows with the error
            failure = trajectories.get(piece.number, (None, None))[1]
            if isinstance(failure, BaseException):
                for case, _ in piece.cases:
                    emit(case, "error", "replay", f"plant: {failure}")
        replays = _Replays.submit(pool, base_file, [p for p in pieces if p.cases and not isinstance(
            trajectories[p.number][1], BaseException)], trajectories, emit)
        following = start(next(waves, []))
        counts[1:] = [a + b for a, b in zip(counts[1:], replays.collect(pool, emit))]
        for piece in pieces:
            if piece.last and piece.number in trajectories:
                key, _ = trajectories.pop(piece.number)
                cache.release(piece.number, key, keep)
    read_back = f" ({cache.read_back} read back from an earlier run)" if cache.read_back else ""
    return (f"replay path: {counts[0]} plant trajectories simulated once{read_back}, {counts[1]} estimator runs "
            f"replayed in {counts[2]} batched passes ({counts[3]} tasks)")


@dataclass
class _Replays:
    """The replay tasks of one wave, submitted, and what their cases wait for."""

    submitted: dict  # future -> the chunks of cases of its settings
    outstanding: dict[int, int]  # case index -> estimators not yet in
    results: dict[int, dict]  # case index -> Eq. (15) of the estimators in
    runs: int

    @classmethod
    def submit(cls, pool, base_file: Path, pieces: list[_Piece], trajectories: dict, emit) -> _Replays:
        batches: dict[tuple, list[tuple[int, Case]]] = {}
        outstanding, results = {}, {}
        for piece in pieces:
            for case, keys in piece.cases:
                if not keys:
                    emit(case, "ok", "replay", "", {})
                    continue
                outstanding[case.index], results[case.index] = len(keys), {}
                for key in keys:
                    batches.setdefault(key, []).append((piece.number, case))
        submitted = {}
        for (step, T2N, numbers), group in _replay_tasks(batches, pool.workers()):
            data = [trajectories[number][1] for number in numbers]
            submitted[pool.submit(replay_estimators, [spec_json for spec_json, _ in group], step, T2N,
                                  str(base_file.parent), data, pure=False, priority=1)] = [chunk for _, chunk in group]
        return cls(submitted, outstanding, results, sum(len(m) for m in batches.values()))

    def collect(self, pool, emit) -> tuple[int, int, int]:
        """Emit each case as its estimators come in; returns (estimator runs, batched passes, tasks)."""
        for future in pool.as_completed(list(self.submitted)):
            pool.check(future)
            chunks = self.submitted[future]
            try:
                per_setting = pool.result(future)
            except Exception as exc:  # the task itself failed (a worker lost): every case of its batches
                for case in (case for chunk in chunks for case in chunk):
                    self._failed(case, str(exc), emit)
                continue
            for chunk, per_run in zip(chunks, per_setting):
                for case, (ok, value) in zip(chunk, per_run):
                    if not ok:
                        self._failed(case, value, emit)
                    elif case.index in self.outstanding:
                        self.results[case.index].update(value)
                        self.outstanding[case.index] -= 1
                        if self.outstanding[case.index] == 0:
                            self.outstanding.pop(case.index)
                            emit(case, "ok", "replay", "", self.results.pop(case.index))
        return self.runs, sum(len(chunks) for chunks in self.submitted.values()), len(self.submitted)

    def _failed(self, case: Case, message: str, emit) -> None:
        if self.outstanding.pop(case.index, None) is not None:
            self.results.pop(case.index, None)
            emit(case, "error", "replay", f"estimator: {message}")


def _replay_tasks(batches: dict[tuple, list[tuple[int, Case]]], workers: int
                  ) -> list[tuple[tuple, list[tuple[str, list[Case]]]]]:
    """The batches (cases by estimator setting, each with its trajectory's number) cut into
    chunks of up to 64 runs, and the chunks on the same trajectories grouped into tasks:
    ``((step, T2N, trajectory numbers), [(setting, chunk), ...])`` per task.

    A chunk's work is estimated as runs x samples x members x
    :data:`SECONDS_PER_REPLAYED_FILTER_SAMPLE`; the chunks on the same trajectories are added
    to a task until it holds :data:`SETTINGS_PER_TASK` settings or reaches a target of
    :data:`MIN_TASK_SECONDS` -- less where the wave's work would not then give each of the
    ``workers`` a task, more where it would give each of them over :data:`TASKS_PER_WORKER`.
    The grouping changes no result (each run is replayed alike in any batch; tested)."""
    on_trajectories: dict[tuple, list[tuple[str, list[Case], float]]] = {}
    for (spec_json, step, T2N, samples, members), runs in batches.items():
        for start in range(0, len(runs), 64):
            chunk = runs[start:start + 64]
            numbers = tuple(number for number, _ in chunk)
            seconds = len(chunk) * samples * members * SECONDS_PER_REPLAYED_FILTER_SAMPLE
            on_trajectories.setdefault((step, T2N, numbers), []).append((spec_json, [case for _, case in chunk],
                                                                         seconds))
    work = sum(seconds for chunks in on_trajectories.values() for *_, seconds in chunks)
    workers = max(1, workers)
    target = max(min(MIN_TASK_SECONDS, work / workers), work / (TASKS_PER_WORKER * workers))
    tasks = []
    for where, chunks in on_trajectories.items():
        group, seconds = [], 0.0
        for spec_json, cases, cost in chunks:
            group.append((spec_json, cases))
            seconds += cost
            if seconds >= target or len(group) == SETTINGS_PER_TASK:
                tasks.append((where, group))
                group, seconds = [], 0.0
        if group:
            tasks.append((where, group))
    return tasks


def _cosim_path(pool, base_file: Path, todo: Plan, pending: np.ndarray, timeseries_folder: Path | None, emit) -> str:
    """Every case a full co-simulation, made and submitted as places free up
    (:data:`COSIM_WINDOW`). A case whose folder another live process is writing (the workers
    of an earlier sweep that outlived its scheduler, a second sweep into the same folder) gets
    no row: its error is not the case's, and a rerun runs it."""
    from ..run.folder import FolderBusy

    busy, runs = [], 0

    def tasks():
        nonlocal runs
        for index in pending.tolist():
            case = todo.space[index]
            try:
                todo.scenario(case)
            except ScenarioError as exc:
                emit(case, "error", "-", str(exc))
                continue
            runs += 1
            target = str(timeseries_folder / f"case{case.index:05d}") if timeseries_folder else None
            yield case, cosimulate_case, (str(base_file), case.values, target)

    for case, future in pool.stream(tasks(), COSIM_WINDOW):
        pool.check(future)
        try:
            emit(case, "ok", "cosim", "", pool.result(future))
        except FolderBusy:
            busy.append(case)
        except Exception as exc:
            emit(case, "error", "cosim", str(exc))
    if busy:
        raise SweepBusy(len(busy), runs)
    return f"co-simulation path: {runs} full runs"
