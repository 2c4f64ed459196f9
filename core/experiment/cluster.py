"""The linear experiment over chunks of sources on a Dask distributed cluster, with the numbers of the in-process
path (core.experiment.pipeline.refit_linear) and the observations kept on the workers (docs/cluster.md).

The primaries (sky order) are cut into contiguous chunks, `chunks_per_worker` per worker, placed in order on
the workers. A chunk observes its sources (transits, one synthesis pass for every model, partials), builds
its design equations with the run's attitude splines and its exact 5x5 source-block inverses, and keeps
them with the source parts of every PCG vector. The client runs the deflated PCG of
core.solver.agis.solve_pcg step for step on the full system: the attitude parts (n_coefficients, 3) and
every scalar live on the client, the source parts on the workers. One iteration is two reductions over the
chunks: the product N p (attitude part, p.q, the frame fit of p), then the update, the stopping criterion
and the preconditioned residual (scalars and 6 deflation dots). Each reduction adds the chunks of one
worker there in chunk order, then the workers' sums in a tree of tasks (REDUCTION_FAN_IN per task, in
worker order), so the client receives one result per reduction and the numbers are deterministic and
equal to the in-process ones up to rounding. The secondaries are solved in the in-process batches, one
task each (core.experiment.pipeline.secondary_batch).

Recovery: every step is a new task whose inputs are the chunk's previous state and the client's vectors,
held as tasks (never scattered data), so Dask can recompute the chunks of a lost worker from their lineage
and give the same numbers; a failure it cannot recover is raised as ClusterRunError.
Units: uas (uas/yr for proper motions), as in core.solver.
"""

import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np
from dask.sizeof import sizeof
from distributed import Client, LocalCluster, as_completed

from core.errors import FieldError
from core.experiment.pipeline import (
    PrimaryFits,
    Setup,
    StageClock,
    attitude_splines,
    linear_system,
    no_progress,
    observe,
    secondary_batch,
    secondary_batches,
)
from core.solver import Frame, LinearSystem, Solution
from core.solver.agis import _record as record_iteration  # the history entry and progress of solve_pcg
from core.solver.normal_equations import AttitudeBandInverse, SourceBlockInverse

DEFAULT_CHUNKS_PER_WORKER = 2
# Partial results added per task of the reduction tree over the workers.
REDUCTION_FAN_IN = 8
# Fewer solvable primaries than this leave the frame undefined (as core.solver.agis._solvable_frame).
MIN_FRAME_SOURCES = 3


class ClusterRunError(RuntimeError):
    """The cluster could not finish a step (a worker lost beyond what Dask recomputes, a task error)."""


def _value(value):
    """A task that holds `value`: recomputable from its spec, unlike scattered data."""
    return value


@dataclass
class PrimaryChunk:
    """One chunk of primaries on a worker: its design equations, block inverses, frame rows and the source parts
    (n, 5) of the PCG vectors of the truncation being solved. Steps return a new chunk (arrays never change)."""

    system: LinearSystem
    angles: np.ndarray  # (k, M, 2) model 0 - model j, uas
    blocks: SourceBlockInverse
    frame: Frame  # over the chunk's sources, restricted to the solvable ones
    n_obs: np.ndarray
    deflation: tuple = ()  # (w_src (6, n, 5), n w_src (6, n, 5))
    vectors: dict = None  # b, x, nx, g, z, p, q: (n, 5)

    def with_vectors(self, **changes):
        return replace(self, vectors={**(self.vectors or {}), **changes})


@sizeof.register(PrimaryChunk)
def _sizeof_chunk(chunk):
    """What a chunk holds (bytes), so that Dask places its steps with it and accounts for its memory."""
    system = chunk.system
    vectors = [v for v in (chunk.vectors or {}).values() if v is not None]
    arrays = [system.source_index, system.source_partials, system.knot_u, system.attitude_axes, chunk.angles,
              chunk.blocks.source_inverse, *chunk.deflation, *vectors]
    return sum(a.nbytes for a in arrays)


def _chunk_setup(shared: Setup, catalog, truth):
    """The run's setup restricted to the sources of one chunk (indices local to it)."""
    return replace(shared, catalog=catalog, truth=truth, primary=np.arange(len(catalog)),
                   secondary=np.zeros(0, dtype=np.int64))


def _observe_chunk(shared, catalog, truth):
    setup = _chunk_setup(shared, catalog, truth)
    return setup, observe(setup, setup.primary)


def _transit_count(observed):
    return {"n_transits": len(observed[1].transits), "n_occulted": observed[1].n_occulted,
            **{f"seconds_{k}": v for k, v in observed[1].seconds.items()}}


