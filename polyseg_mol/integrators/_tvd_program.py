"""One whole TVD run as one pure JAX function of its numbers: what batches and derivatives trace.

:func:`whole_run` gives ``run(p, y0, t_eval, t_end, cfl, max_steps,
steady_tol, separated_rate)``: the run of ``tvd-jax``, ``tvd-ssprk2-jax`` or
``tvd-ssprk3-jax`` (:mod:`._tvd_jax`) through the integration loop of
:mod:`._loop`, written with ``jax.lax`` alone (a ``lax.scan`` over the
output times, each a ``lax.while_loop`` of steps), so that it can be
``jax.vmap``-ed over parameter points and ``jax.jvp``-ed in ``p`` and
``y0``.  The step rule is that of :mod:`._tvd_jax` operation for operation:
``dt = cfl / rate``, shortened to land on each output (and on ``t_end``), the
Shu-Osher stages, the stop where the paper's criterion falls to
``steady_tol``.  So are the loop's checks, at the points where the loop
makes them: the steps are taken in calls of at most
:data:`~._tvd_jax.CHECK_EVERY` steps (ending also at an output, the steady
stop or a non-finite state), and after each call the predicted cost
(``steps + (t_end - t) max(rate, separated_rate) / cfl`` against
``max_steps``, as :meth:`~._tvd.ExplicitTVD.check_cost`), the finiteness of
the state and the steady crossing are checked.

A run that stops at the steady state (the crossing time linear in the
criterion within the last step, the state there linear between the step's
ends, as :meth:`~._tvd.ExplicitTVD.crossing` and ``state_at``) records the
outputs before the crossing and then the state at the crossing; the loop
drops the later outputs.  Arrays have fixed shapes here, so ``phi`` holds the
crossing's state at every output time at or after ``t_steady``, and
``recorded`` says how many outputs came before it: the loop's result is
``t_eval[:recorded]`` then ``t_steady``, with the states ``phi[:recorded]``
then ``phi_steady``.
"""

from __future__ import annotations

from ..model._jax import jax_modules
from ._tvd_jax import CHECK_EVERY, stage_functions

#: ``status`` of a run: finished, the state became non-finite, ``max_steps`` reached before ``t_end``,
#: the predicted cost above ``max_steps``
OK, NONFINITE, TOO_MANY_STEPS, EXPLICIT_COST = 0, 1, 2, 3


