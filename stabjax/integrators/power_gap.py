"""The implicit Euler equation of one power-gap component, solved in a few Newton steps.

For a component ẋ_j = drift + b·u_c whose control has the form
u_c = offset − gain·{{x_j}^l − X}^q (:class:`stabjax.control_forms.ControlForm`), implicit
Euler's equation for z = x_j(t + h) is

    z + H {{z}^l − X}^q = A,    H = h·b·gain ≥ 0,  A = x_j + h(drift + b·offset).

Why not Newton in z: the left side has infinite slope at z0 = {X}^{1/l}, the zero of the control
(q < 1: ``{·}^q`` is not Lipschitz), and in the stiff regime the root hugs z0, so Newton in z
crawls and a bracketing method needs ~50 halvings (the former bisection). In the normalized
control w = {{z}^l − X}^q the equation reads

    S(w) = {X + {w}^{1/q}}^{1/l} + H w − A = 0,

where 1/q ≥ 1 makes {w}^{1/q} flat, not steep, at w = 0: S is increasing with S' ≥ H, and Newton
converges in a few steps from the bound min(|w_A|, |A − z0|/H) toward w = 0; the iterations stop
once every root of the batch has converged (a converged root's iteration is a fixed point, so the
result is that of all ``iterations``; a ``while_loop``, so the solve is forward-, not
reverse-differentiable). What is left steep is z = 0 when l > 1 ({ζ}^{1/l}); it lies between z0
and A only when they differ in sign (the target flips sign with the previous component's 2-cycle),
and there the bracket is cut at z = 0 to the side that holds the root and the step near z = 0 is
taken as a Newton step in z, which is smooth there. Out-of-bracket steps are bisected. The result
is returned as z = A − H w, exact at w = 0 (the control's zero is a fixed point, no 2-cycle).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..signed_power import special_exponent, spow

#: Newton iterations per implicit component (see ``benchmarks/RESULTS.md`` for how it was chosen)
NEWTON_ITERATIONS = 7
#: of which the first ones may step in z near z = 0
NEAR_ZERO_ITERATIONS = 2


def _power_slope(value, base, exponent):
    """d/dbase {base}^exponent = exponent |base|^(exponent-1), from value = {base}^exponent."""
    nonzero = base != 0
    ratio = value / jnp.where(nonzero, base, 1.0)
    at_zero = jnp.where(exponent > 1, 0.0, jnp.where(exponent == 1, 1.0, jnp.inf))
    return exponent * jnp.where(nonzero, ratio, at_zero)


def _square_root_gap(A, H, target):
    """The root for inner 1 and outer 1/2 in closed form. With s = {z − X}^{1/2} the equation is
    s|s| + H s = c, c = A − X: sign(s) = sign(c) and |s| = 2|c|/(H + sqrt(H² + 4|c|)), the form of the
    quadratic's root without cancellation; z = A − H s as the Newton solve returns it. H² overflows
    beyond H ≈ 1e154 in float64 (1e19 in float32), far beyond any h·gain of a simulation."""
    c = A - target
    magnitude = jnp.abs(c)
    s = jnp.sign(c) * (2 * magnitude) / (H + jnp.sqrt(H * H + 4 * magnitude))
    return A - H * s


def solve_power_gap(A, H, inner, target, outer, iterations: int = NEWTON_ITERATIONS):
    """The root z of z + H{{z}^inner − target}^outer = A, for H > 0 (see the module docstring).

    All arguments are arrays of one shape (or broadcast); ``iterations`` is static. Where
    H <= 0 the result is meaningless and the caller selects another value. With inner 1 and outer
    1/2 compiled in (the unicycle's phase 2 at κ1 = -1/2) the equation is a quadratic in
    {z − X}^{1/2}, solved in closed form (:func:`_square_root_gap`): no iterations.
    """
    dtype = jnp.result_type(A)
    eps = jnp.finfo(dtype).eps
    safe_H = jnp.where(H > 0, H, 1.0)
    # the rule of the signed powers' special exponents: 1 + κ1 computed from parameters may miss 1/2 by rounding
    if special_exponent(inner) == 1.0 and special_exponent(outer) == 0.5:
        return _square_root_gap(A, safe_H, target)
    z0 = spow(target, 1 / inner)  # the zero of the control, w = 0
    w_A = spow(spow(A, inner) - target, outer)  # w at z = A: S(w_A) = H w_A, S(0) = z0 - A
    lo, hi = jnp.minimum(0.0, w_A), jnp.maximum(0.0, w_A)
    # z = 0 lies between z0 and A: cut the bracket there, on the side that holds the root
    crosses = jnp.sign(z0) * jnp.sign(A) < 0
    w_cut = jnp.clip(spow(-target, outer), lo, hi)
    S_cut = safe_H * w_cut - A
    lo = jnp.where(crosses & (S_cut < 0), w_cut, lo)
    hi = jnp.where(crosses & (S_cut > 0), w_cut, hi)
    # both w_A and (A - z0)/H bound the root from the w_A side; start at the nearer one, or at the
    # cut z = 0 when there is one (the Newton step in z is smooth there, see below)
    w_linear = (A - z0) / safe_H
    w = jnp.clip(jnp.where(jnp.abs(w_linear) < jnp.abs(w_A), w_linear, w_A), lo, hi)
    w = jnp.where(crosses & (inner > 1), w_cut, w)

    def newton(state, near_zero_steps):
        w, lo, hi, best_w, best_S, _ = state
        power = spow(w, 1 / outer)
        zeta = target + power
        z = spow(zeta, 1 / inner)
        S = z + safe_H * w - A
        lo = jnp.where(S < 0, jnp.maximum(lo, w), lo)
        hi = jnp.where(S > 0, jnp.minimum(hi, w), hi)
        # keep the best point: a bisection after convergence (a candidate outside the bracket
        # by rounding) must not undo it
        improved = jnp.abs(S) <= best_S
        best_w, best_S = jnp.where(improved, w, best_w), jnp.where(improved, jnp.abs(S), best_S)
        dz_dw = _power_slope(z, zeta, 1 / inner) * _power_slope(power, w, 1 / outer)
        newton_w = w - S / (dz_dw + safe_H)
        candidate = newton_w
        if near_zero_steps:
            # for l > 1 the map w -> z is steep near z = 0: a Newton step in z (S'(z) = 1 + H dw/dz),
            # mapped to w
            z_step = z - S / (1 + safe_H / dz_dw)
            newton_z = spow(spow(z_step, inner) - target, outer)
            near_zero = (inner > 1) & (jnp.abs(z) < 0.5 * jnp.abs(z0))
            candidate = jnp.where(near_zero, newton_z, newton_w)
        inside = jnp.isfinite(candidate) & (candidate >= lo) & (candidate <= hi)
        converged = jnp.abs(S) <= 4 * eps * (jnp.abs(z) + jnp.abs(A))
        w = jnp.where(converged, w, jnp.where(inside, candidate, 0.5 * (lo + hi)))
        # whether the next point is a Newton step from the best one (then it is the better guess)
        return (w, lo, hi, best_w, best_S, improved & (inside | converged)), converged

    def iterate(state, done, count, near_zero_steps):
        # an iteration that found |S| converged leaves the state a fixed point (w kept, the bracket
        # and the best point idempotent), so the loop stops once every root has: the same result as
        # ``count`` iterations. Under vmap the loop runs while any trajectory is not done and keeps
        # the done ones as they are
        def cond(carry):
            i, _, done = carry
            return (i < count) & ~jnp.all(done)

        def body(carry):
            i, state, _ = carry
            state, converged = newton(state, near_zero_steps)
            return i + 1, state, converged

        _, state, done = jax.lax.while_loop(cond, body, (0, state, done))
        return state, done

    # loops, not an unrolled chain: XLA would otherwise fuse the iterations and recompute each
    # one's powers in every consumer (measured 4x slower at 6 iterations). The steps in z near
    # z = 0 cost two more powers and are needed only early (a crossing starts at z = 0)
    state = (w, lo, hi, w, jnp.full_like(w, jnp.inf), jnp.zeros(jnp.shape(w), bool))
    hybrid = min(iterations, NEAR_ZERO_ITERATIONS)
    state, done = iterate(state, jnp.zeros(jnp.shape(w), bool), hybrid, True)
    state, _ = iterate(state, done, iterations - hybrid, False)
    w, _, _, best_w, _, newton_from_best = state
    w = jnp.where(newton_from_best, w, best_w)
    return A - safe_H * w
