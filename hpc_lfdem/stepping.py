"""What a time step does, as two objects the Simulation holds: the scheme (which forces a
solve takes and how dt is chosen) and the integrator (how the system moves with the solves).

- Explicit (LF-DEM's, `run.scheme = "explicit"`): the solve at the step's start with the
  springs and repulsion as they are; dt from the rule (Simulation.time_step), which takes the
  contact slip of the previous step.
- Implicit (`run.scheme = "implicit"`): springs and repulsion at the end of a step of length
  dt, which therefore enters the solve; dt is chosen from the previous step's velocities and
  the solve repeated with a shorter one when the new velocities allow less than 2/3 of it.
- Euler: positions, shift and histories advance with the start's solution.
- Midpoint: a half step with it, a solve at the midpoint, the full step with that one.
"""
from __future__ import annotations


class Explicit:
    def start(self, sim, dt: float | None, fraction: float):
        """(dt, the first solve, what finish needs)."""
        sol = sim.solve()
        return (sim.time_step(sol) if dt is None else dt), sol, None

    def solve_at(self, sim, dt: float):
        """A further solve of the step (the midpoint's)."""
        return sim.solve()

    def finish(self, sim, use, memo) -> None:
        pass


class Implicit:
    def start(self, sim, dt: float | None, fraction: float):
        if dt is not None:
            raise ValueError("step(dt=...) needs run.scheme = 'explicit'")
        dt = sim.dt_next if sim.dt_next is not None else sim.time_step(
            sim.solve(stresses=False))
        sol = sim.solve(dt=fraction * dt)
        allowed = sim.time_step(sol)
        if dt > 1.5 * allowed:
            dt = allowed
            sol = sim.solve(dt=fraction * dt)
        return dt, sol, (allowed, sol)

    def solve_at(self, sim, dt: float):
        return sim.solve(dt=0.5 * dt)

    def finish(self, sim, use, memo) -> None:
        allowed, first = memo
        sim.dt_next = allowed if use is first else sim.time_step(use, sim.state)


class Euler:
    fraction = 1.0          # of the step that the solves' implicit terms span
    returns_start = True    # advance returns the scheme's first solve (else another)

    def advance(self, sim, scheme, sol, dt: float):
        """Move the system by dt; returns the solution that moved it."""
        sim._advance(sim.pos.copy(), sim.pos_all, sol, dt, sim.shift)
        return sol


class Midpoint:
    fraction = 0.5
    returns_start = False

    def advance(self, sim, scheme, sol, dt: float):
        pos0, xi0, state0 = sim.pos.copy(), sim.xi.copy(), sim.state.copy()
        shift0, pos_all0 = sim.shift, sim.pos_all
        sim._advance(pos0, pos_all0, sol, 0.5 * dt, shift0)
        use = scheme.solve_at(sim, dt)
        sim.xi[:], sim.state[:] = xi0, state0
        sim._advance(pos0, sim.pos_all, use, dt, shift0)
        return use


def scheme(scene):
    return Implicit() if scene.run.scheme == "implicit" else Explicit()


def integrator(scene):
    return Midpoint() if scene.run.integrator == "midpoint" else Euler()
