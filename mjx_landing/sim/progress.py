"""Progress from inside the compiled rollout loop.

A chunk of rollouts is one XLA program that runs for minutes; nothing returns to Python
until it ends. `report` puts a host callback into the loop: every `PERIOD_TICKS` control
ticks (one simulated second) the program hands the simulated time and the failure flags
of its rollouts to the active `Progress`, which draws a bar on a terminal and otherwise
prints one plain line at most every `LINE_EVERY_S` seconds (logs). Without an active
`Progress` (tests, gradients, replays) the callback does nothing.

The callback is a `jax.pure_callback` with ``vmap_method="expand_dims"``: under the
batch's vmap it is called once with the whole batch (per device), not once per rollout.
Its result, zeros, is added to a metric accumulator, so that XLA keeps the call and the
metrics stay bit for bit what they were.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from typing import TextIO

import numpy as np

__all__ = ["LINE_EVERY_S", "PERIOD_TICKS", "Progress", "active", "heartbeat", "report"]

#: Control ticks (1 kHz) between two reports: one simulated second.
PERIOD_TICKS = 1000
#: Fewest seconds between two plain progress lines (a log, not a terminal).
LINE_EVERY_S = 10.0

_lock = threading.Lock()
_active: Progress | None = None


class Progress:
    """Progress of one chunk: ``rollouts`` walks of ``sim_seconds`` each.

    Use as a context manager around the chunk's program call. ``stream``: where it
    writes (default stderr); a terminal gets a tqdm bar, anything else plain lines.
    """

    def __init__(
        self,
        rollouts: int,
        sim_seconds: float,
        label: str = "chunk",
        *,
        stream: TextIO | None = None,
        line_every_s: float = LINE_EVERY_S,
        bar: bool | None = None,
    ):
        self.rollouts = int(rollouts)
        self.sim_seconds = float(sim_seconds)
        self.label = label
        self.stream = stream or sys.stderr
        self.line_every_s = float(line_every_s)
        self.bar = self.stream.isatty() if bar is None else bar
        self.t_sim = 0.0
        self.failed = 0
        self.reports = 0
        self.lines = 0
        self._t0 = time.perf_counter()
        self._last_line = -math.inf
        self._tqdm = None

    # -- context: the chunk's program runs inside
    def __enter__(self) -> Progress:
        global _active
        with _lock:
            _active = self
        self._t0 = time.perf_counter()
        if self.bar:
            from tqdm import tqdm

            self._tqdm = tqdm(
                total=round(self.sim_seconds, 1), unit="sim-s", desc=self.label,
                file=self.stream, leave=False,
            )  # fmt: skip
        return self

    def __exit__(self, *exc) -> None:
        global _active
        with _lock:
            if _active is self:
                _active = None
        if self._tqdm is not None:
            self._tqdm.close()

    # -- fed by the compiled loop
    def update(self, t_sim: np.ndarray, failed: np.ndarray) -> None:
        """One report: the simulated time and failure flags of (one device's part of)
        the batch."""
        with _lock:
            self.reports += 1
            self.t_sim = max(self.t_sim, float(np.max(t_sim)) if np.size(t_sim) else 0.0)
            self.failed = max(self.failed, int(np.sum(failed)))
        self._show()

    def status(self) -> str:
        """``label: 7.0/19.5 s simulated, 3 of 64 failed, 2.1 sim-s/s, ETA 6 s``."""
        wall = max(time.perf_counter() - self._t0, 1e-9)
        rate = self.t_sim / wall
        eta = (self.sim_seconds - self.t_sim) / rate if rate > 0 else math.inf
        eta_s = f"{eta:.0f} s" if math.isfinite(eta) else "?"
        return (
            f"{self.label}: {self.t_sim:.1f}/{self.sim_seconds:.1f} s simulated, "
            f"{self.failed} of {self.rollouts} failed so far, "
            f"{rate * self.rollouts:.1f} sim-s/s, ETA {eta_s}"
        )

    def _show(self) -> None:
        if self._tqdm is not None:
            self._tqdm.n = round(self.t_sim, 1)
            self._tqdm.set_postfix_str(f"{self.failed} failed", refresh=True)
            return
        now = time.perf_counter()
        if now - self._last_line >= self.line_every_s:
            self._last_line = now
            self.lines += 1
            print(self.status(), file=self.stream, flush=True)


@contextlib.contextmanager
def heartbeat(what: str, *, enabled: bool = True, every_s: float = 30.0, stream=None):
    """While the block runs (a compile, say: minutes without output), print
    ``what ... N s`` every ``every_s`` seconds, so a log shows the run is alive."""
    stream = stream or sys.stderr
    done = threading.Event()
    t0 = time.perf_counter()

    def beat():
        while not done.wait(every_s):
            print(f"{what} ... {time.perf_counter() - t0:.0f} s", file=stream, flush=True)

    th = threading.Thread(target=beat, daemon=True) if enabled else None
    if th is not None:
        th.start()
    try:
        yield
    finally:
        done.set()
        if th is not None:
            th.join()


def active() -> Progress | None:
    """The `Progress` the running chunk reports to, if any."""
    return _active


def _host(t_sim, failed):
    p = _active
    if p is not None:
        p.update(np.asarray(t_sim), np.asarray(failed))
    # under vmap an unbatched argument arrives with a batch axis of 1 (expand_dims)
    return np.zeros(np.broadcast_shapes(np.shape(t_sim), np.shape(failed)), np.float32)


def report(tick, t_sim, failed):
    """In the loop: every `PERIOD_TICKS` ticks (``tick`` is the unbatched tick index),
    send ``t_sim`` and ``failed`` of each rollout to the host. Returns a float32 zero (of
    their broadcast shape) to add to an accumulator (see the module docstring)."""
    import jax
    import jax.numpy as jnp

    shape = jnp.broadcast_shapes(jnp.shape(t_sim), jnp.shape(failed))
    zero = jnp.zeros(shape, jnp.float32)

    def send(args):
        t, f = args
        shape = jax.ShapeDtypeStruct(jnp.broadcast_shapes(jnp.shape(t), jnp.shape(f)), jnp.float32)
        return jax.pure_callback(_host, shape, t, f, vmap_method="expand_dims")

    return jax.lax.cond(
        tick % PERIOD_TICKS == PERIOD_TICKS - 1, send, lambda args: zero, (t_sim, failed)
    )
