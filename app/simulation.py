"""The run loop: a small Simulation that owns the solver, the stop time and callbacks on
schedules (Oceananigans style).  The solver knows nothing about output."""
from __future__ import annotations

import math
import sys
import time


class IterationInterval:
    """Fires every n steps (and at step 0)."""

    def __init__(self, n: int):
        self.n = max(1, int(n))

    def __call__(self, sim) -> bool:
        return sim.solver.step_count % self.n == 0


class TimeInterval:
    """Fires at the first step at or after each multiple of `interval` of simulated time."""

    def __init__(self, interval: float, start: float = 0.0):
        self.interval = float(interval)
        self.next = float(start)

    def __call__(self, sim) -> bool:
        if sim.solver.t + 1e-12 >= self.next:
            # the next multiple strictly after t
            k = math.floor((sim.solver.t + 1e-12) / self.interval) + 1
            self.next = k * self.interval
            return True
        return False


class WallInterval:
    """Fires at the first step after each `seconds` of wall-clock time."""

    def __init__(self, seconds: float):
        self.seconds = float(seconds)
        self.last = time.perf_counter()

    def __call__(self, sim) -> bool:
        now = time.perf_counter()
        if now - self.last >= self.seconds:
            self.last = now
            return True
        return False


class BlowUp(RuntimeError):
    """The run stopped on a diagnostic (NaN, escaped particles, CG failures)."""


class Simulation:
    """Steps the solver to stop_time, calling each callback when its schedule fires.

    callbacks: {name: (callable(sim), schedule)}; `finalizers` run once at the end (also
    after a blow-up, so the last good state is kept)."""

    # a speed this many times the free fall over the domain's height is a blow-up: gravity
    # alone gives no particle more than sqrt(2 g L_y) in the domain (measured: the open-end hump
    # at Courant 0.1 with near_surface_expansion 1 threw one particle after another at
    # 10-70 m/s and went on at dt 1e-11 s for 2,000 steps, 3e11 m/s, before one left the box)
    SPEED_LIMIT_OVER_FREE_FALL = 10.0

    def __init__(self, solver, stop_time: float, max_cg_failures: int = 10):
        self.solver = solver
        self.speed_limit = self.free_fall_speed_limit(solver)
        self.stop_time = float(stop_time)
        self.callbacks: dict = {}
        self.finalizers: list = []
        self.last_info = None
        self.max_cg_failures = max_cg_failures
        self.cg_failures_in_row = 0
        self.cg_failures_total = 0
        self.wall_start = None
        self.wall_time = 0.0
        self.stop_reason = None
        self.stop_requested = False
        self.stop_signal = 0
        self.dt_cut_steps = 0

    @classmethod
    def free_fall_speed_limit(cls, solver) -> float:
        """SPEED_LIMIT_OVER_FREE_FALL sqrt(2 g L_y), L_y the domain's height; inf where the
        solver has no gravity or domain (a test double)."""
        g = getattr(getattr(solver, "params", None), "g", 0.0)
        dom = getattr(solver, "domain", None)
        if not g or dom is None:
            return math.inf
        return cls.SPEED_LIMIT_OVER_FREE_FALL * math.sqrt(2.0 * g * (dom[3] - dom[2]))

    def add_callback(self, name, fn, schedule):
        self.callbacks[name] = (fn, schedule)

    def checkpoint_state(self) -> dict:
        """The loop's own state (schedules, counters, wall time) for a checkpoint."""
        return {"wall_time": self.wall_time, "cg_failures_in_row": self.cg_failures_in_row,
                "dt_cut_steps": self.dt_cut_steps,
                "cg_failures_total": self.cg_failures_total,
                "schedules": {name: sched.next for name, (fn, sched) in self.callbacks.items()
                              if isinstance(sched, TimeInterval)}}

    def restore_state(self, d: dict):
        self.wall_time = float(d["wall_time"])
        self.cg_failures_in_row = int(d["cg_failures_in_row"])
        self.cg_failures_total = int(d["cg_failures_total"])
        self.dt_cut_steps = int(d.get("dt_cut_steps", 0))
        for name, nxt in d.get("schedules", {}).items():
            if name in self.callbacks and isinstance(self.callbacks[name][1], TimeInterval):
                self.callbacks[name][1].next = float(nxt)

    def _fire(self):
        for fn, schedule in list(self.callbacks.values()):
            if schedule(self):
                fn(self)

    def check_health(self, info):
        """NaN checker and CG watchdog: raise BlowUp with a diagnostic."""
        if not math.isfinite(info.max_speed) or not math.isfinite(info.cg_residual):
            raise BlowUp(f"NaN at step {info.step}, t = {info.t:.6g} s "
                         f"(max speed {info.max_speed}, CG residual {info.cg_residual})")
        if info.max_speed > self.speed_limit:
            raise BlowUp(f"a particle at {info.max_speed:.3g} m/s at step {info.step}, "
                         f"t = {info.t:.6g} s: more than {self.SPEED_LIMIT_OVER_FREE_FALL:g} "
                         f"times the free fall over the domain's height "
                         f"({self.speed_limit:.3g} m/s in all); the step is unstable (try a "
                         f"smaller 'courant' or 'dt', or the default scheme settings)")
        if not info.cg_converged:
            self.cg_failures_in_row += 1
            self.cg_failures_total += 1
            if self.cg_failures_in_row >= self.max_cg_failures:
                raise BlowUp(f"CG did not converge for {self.cg_failures_in_row} steps in a row "
                             f"(last residual {info.cg_residual:.3g} after "
                             f"{info.cg_iterations} iterations) at t = {info.t:.6g} s")
        else:
            self.cg_failures_in_row = 0
        if getattr(info, "dt_cut", False):
            if self.dt_cut_steps == 0:
                print(f"isph: warning: at t = {info.t:.6g} s the fixed dt is above the stability "
                      f"limit; this step and any like it are cut to the limit ({info.dt:.3g} s "
                      f"now; the log's dt column has each step, summary.json the count)",
                      file=sys.stderr)
            self.dt_cut_steps += 1

    def run(self):
        from kernels.solver import SolverError
        self.wall_start = time.perf_counter() - self.wall_time
        try:
            if self.solver.step_count == 0:
                self._fire()
            while self.solver.t < self.stop_time - 1e-12 and not self.stop_requested:
                try:
                    # the last step may pass stop_time by less than a step: cutting it
                    # short to land on stop_time was tried, and a step 14 times shorter than
                    # the one before multiplied the tank's kinetic energy by 14 (the PPE's
                    # density-error source goes as 1/dt^2)
                    info = self.solver.step()
                except SolverError as e:
                    raise BlowUp(f"step {self.solver.step_count + 1}, t = {self.solver.t:.6g} s: {e}")
                self.check_health(info)
                self.last_info = info
                self.wall_time = time.perf_counter() - self.wall_start
                self._fire()
            self.stop_reason = "interrupted" if self.stop_requested else "finished"
        except BlowUp as e:
            self.stop_reason = f"blow-up: {e}"
            raise
        finally:
            self.wall_time = time.perf_counter() - self.wall_start
            for fn in self.finalizers:
                fn(self)