def whole_run(model, stages, has_steady):
    """The pure function of one run of the Shu-Osher ``stages`` on ``model``'s skeleton.

    Parameters
    ----------
    model : Model
        Any model of the skeleton; its numbers come from ``p`` (``model.bind(p, jnp)``).
    stages : tuple
        The Shu-Osher stages after the first forward-Euler stage (:data:`~._tvd.SSPRK3`, ...).
    has_steady : bool
        Whether the criterion is computed (a ``steady_tol`` of ``-inf`` then never stops the run).

    Returns
    -------
    callable
        ``run(p, y0, t_eval, t_end, cfl, max_steps, steady_tol, separated_rate) -> dict`` with
        ``phi`` (nt, nz, ns), ``phi_steady`` (nz, ns), ``t_steady`` (NaN without a stop), ``steady``,
        ``recorded``, ``steps``, ``status`` (:data:`OK` ...), ``t`` (the time reached), ``rate``
        (the last step rate) and ``min_phi`` (the smallest entry of the initial state, the states
        after each call of steps and the outputs, as the loop's statistic).  ``y0`` is flat or
        (nz, ns); ``t_end`` is the loop's end (``t_eval[-1]`` without a steady stop).
    """
    jax, jnp = jax_modules()
    shape = (model.nz, model.ns)

    L, step, landing = stage_functions(model, stages, has_steady)

    def run(p, y0, t_eval, t_end, cfl, max_steps, steady_tol, separated_rate):
        tol = jnp.asarray(steady_tol, dtype=jnp.float64)
        max_steps = jnp.asarray(max_steps, dtype=jnp.int64)

        def cost_fails(steps, t, rate):  # ExplicitTVD.check_cost: worst = max(rate, separated)
            worst = jnp.where(separated_rate > rate, separated_rate, rate)
            predicted = steps + (t_end - t) * worst / cfl
            return (worst > 0) & jnp.isfinite(worst) & (predicted > max_steps)

        phi0 = jnp.reshape(jnp.asarray(y0, dtype=jnp.float64), shape)
        dphi, rate, crit = L(p, phi0)
        status = jnp.where(cost_fails(0, 0.0, rate), EXPLICIT_COST, OK)
        zero = jnp.asarray(0.0, dtype=jnp.float64)
        init = dict(t=zero, phi=phi0, dphi=dphi, rate=rate, crit=crit, prev_t=zero, prev_crit=crit,
                    prev_phi=phi0, steps=jnp.int64(0), chunk=jnp.int64(0), status=status,
                    steady=(status == OK) & (crit <= tol), min_phi=jnp.min(phi0))

        def interval(c, t_stop):
            def going(c):
                new_call = (c["chunk"] == 0) & (c["steps"] >= max_steps)
                return (c["status"] == OK) & ~c["steady"] & (c["t"] < t_stop) & ~new_call

            def body(c):
                dt, t_new, land = landing(c["t"], c["rate"], cfl, t_stop)
                phi = step(p, c["phi"], c["dphi"], dt)
                dphi, rate, crit = L(p, phi)
                steps, chunk = c["steps"] + 1, c["chunk"] + 1
                bad = ~jnp.all(jnp.isfinite(phi))
                end = land | (chunk >= CHECK_EVERY) | (steps >= max_steps) | (crit <= tol) | bad
                status = jnp.where(end & cost_fails(steps, t_new, rate), EXPLICIT_COST,
                                   jnp.where(bad, NONFINITE, OK))
                return dict(t=t_new, phi=phi, dphi=dphi, rate=rate, crit=crit, prev_t=c["t"],
                            prev_crit=c["crit"], prev_phi=c["phi"], steps=steps,
                            chunk=jnp.where(end, 0, chunk), status=status,
                            steady=end & (status == OK) & (crit <= tol),
                            min_phi=jnp.where(end, jnp.minimum(c["min_phi"], jnp.min(phi)), c["min_phi"]))

            c = jax.lax.while_loop(going, body, c)
            out_of_steps = ((c["status"] == OK) & ~c["steady"] & (c["t"] < t_stop)
                            & (c["chunk"] == 0) & (c["steps"] >= max_steps))
            c = dict(c, status=jnp.where(out_of_steps, TOO_MANY_STEPS, c["status"]))
            return c, c["phi"]

        stops = jnp.concatenate([jnp.asarray(t_eval, dtype=jnp.float64), jnp.reshape(t_end, (1,))])
        c, states = jax.lax.scan(interval, init, stops)
        states = states[:-1]
        t0, t1, c0, c1 = c["prev_t"], c["t"], c["prev_crit"], c["crit"]
        t_cross = jnp.where(c0 <= tol, t0, t0 + (c0 - tol) / jnp.where(c0 == c1, 1.0, c0 - c1) * (t1 - t0))
        theta = (t_cross - t0) / jnp.where(t1 == t0, 1.0, t1 - t0)
        phi_cross = jnp.where(t_cross == t1, c["phi"], c["prev_phi"] + theta * (c["phi"] - c["prev_phi"]))
        steady = c["steady"]
        before = jnp.asarray(t_eval) < t_cross
        held = steady & ~before
        phi = jnp.where(held[:, None, None], phi_cross[None], states)
        return dict(phi=phi, phi_steady=jnp.where(steady, phi_cross, c["phi"]),
                    t_steady=jnp.where(steady, t_cross, jnp.nan), steady=steady,
                    recorded=jnp.where(steady, jnp.sum(before), before.size), steps=c["steps"],
                    status=c["status"], t=c["t"], rate=c["rate"],
                    min_phi=jnp.where(steady, jnp.minimum(c["min_phi"], jnp.min(phi_cross)), c["min_phi"]))

    return run
