"""Physics of tick k beside the controller of tick k + 1: what a second process gains.

With ``controller.latency_ticks = 1`` the action computed from tick k's observation acts
at tick k + 1, so the physics of tick k (with the action of tick k - 1) and the
controller's computation of tick k's action need not wait for each other. A thread did
not overlap them in a quick measurement (``mj_step`` and ``rollout`` appeared to hold
the GIL); this benchmark puts the controller in a worker process:

* ``in_process``: :func:`welch_sim.runner.run_loop`, the loop every run uses (sense,
  act, then the physics with the action queued one tick earlier).
* ``worker``: the same :class:`welch_sim.runner.Session` in the main process; the
  scenario's controller (built by a Session of its own in the worker, so exactly as a
  run builds it) in a worker process behind a ``multiprocessing`` pipe. Each tick the
  main process sends the observation, runs the physics of the tick with the action
  received the tick before, then waits for the new action. The pipe carries the
  pickled :class:`controllers.interface.Observation` and
  :class:`controllers.interface.Action` (a few kB).
* ``spin``: the same with the pickled messages handed over through shared memory, each
  side spinning on a sequence number while it waits (no system call and no sleep per
  hand-off: the waiting process keeps its core busy, so this needs both cores free; on
  a loaded machine it is far slower than the pipe).

Every loop applies the same actions to the same plant, so the body poses they record
must be identical bit for bit (checked for both workers, ``identical``). Reported per
variant: the loop's wall time for ``DURATION`` s of ``paper`` in physics with one tick
of latency and the prediction (the median of ``ROUNDS`` rounds, alternated), the
controller's and the physics' shares measured in process, and the speed-ups
``in_process / worker`` and ``in_process / spin``. The ideal is ``(controller +
physics) / max(controller, physics)``; the machine's load average is written beside
it, since a second core busy with other work gives the workers nothing to overlap on.
Results in ``benchmarks/results/overlap.json``.

    .venv/bin/python benchmarks/bench_overlap.py [--rounds N] [--duration S]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import pickle
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULT = ROOT / "benchmarks" / "results" / "overlap.json"
SCENARIO = "paper"
DURATION = 10.0  # [s] simulated
ROUNDS = 3
#: CPUs whose other cores see a core's stores in program order (x86's TSO), which the
#: spinning channel's hand-off relies on
SPIN_MACHINES = ("x86_64", "amd64", "i386", "i686")


def scenario(duration: float):
    from welch_sim.scenario import load_scenario, with_overrides

    return with_overrides(
        load_scenario(SCENARIO),
        run={"duration": duration, "video": False},
        controller={"latency_ticks": 1, "latency_prediction": True},
    )


def _serve(duration: float, send, recv) -> None:
    """The controller's side of a worker: the scenario's controller (built by a Session
    of its own), reset on the first observation, then one action per observation until
    it receives None."""
    from welch_sim.runner import Session

    sess = Session(scenario(duration))
    controller = sess.controller
    send("ready")
    obs = recv()
    controller.reset(obs, sess.task)
    while obs is not None:
        send(controller.act(obs))
        obs = recv()


def _worker(conn, duration: float) -> None:
    """The controller's process behind a pipe."""
    _serve(duration, conn.send, conn.recv)
    conn.close()


class _SpinChannel:
    """One direction of a hand-off through shared memory: the sender pickles a message
    into the buffer and then bumps a sequence number; the receiver spins on the number
    (no system call, no sleep: a waiting process keeps its core busy). x86 stores are
    seen in program order by the other core, so the payload is complete once the new
    number shows."""

    SIZE = 1 << 20  # [bytes] the largest message (an observation or action is a few kB)

    def __init__(self, shm):
        self.shm = shm
        self.head = np.ndarray((2,), dtype=np.int64, buffer=shm.buf)  # (sequence, length)
        self.body = shm.buf[16:]
        self.seen = 0

    def send(self, obj) -> None:
        data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) > self.SIZE - 16:
            raise ValueError(f"message of {len(data)} bytes exceeds the channel")
        self.body[: len(data)] = data
        self.head[1] = len(data)
        self.head[0] += 1

    def recv(self, alive):
        """The next message; ``alive()`` is asked every 2^16 spins whether the other
        side still runs (a RuntimeError if not, instead of spinning for ever)."""
        head = self.head
        spins = 0
        while head[0] == self.seen:
            spins += 1
            if not spins & 0xFFFF and not alive():
                raise RuntimeError("the other side of the channel has stopped")
        self.seen = int(head[0])
        return pickle.loads(self.body[: int(head[1])])

    def close(self) -> None:
        self.head = self.body = None
        self.shm.close()


def _spin_worker(names, duration: float) -> None:
    """The controller's process behind two :class:`_SpinChannel` (observations in,
    actions out)."""
    from multiprocessing import shared_memory

    inbox = _SpinChannel(shared_memory.SharedMemory(name=names[0]))
    outbox = _SpinChannel(shared_memory.SharedMemory(name=names[1]))
    parent = os.getppid()

    def alive():
        return os.getppid() == parent

    _serve(duration, outbox.send, lambda: inbox.recv(alive))
    inbox.close()
    outbox.close()