def _build_chunk(observed, splines):
    """The chunk's system and block inverses; reduces the attitude band, the frame normal and solvable count."""
    setup, obs = observed
    system = linear_system(setup, obs, splines)
    blocks = SourceBlockInverse(system)
    frame = Frame(setup.catalog.ra_rad, setup.catalog.dec_rad).restricted(blocks.solvable)
    chunk = PrimaryChunk(system, obs.angles, blocks, frame, obs.n_obs())
    return chunk, {"band": system.attitude_band(), "frame_normal": frame.normal,
                   "n_solvable": int(blocks.solvable.sum())}


def _deflation_coupling(out):
    """A^T W B w for the 6 frame directions w of the chunk's solvable sources."""
    chunk = out[0]
    w_src = chunk.frame.vectors() * (chunk.frame.weights > 0)[None, :, None]
    zero_att = np.zeros((6, chunk.system.n_coefficients, 3))
    return replace(chunk, deflation=(w_src,)), {"coupling": chunk.system.normal_products(w_src, zero_att)[1]}


def _deflation_products(out, w_att):
    chunk = out[0]
    w_src = chunk.deflation[0]
    nw_src, nw_att = chunk.system.normal_products(w_src, w_att)
    return replace(chunk, deflation=(w_src, nw_src)), {"nw_att": nw_att,
                                                       "coarse": np.einsum("jna,kna->jk", w_src, nw_src)}


def _dots(w_src, v_src):
    return np.einsum("jna,na->j", w_src, v_src)


def _start(out, j, sign):
    """b = J^T W r of truncation j: the attitude part, r^T W r and the dots of b with the deflation directions."""
    chunk = out[0]
    residual = chunk.angles[j] if sign == 1.0 else sign * chunk.angles[j]
    b_src, b_att = chunk.system.scatter(residual)
    result = {"b_att": b_att, "rr": chunk.system.weighted_square(residual), "m": chunk.system.source_index.shape[0]}
    if chunk.deflation:
        result["w_b"] = _dots(chunk.deflation[0], b_src)
    return chunk.with_vectors(b=b_src), result


def _prime(out, c0):
    """x = W c0 (N x = N W c0), g = b - N x, z = M^-1 g: the deflation dots of z and g.z."""
    chunk = out[0]
    v = chunk.vectors
    if c0 is None:
        x, nx = np.zeros_like(v["b"]), np.zeros_like(v["b"])
    else:
        x, nx = np.einsum("j,jna->na", c0, chunk.deflation[0]), np.einsum("j,jna->na", c0, chunk.deflation[1])
    g = v["b"] - nx
    z = chunk.blocks.solve_sources(g)
    return chunk.with_vectors(x=x, nx=nx, g=g, z=z, p=None), _preconditioned(chunk, g, z)


def _preconditioned(chunk, g, z):
    result = {"gz": float(np.sum(g * z))}
    if chunk.deflation:
        result["nw_z"] = _dots(chunk.deflation[1], z)
    return result


def _product(out, coefficients, beta, p_att):
    """p = z - W coefficients + beta p, q = N p: the attitude part of q, p.q and the frame fit of p."""
    chunk = out[0]
    v = chunk.vectors
    p = v["z"] if coefficients is None else v["z"] - np.einsum("j,jna->na", coefficients, chunk.deflation[0])
    if v["p"] is not None:
        p = p + beta * v["p"]
    q, q_att = chunk.system.normal_product(p, p_att)
    frame = chunk.frame
    return chunk.with_vectors(p=p, q=q), {
        "q_att": q_att, "pq": float(np.sum(p * q)), "any_p": bool(np.any(p)),
        "fit_p": np.stack([np.einsum("n,nri,nr->i", frame.weights, frame.design, p[:, 0:2]),
                           np.einsum("n,nri,nr->i", frame.weights, frame.design, p[:, 3:5])])}


def _advance(out, alpha, rotation):
    """x += alpha p, N x += alpha q; the largest frame-free change (rotation: the frame fit (eps, omega) of alpha p,
    None without a frame); the rms terms x.b, x.N x; then g -= alpha q and z = M^-1 g for the next step."""
    chunk = out[0]
    v = chunk.vectors
    x, nx = v["x"] + alpha * v["p"], v["nx"] + alpha * v["q"]
    change = alpha * v["p"]
    if rotation is not None:
        change = change.copy()
        change[:, 0:2] -= chunk.frame.design @ rotation[0]
        change[:, 3:5] -= chunk.frame.design @ rotation[1]
    g = v["g"] - alpha * v["q"]
    z = chunk.blocks.solve_sources(g)
    return chunk.with_vectors(x=x, nx=nx, g=g, z=z), {
        "max_change": float(np.abs(change[chunk.blocks.solvable]).max(initial=0.0)),
        "xb": float(np.sum(x * v["b"])), "xnx": float(np.sum(x * nx)), **_preconditioned(chunk, g, z)}


