"""Batches of simulated trials on this machine's cores, or on a Dask cluster.

A tuning sweep and the study are thousands of closed-loop runs that do not depend on
each other: each is one compiled, ``nogil`` call (``batch_scores``) that is a pure
function of the simulator, the controller and the plan. One machine runs them one per
core; a sweep that should go faster needs more machines. ``run_batch`` is the one
function the callers use: with no scheduler it is ``batch_scores`` itself, on local
threads, exactly as before; with the address of a Dask scheduler (the ``distributed``
package, the optional extra ``vgc-lab[cluster]``) it splits the controllers into
chunks, runs ``batch_scores`` on each chunk on a worker, and puts the rows back in
order.

**Identical results.** A controller's row depends only on its own run, never on which
other controllers share its call, so chunking changes no score: a cluster run gives
the same array as a local one (tests/core/test_cluster.py asserts ``array_equal``).
Every machine of the cluster must run the very vgc_core the client runs (the scheduler
too: it unpickles the tasks, which name vgc_core's functions). ``connect`` compares a
digest of the vgc_core sources each process loaded (``SOURCE_DIGEST``, taken when it
imported this module, so a worker started before an upgrade shows as one) on the
scheduler and every worker, and each task carries the client's digest so that a worker
that joins later refuses it: no other version of the physics can mix its numbers in.
(Workers on a different CPU compile the same sources for their own instruction set;
floating-point results are then expected to agree, not guaranteed to the last bit:
docs/cluster.md.)

**Experiments** do not batch: ``run_spec_remotely`` runs one recorded trial of a
simulated experiment as a task and sends its recording back as bytes
(vgc_cli/experiment_cluster.py stores it); ``Cluster.as_completed`` runs such tasks.

**One connection per command.** ``connect(address)`` opens one client for a block of
work (a whole ``vgc tune``, ``vgc reproduce``); inside it, ``run_batch`` and ``tune``
given no scheduler use that connection, so code deep in the study need not pass the
address along. A ``run_batch(..., scheduler=ADDRESS)`` outside such a block connects
for that one call.

``distributed`` is imported only when a scheduler is given: without the extra, and for
every local run, nothing of Dask is loaded.
"""

from __future__ import annotations

import contextvars
import hashlib
import tempfile
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .backends.simulator import Simulator, batch_scores
from .controllers import Controller
from .errors import VgcError
from .planning import TrialPlan

if TYPE_CHECKING:  # pragma: no cover - types only; distributed is optional
    from distributed import Client

    from .dynamics import ArmDynamics
    from .loop import TrialResult
    from .plants import Plant
    from .spec import TrialSpec

__all__ = ["ClusterError", "Cluster", "RemoteTrial", "connect", "run_batch",
           "run_spec_remotely", "source_digest", "SOURCE_DIGEST", "INSTALL_HINT"]  # fmt: skip

INSTALL_HINT = "pip install 'vgc-lab[cluster]'"
CONNECT_TIMEOUT_S = 10.0
"""How long ``connect`` waits for the scheduler to answer and for its first worker."""
CHUNKS_PER_THREAD = 2
"""Chunks per worker thread: more than one, so that a fast worker takes a share of a
slow one's work, and few, so that the per-task overhead stays small."""

_CURRENT: contextvars.ContextVar[Cluster | None] = contextvars.ContextVar(
    "vgc_cluster", default=None
)


class ClusterError(VgcError, RuntimeError):
    """The Dask cluster cannot be used: the extra is missing, the scheduler does not
    answer or has no workers, a machine of it runs another vgc_core, or it failed."""

    code = "cluster_error"


def run_batch(
    simulator: Simulator,
    controllers: list[Controller],
    plan: TrialPlan,
    stride: int,
    window: int = 5,
    scheduler: str | None = None,
) -> np.ndarray:
    """``batch_scores`` (an (N, 4) array: mean S, RMS and max error, finite flag), run
    on the cluster at ``scheduler``, on the one ``connect`` opened around this call
    (when ``scheduler`` is None), or on this machine's threads (when neither)."""
    if scheduler is None:
        open_cluster = _CURRENT.get()
        if open_cluster is None:
            return batch_scores(simulator, controllers, plan, stride, window)
        return open_cluster.batch(simulator, controllers, plan, stride, window)
    with connect(scheduler) as cluster:
        assert cluster is not None  # an address was given
        return cluster.batch(simulator, controllers, plan, stride, window)


@contextmanager
def connect(
    scheduler: str | None, timeout_s: float = CONNECT_TIMEOUT_S
) -> Iterator[Cluster | None]:
    """Use the Dask scheduler at ``scheduler`` (e.g. ``tcp://host:8786``) for the block.

    None: nothing happens (local threads). An address already open in an enclosing
    block is reused, not opened twice. Raises ClusterError, with a sentence, when
    ``distributed`` is not installed, the address is malformed, the scheduler does not
    answer within ``timeout_s`` or it has no worker by then."""
    if scheduler is None:
        yield None
        return
    open_cluster = _CURRENT.get()
    if open_cluster is not None and open_cluster.address == scheduler:
        yield open_cluster
        return
    cluster = Cluster(scheduler, timeout_s)
    token = _CURRENT.set(cluster)
    try:
        yield cluster
    finally:
        _CURRENT.reset(token)
        cluster.close()


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ClusterError(
            f"running on a Dask scheduler needs the distributed package: {INSTALL_HINT}"
        ) from None
    return distributed


