//! The implicit velocity update shared by every body of every plant.
//!
//! One sub-step of length `h` for a body of inertia `m` under a smooth force `f` (evaluated at
//! the start of the sub-step) and a friction `F(v)` (evaluated at the end) is backward Euler in
//! the velocity: `m·(v⁺ − v)/h = f − F(v⁺)`. Writing `v_free = v + h·f/m`, the new velocity is the
//! root of `φ(v) = (m/h)·(v − v_free) + F(v)`. Friction is bounded apart from its viscous part and
//! `m/h` dominates any negative (Stribeck) slope at 20 kHz, so `φ` changes sign once: bracket
//! the root and refine it with the Illinois variant of regula falsi. Position then follows with
//! `q⁺ = q + h·v⁺` (semi-implicit, symplectic Euler for the rigid-body part).

/// Most refinements a root takes; the bracket halves at least every other step, so this is ample.
const MAX_ITERATIONS: usize = 100;

/// Solves `(m/h)·(v − v_free) + friction(v) = 0` for `v`. `inertia_over_h` must be > 0.
pub fn solve_velocity(inertia_over_h: f64, v_free: f64, friction: impl Fn(f64) -> f64) -> f64 {
    let phi = |v: f64| inertia_over_h * (v - v_free) + friction(v);
    let f0 = phi(v_free);
    if f0 == 0.0 {
        return v_free;
    }
    // Walk against the friction until the sign flips: the first guess is where friction of
    // the size found at v_free would put the root.
    let mut step = -f0 / inertia_over_h;
    let (mut a, mut fa) = (v_free, f0);
    let (mut b, mut fb) = (v_free + step, phi(v_free + step));
    let mut expansions = 0;
    while fb.signum() == fa.signum() && fb != 0.0 && expansions < 60 {
        (a, fa) = (b, fb);
        step *= 2.0;
        b = v_free + step;
        fb = phi(b);
        expansions += 1;
    }
    if fb == 0.0 || fb.signum() == fa.signum() {
        return b;
    }
    // Illinois: (a, fa) and (b, fb) keep opposite signs, b is the newest point.
    for _ in 0..MAX_ITERATIONS {
        let c = (a * fb - b * fa) / (fb - fa);
        let fc = phi(c);
        let converged =
            (c - b).abs() <= 1e-13 * (1.0 + c.abs()) || (c - a).abs() <= 1e-13 * (1.0 + c.abs());
        if fc == 0.0 || converged {
            return c;
        }
        if fc.signum() == fb.signum() {
            fa *= 0.5;
        } else {
            (a, fa) = (b, fb);
        }
        (b, fb) = (c, fc);
    }
    (a * fb - b * fa) / (fb - fa)
}