def _solution(out):
    """The chunk's source solution x (n, 5)."""
    return out[0].vectors["x"]


def _chunk_counts(out):
    """The chunk's solvable mask and observations per source."""
    return out[0].blocks.solvable, out[0].n_obs


def _sum_results(results):
    """Adds result dicts in order (keys max_*: the largest value, any_*: logical or)."""
    total = {}
    for result in results:
        for key, value in result.items():
            if key not in total:
                total[key] = value
            elif key.startswith("max_"):
                total[key] = max(total[key], value)
            elif key.startswith("any_"):
                total[key] = total[key] or value
            else:
                total[key] = total[key] + value
    return total


def _reduce_chunks(outs):
    """The sum of the results of (chunk, result) pairs, in chunk order."""
    return _sum_results([result for _, result in outs])


def _secondary_task(shared, catalog, truth, splines, attitudes_uas, signs):
    setup = _chunk_setup(shared, catalog, truth)
    return secondary_batch(setup, setup.primary, splines, attitudes_uas, signs)


@dataclass
class DaskCluster:
    """The experiment's stages on a Dask cluster (a connected distributed.Client); see the module docstring."""

    client: Client
    chunks_per_worker: int = DEFAULT_CHUNKS_PER_WORKER

    def check(self, config):
        """FieldError for the run options the cluster path does not implement."""
        if config.mode != "linear":
            raise FieldError("mode", "a Dask cluster runs the linear mode only; run iterative mode in process")
        if config.solver != "pcg":
            raise FieldError("solver", "a Dask cluster runs the pcg solver only; run si in process")

    def _workers(self):
        workers = sorted(self.client.scheduler_info(n_workers=-1)["workers"])
        if not workers:
            raise ClusterRunError(f"the Dask cluster at {self.client.scheduler.address} has no workers")
        return workers

    def _submit(self, function, *args, worker=None):
        if worker is None:
            return self.client.submit(function, *args, pure=False)
        return self.client.submit(function, *args, pure=False, workers=[worker], allow_other_workers=True)

    def _shared(self, setup):
        """The run's setup without its sources (law, observer, models: ~10 MB), as a task."""
        return self._submit(_value, replace(setup, catalog=None, truth=None, primary=setup.primary[:0],
                                            secondary=setup.secondary[:0]))

    def _gather(self, futures):
        try:
            return self.client.gather(futures)
        except Exception as error:  # a task error or a loss Dask could not recover
            raise ClusterRunError(f"the Dask cluster failed a step: {type(error).__name__}: {error}") from error

    def solve_primaries(self, setup: Setup, signs, progress=no_progress, clock=None):
        """core.experiment.pipeline.solve_primaries over chunks of primaries on the cluster."""
        clock = clock or StageClock()
        tick = time.perf_counter()
        workers = self._workers()
        n_chunks = max(min(len(workers) * self.chunks_per_worker, len(setup.primary)), 1)
        edges = (len(setup.primary) * np.arange(n_chunks + 1)) // n_chunks
        owner = [workers[(c * len(workers)) // n_chunks] for c in range(n_chunks)]
        shared = self._shared(setup)
        observed = []
        for c in range(n_chunks):
            index = setup.primary[edges[c]:edges[c + 1]]
            observed.append(self._submit(_observe_chunk, shared, setup.catalog.subset(index),
                                         setup.truth.subset(index), worker=owner[c]))
        counts = [self._submit(_transit_count, o, worker=owner[c]) for c, o in enumerate(observed)]
        for done, _ in enumerate(as_completed(counts), start=1):
            progress("transits", done / n_chunks)
        counts = self._gather(counts)
        n_transits = sum(count["n_transits"] for count in counts)
        seconds = {stage: sum(count[f"seconds_{stage}"] for count in counts) for stage in ("transits", "synthesis")}
        wall = time.perf_counter() - tick  # charged to the two stages in the proportion of the workers' times
        clock.record({stage: wall * value / max(sum(seconds.values()), 1e-12) for stage, value in seconds.items()})
        splines = attitude_splines(setup, n_transits)
        chunks = _Chunks(self, [self._submit(_build_chunk, o, splines, worker=owner[c])
                                for c, o in enumerate(observed)], owner)
        del observed
        built = chunks.reduce()
        attitude = AttitudeBandInverse(built["band"])
        deflate = built["n_solvable"] >= MIN_FRAME_SOURCES
        deflation = chunks.deflation(attitude) if deflate else None
        frame_normal = built["frame_normal"] if deflate else None
        solutions = []
        for j, sign in enumerate(signs):
            def report(f, j=j):
                progress("solve", (j + f) / len(signs))

            solutions.append(chunks.pcg(j, sign, attitude, deflation, frame_normal, setup.config, report))
        parts = chunks.gather(_chunk_counts)
        solvable = np.concatenate([part[0] for part in parts])
        n_obs = np.concatenate([part[1] for part in parts])
        for solution in solutions:
            solution.solvable = solvable
        errors = np.stack([solution.source_uas for solution in solutions])
        return PrimaryFits(errors, solvable, n_obs, solutions, n_transits, sum(c["n_occulted"] for c in counts),
                           splines)

    def solve_secondaries(self, setup: Setup, splines, attitudes_uas, signs, errors_uas, n_obs, progress=no_progress):
        """core.experiment.pipeline.solve_secondaries with one task per batch; the same return values."""
        shared, attitudes = self._shared(setup), self._submit(_value, attitudes_uas)
        batches = secondary_batches(setup)
        futures, where = [], {}
        for lo, batch in batches:
            futures.append(self._submit(_secondary_task, shared, setup.catalog.subset(batch),
                                        setup.truth.subset(batch), splines, attitudes, list(signs)))
            where[futures[-1].key] = (lo, batch)
        solvable = np.zeros(len(setup.secondary), dtype=bool)
        n_observations = n_occulted = 0
        for done, future in enumerate(as_completed(futures), start=1):
            lo, batch = where[future.key]
            errors_uas[:, batch], solvable[lo:lo + len(batch)], n_obs[batch], occulted = self._gather(future)
            n_observations += int(n_obs[batch].sum())
            n_occulted += occulted
            future.release()
            progress("secondaries", done / len(batches))
        return solvable, n_observations, n_occulted


class _Chunks:
    """The chunk states of one run (futures of (PrimaryChunk, result) on their workers) and the reductions."""

    def __init__(self, cluster: DaskCluster, outs, owner):
        self.cluster, self.outs, self.owner = cluster, outs, owner

    def step(self, function, *args):
        """Apply a step to every chunk (a new state each) and return the reduction of their results."""
        self.outs = [self.cluster._submit(function, out, *args, worker=self.owner[c])
                     for c, out in enumerate(self.outs)]
        return self.reduce()

    def reduce(self):
        groups = {}
        for c, worker in enumerate(self.owner):
            groups.setdefault(worker, []).append(self.outs[c])
        partial = [self.cluster._submit(_reduce_chunks, outs, worker=worker) for worker, outs in groups.items()]
        while len(partial) > 1:  # a tree on the workers: the client receives one result whatever their number
            partial = [self.cluster._submit(_sum_results, partial[i:i + REDUCTION_FAN_IN])
                       for i in range(0, len(partial), REDUCTION_FAN_IN)]
        return self.cluster._gather(partial[0])

    def vector(self, array):
        """An attitude-size array for the next step, as a task (fetched once by each worker)."""
        return self.cluster._submit(_value, array)

    def deflation(self, attitude):
        """The 6 frame directions W (attitude parts on the client, source parts on the chunks), N W, W^T N W."""
        coupling = self.step(_deflation_coupling)["coupling"]
        w_att = -np.stack([attitude.solve(c) for c in coupling])
        products = self.step(_deflation_products, self.vector(w_att))
        nw_att = products["nw_att"]
        coarse = products["coarse"] + np.einsum("jna,kna->jk", w_att, nw_att)
        return w_att, nw_att, 0.5 * (coarse + coarse.T)

    def gather(self, function):
        """function(out) of every chunk, in chunk order."""
        return self.cluster._gather([self.cluster._submit(function, out, worker=self.owner[c])
                                     for c, out in enumerate(self.outs)])

    def pcg(self, j, sign, attitude, deflation, frame_normal, config, progress):
        """core.solver.agis.solve_pcg on truncation j, with the source parts on the chunks. Returns a Solution
        (solvable left to the caller)."""
        max_iterations, tolerance_uas = config.max_iterations, config.tolerance_uas
        start = self.step(_start, j, sign)
        b_att, rr, m = start["b_att"], start["rr"], start["m"]
        x_att, nx_att = np.zeros_like(b_att), np.zeros_like(b_att)
        c0 = None
        if deflation is not None:
            w_att, nw_att, coarse = deflation
            c0 = np.linalg.solve(coarse, start["w_b"] + np.einsum("jna,na->j", w_att, b_att))
            x_att, nx_att = np.einsum("j,jna->na", c0, w_att), np.einsum("j,jna->na", c0, nw_att)
        g_att = b_att - nx_att
        d_att, coefficients, gz = _direction(self.step(_prime, c0), attitude, g_att, deflation)
        p_att, beta = d_att, 0.0
        history, value = [], np.inf
        for iteration in range(1, max_iterations + 1):
            product = self.step(_product, coefficients, beta, self.vector(p_att))
            q_att = product["q_att"]
            pq = product["pq"] + np.sum(p_att * q_att)
            if not pq > 0:  # p = 0: the residual vanished exactly
                value = 0.0 if not (product["any_p"] or np.any(p_att)) else value
                break
            alpha = gz / pq
            x_att = x_att + alpha * p_att
            nx_att = nx_att + alpha * q_att
            rotation = None if frame_normal is None else np.linalg.solve(frame_normal, alpha * product["fit_p"].T).T
            state = self.step(_advance, alpha, rotation)
            value = state["max_change"]
            square = rr - 2.0 * (state["xb"] + np.sum(x_att * b_att)) + state["xnx"] + np.sum(x_att * nx_att)
            record_iteration(history, iteration, value, float(np.sqrt(max(square, 0.0) / max(m, 1))), progress,
                             max_iterations, tolerance_uas)
            if value < tolerance_uas:
                break
            g_att = g_att - alpha * q_att
            d_att, coefficients, gz_new = _direction(state, attitude, g_att, deflation)
            beta = gz_new / gz
            gz = gz_new
            p_att = d_att + beta * p_att
        x_src = np.concatenate(self.gather(_solution))
        return Solution(x_src, x_att, history, None, bool(value < tolerance_uas), value)


def _direction(state, attitude, g_att, deflation):
    """The attitude part of the projected preconditioned residual d = P M^-1 g, the projection coefficients
    (None without deflation) and g.M^-1 g, from a step's reduced results (gz, nw_z)."""
    z_att = attitude.solve(g_att)
    gz = state["gz"] + np.sum(g_att * z_att)
    if deflation is None:
        return z_att, None, gz
    w_att, nw_att, coarse = deflation
    coefficients = np.linalg.solve(coarse, state["nw_z"] + np.einsum("jna,na->j", nw_att, z_att))
    return z_att - np.einsum("j,jna->na", coefficients, w_att), coefficients, gz


def as_cluster(handle):
    """A DaskCluster from a DaskCluster or a connected distributed.Client (addresses: see cluster_client)."""
    if isinstance(handle, DaskCluster):
        return handle
    if isinstance(handle, Client):
        return DaskCluster(handle)
    raise TypeError(f"cluster must be a distributed.Client or a DaskCluster, got {type(handle).__name__}; "
                    "open a scheduler address with core.experiment.cluster.cluster_client")


def local_threads(workers):
    """Numba threads per worker process when `workers` share this machine's cores."""
    return max(1, len(os.sched_getaffinity(0)) // workers)


@contextmanager
def cluster_client(scheduler=None, workers=None, chunks_per_worker=DEFAULT_CHUNKS_PER_WORKER,
                   wait_timeout_s=120.0):
    """The cluster handle of a run: None (in process) when neither is given; with `scheduler` (an address such
    as tcp://host:8786) a client of that cluster, waiting for `workers` workers when given; with `workers`
    alone a LocalCluster of that many worker processes (one task thread each, the cores shared by numba),
    closed on exit."""
    if scheduler is None and workers is None:
        yield None
        return
    if workers is not None and workers < 1:
        raise FieldError("workers", f"must be at least 1, got {workers}")
    if scheduler is not None:
        with Client(scheduler) as client:
            if workers:
                try:
                    client.wait_for_workers(workers, timeout=wait_timeout_s)
                except TimeoutError:
                    raise ClusterRunError(f"fewer than {workers} workers joined {scheduler} within "
                                          f"{wait_timeout_s:g} s") from None
            yield DaskCluster(client, chunks_per_worker)
        return
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                      env={"NUMBA_NUM_THREADS": str(local_threads(workers))}) as local, Client(local) as client:
        yield DaskCluster(client, chunks_per_worker)