def _transport_errors(distributed: Any) -> tuple[type[BaseException], ...]:
    """What a lost scheduler or worker raises (wrapped into ClusterError); any other
    exception from a task is the task's own and passes unchanged."""
    return (OSError, TimeoutError, ImportError, distributed.KilledWorker,
            distributed.CancelledError)  # fmt: skip


def _bad_address(address: str, why: object) -> ClusterError:
    return ClusterError(f"scheduler {address!r} is not a Dask scheduler address like "
                        f"tcp://HOST:8786 ({why})")  # fmt: skip


def _check_address(distributed: Any, address: object) -> None:
    """Refuse a malformed address before a client exists: a client that fails while it
    parses the address is left half-started and complains when it is collected."""
    from distributed.comm.registry import backends

    if not isinstance(address, str):
        raise _bad_address(str(address), "not text")
    try:
        scheme, location = distributed.comm.parse_address(address)
        distributed.comm.parse_host_port(location)
    except (ValueError, TypeError) as err:
        raise _bad_address(address, err) from None
    if scheme not in backends:
        raise _bad_address(address, f"unknown scheme {scheme!r}; known: {', '.join(backends)}")


class Cluster:
    """One open connection to a Dask scheduler (``connect`` makes and closes it)."""

    def __init__(self, address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        distributed = _distributed()
        self.address = address
        self._errors = _transport_errors(distributed)
        _check_address(distributed, address)
        try:
            self.client: Client = distributed.Client(address, timeout=timeout_s,
                                                     set_as_default=False)  # fmt: skip
        except ValueError as err:
            raise _bad_address(address, err) from None
        except (OSError, TimeoutError):
            raise ClusterError(f"no Dask scheduler answered at {address} within "
                               f"{timeout_s:g} s: check the address, or start one there with "
                               "`dask scheduler` (docs/cluster.md)") from None  # fmt: skip
        try:
            self.client.wait_for_workers(1, timeout=timeout_s)
        except (OSError, TimeoutError):
            self.client.close()
            raise ClusterError(f"the Dask scheduler at {address} has no workers after "
                               f"{timeout_s:g} s; start one on each machine with "
                               f"`dask worker {address} --nthreads 1`") from None  # fmt: skip
        self.digest = SOURCE_DIGEST
        try:
            self._check_sources()
        except BaseException:
            self.client.close()
            raise

    def close(self) -> None:
        self.client.close()

    def _check_sources(self) -> None:
        """The scheduler and every worker run the client's vgc_core (module docstring)."""
        how = (f"install the same vgc-lab ({INSTALL_HINT}) on every machine of the "
               "cluster, the scheduler's included, and restart what ran before")  # fmt: skip
        client, seen = self.client, {}
        asks: list[tuple[str, Callable[[], dict[str, str]]]] = [
            ("the scheduler", lambda: {"the scheduler": client.run_on_scheduler(_own_digest)}),
            ("a worker", lambda: {f"worker {w}": d for w, d in client.run(_own_digest).items()}),
        ]  # fmt: skip
        for where, ask in asks:
            try:
                seen.update(ask())
            except (ImportError, AttributeError) as err:  # no vgc_core there, or an old one
                raise self._cannot_run(where, err, how) from None
            except self._errors as err:
                raise self._wrapped(err) from err
            except Exception as err:  # a worker's ImportError comes back as Exception(text)
                raise self._cannot_run(where, err, how) from None
        other = [name for name, digest in seen.items() if digest != self.digest]
        if other:
            raise ClusterError(f"other vgc_core sources than this machine's on "
                               f"{', '.join(other)} of the cluster at {self.address}: "
                               f"{how}")  # fmt: skip

    def _cannot_run(self, where: str, err: Exception, how: str) -> ClusterError:
        why = str(err) if type(err) is Exception else f"{type(err).__name__}: {err}"
        return ClusterError(f"{where} of the cluster at {self.address} cannot run "
                            f"vgc_core ({why}): {how}")  # fmt: skip

    def threads(self) -> int:
        """Worker threads the scheduler knows of now (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def _wrapped(self, err: BaseException) -> ClusterError:
        return ClusterError(f"the Dask cluster at {self.address} failed: "
                            f"{type(err).__name__}: {err} (the scheduler's log says "
                            "why)")  # fmt: skip

    def _submit_shared(self, simulator: Simulator, plan: TrialPlan) -> Any:
        """The simulator and the plan (1.6 MB for a 10 s trial) as one task that every
        chunk depends on: sent once per batch (workers fetch it from each other), not
        once per chunk. A task, not ``scatter``ed data: the scheduler keeps its inputs,
        so a worker lost mid-batch costs a recomputation, while scattered data would be
        lost with it and cancel every chunk that needs it (seen when a worker was
        killed during `vgc tune`)."""
        import dask

        # Putting the data in the graph is the point here (see above): Dask's warning
        # about graphs over 10 MB (a plan of a minute or more) would only advise scatter.
        with dask.config.set({"distributed.admin.large-graph-warning-threshold": "1GiB"}):
            return self.client.submit(_shared, simulator, plan, pure=False)

    def batch(self, simulator: Simulator, controllers: list[Controller], plan: TrialPlan,
              stride: int, window: int = 5) -> np.ndarray:  # fmt: skip
        """``batch_scores`` over the workers, rows in the order of ``controllers``."""
        if not controllers:  # batch_scores's own error, not an empty cluster call
            return batch_scores(simulator, controllers, plan, stride, window)
        n = min(len(controllers), CHUNKS_PER_THREAD * self.threads())
        chunks = [c for c in np.array_split(np.arange(len(controllers)), n) if c.size]
        try:
            shared = self._submit_shared(simulator, plan)
            futures = [self.client.submit(_score_chunk, shared, [controllers[i] for i in idx],
                                          stride, window, self.digest, pure=False)
                       for idx in chunks]  # fmt: skip
            parts = self.client.gather(futures)
        except VgcError:  # a task's own error (a bad parameter, other sources) as raised
            raise
        except self._errors as err:
            raise self._wrapped(err) from err
        scores = np.zeros((len(controllers), 4))
        for idx, part in zip(chunks, parts, strict=True):
            scores[idx] = part
        return scores

    def as_completed(
        self, fn: Callable[..., Any], args: Iterable[tuple]
    ) -> Generator[tuple[int, Any], None, None]:
        """``fn(*a)`` for each ``a`` of ``args`` as independent tasks; yields (index,
        result) as each finishes. Leaving early (an error, Ctrl-C) cancels the rest."""
        distributed = _distributed()
        futures = []
        try:
            futures = [self.client.submit(fn, *a, pure=False) for a in args]
            index = {f.key: i for i, f in enumerate(futures)}
            for future in distributed.as_completed(futures, loop=self.client.loop):
                yield index[future.key], future.result()
        except VgcError:
            raise
        except self._errors as err:
            raise self._wrapped(err) from err
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                self.client.cancel(pending)


def source_digest(package: Path = Path(__file__).resolve().parent) -> str:
    """16 hex digits of SHA-256 over the names and bytes of every vgc_core source file:
    the same for the same version of vgc-lab on any machine."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


SOURCE_DIGEST = source_digest()
"""The digest of the sources as this process imported them (a process started before an
upgrade keeps its old code, and its old digest)."""


def _own_digest() -> str:
    return SOURCE_DIGEST


def _check_digest(expected: str) -> None:
    """Refuse a task from a client whose vgc_core sources differ from this worker's."""
    if expected != SOURCE_DIGEST:
        raise ClusterError(f"a worker runs other vgc_core sources (digest {SOURCE_DIGEST}) "
                           f"than the client ({expected}): install the same vgc-lab on "
                           "every machine of the cluster and restart its workers")  # fmt: skip


def _shared(simulator: Simulator, plan: TrialPlan) -> tuple[Simulator, TrialPlan]:
    """What every chunk of one batch shares (``Cluster._submit_shared``)."""
    return simulator, plan


def _score_chunk(shared: tuple[Simulator, TrialPlan], controllers: list[Controller],
                 stride: int, window: int, digest: str) -> np.ndarray:  # fmt: skip
    """A worker's share of ``Cluster.batch``: ``batch_scores`` on its own cores."""
    _check_digest(digest)
    simulator, plan = shared
    return batch_scores(simulator, controllers, plan, stride, window)


@dataclass(frozen=True)
class RemoteTrial:
    """What ``run_spec_remotely`` sends back: the result, and the recording's file
    name and bytes (None when not recorded), to be stored on the client's disk."""

    result: TrialResult
    recording_name: str | None
    recording: bytes | None


def run_spec_remotely(plant: Plant | None, dynamics: ArmDynamics | None, spec: TrialSpec,
                      labels: Mapping[str, str], record: bool,
                      digest: str) -> RemoteTrial:  # fmt: skip
    """One trial of a simulated experiment, run on a worker on a fresh simulator (as
    ``vgc experiment run`` runs each trial here). Recorded into a temporary folder
    whose file comes back as bytes: the worker's disk is not the client's."""
    from .trial import run_spec

    _check_digest(digest)
    sim = Simulator(plant=plant, dynamics=dynamics)
    if not record:
        return RemoteTrial(run_spec(sim, spec, labels=labels), None, None)
    with tempfile.TemporaryDirectory(prefix="vgc-remote-") as folder:
        result = run_spec(sim, spec, labels=labels, recordings=folder)
        if result.recording is None:
            return RemoteTrial(result, None, None)
        path = Path(result.recording)
        return RemoteTrial(replace(result, recording=None), path.name, path.read_bytes())