def run_in_process(duration: float) -> dict:
    from welch_sim.runner import run_loop

    r = run_loop(scenario(duration))
    return {
        "loop_s": r.wall_time_s,
        "controller_s": r.timing["controller"],
        "plant_s": r.timing["plant"],
        "pose": np.asarray(r.pose),
    }


def run_worker(duration: float) -> dict:
    from welch_sim.runner import Session

    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_worker, args=(there, duration), daemon=True)
    proc.start()
    sess = Session(scenario(duration))
    sess.latency = 0  # the pipe is the one-tick queue: the action applied is last tick's
    obs = sess.start()
    assert here.recv() == "ready"  # the worker's imports and set-up are not timed
    loop_s = _drive(sess, obs, here.send, here.recv)
    here.send(None)
    proc.join(timeout=30)
    return {"loop_s": loop_s, "pose": np.asarray(sess.rec["pose"][: sess.k])}


def _drive(sess, obs, send, recv) -> float:
    """The timed loop beside a worker: send tick k's observation, run the physics of
    tick k with the action received the tick before, receive the new one; [s]."""
    from controllers.latency import hold_action

    w0 = time.perf_counter()
    send(obs)  # the worker resets its controller on it, then acts on it
    pending = hold_action()
    while sess.k < sess.n:
        go_on = sess.apply(pending)  # physics of tick k beside the worker's act(obs_k)
        pending = recv()
        if not go_on:
            break
        send(sess.observe())
    return time.perf_counter() - w0


def run_spin_worker(duration: float) -> dict | None:
    """:func:`run_worker` with the hand-offs through shared memory, both sides spinning;
    None on a CPU whose stores another core may see out of order (not x86)."""
    if platform.machine().lower() not in SPIN_MACHINES:
        return None
    from multiprocessing import shared_memory

    from welch_sim.runner import Session

    blocks = [shared_memory.SharedMemory(create=True, size=_SpinChannel.SIZE) for _ in range(2)]
    try:
        for b in blocks:
            b.buf[:16] = bytes(16)
        ctx = mp.get_context("spawn")
        proc = ctx.Process(
            target=_spin_worker, args=([b.name for b in blocks], duration), daemon=True
        )
        proc.start()
        outbox, inbox = _SpinChannel(blocks[0]), _SpinChannel(blocks[1])
        sess = Session(scenario(duration))
        sess.latency = 0  # the channel is the one-tick queue, as in run_worker
        obs = sess.start()
        alive = proc.is_alive
        assert inbox.recv(alive) == "ready"
        loop_s = _drive(sess, obs, outbox.send, lambda: inbox.recv(alive))
        outbox.send(None)
        proc.join(timeout=30)
        pose = np.asarray(sess.rec["pose"][: sess.k])
        outbox.head = outbox.body = inbox.head = inbox.body = None
    finally:
        for b in blocks:
            b.close()
            b.unlink()
    return {"loop_s": loop_s, "pose": pose}


def _or_none(x: float) -> float | None:
    return None if math.isnan(x) else x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=ROUNDS)
    ap.add_argument("--duration", type=float, default=DURATION)
    ap.add_argument("--out", type=Path, default=RESULT)
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    load_at_start = list(os.getloadavg())
    run_in_process(0.5), run_worker(0.5), run_spin_worker(0.5)  # imports and first calls
    rows = []
    identical = True
    for _ in range(args.rounds):
        a = run_in_process(args.duration)
        b = run_worker(args.duration)
        c = run_spin_worker(args.duration)
        for other in (b, c):
            if other is not None:
                same = a["pose"].shape == other["pose"].shape
                identical &= same and np.array_equal(a["pose"], other["pose"])
        rows.append(
            {k: v for k, v in a.items() if k != "pose"}
            | {"worker_s": b["loop_s"], "spin_worker_s": c["loop_s"] if c else math.nan}
        )
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    ideal = (med["controller_s"] + med["plant_s"]) / max(med["controller_s"], med["plant_s"])
    out = {
        "scenario": SCENARIO,
        "duration_s": args.duration,
        "latency_ticks": 1,
        "rounds": rows,
        "in_process_loop_s": med["loop_s"],
        "worker_loop_s": med["worker_s"],
        "controller_s": med["controller_s"],
        "plant_s": med["plant_s"],
        "speedup": med["loop_s"] / med["worker_s"],
        "spin_worker_loop_s": _or_none(med["spin_worker_s"]),
        "spin_speedup": _or_none(med["loop_s"] / med["spin_worker_s"]),
        "ideal_speedup": ideal,
        "identical": bool(identical),
        "load_average_at_start": load_at_start,
        "load_average": list(os.getloadavg()),
        "cpus": os.cpu_count(),
    }
    print(json.dumps(out, indent=2))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
