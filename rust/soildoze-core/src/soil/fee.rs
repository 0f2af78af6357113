//! The Fundamental Equation of Earthmoving (FEE) for a flat blade in sloped terrain
//! (seed, section 1, equations FEE and FEE_coeff), with the Vortex heuristics of the seed's
//! "Heuristic Modifications to FEE" section.
//!
//! Every force here is per unit blade width (N/m) and is the force of the tool on the soil;
//! the force on the blade is its negative. Angles are radians:
//!
//! | symbol | field | meaning |
//! |---|---|---|
//! | `d` | `depth` | cut depth perpendicular to the surface, m |
//! | `rho` | `blade_angle` | blade angle with respect to the surface |
//! | `alpha` | `surface_angle` | surface inclination, positive rising ahead of the blade |
//! | `phi` | `friction_angle` | soil internal friction angle |
//! | `c` | `cohesion` | soil cohesion, Pa |
//! | `gamma` | `unit_weight` | soil moist unit weight, N/m^3 |
//! | `delta` | `tool_friction_angle` | soil-tool friction angle (signed after smoothing) |
//! | `c_a` | `adhesion` | soil-tool adhesion, Pa (signed after smoothing) |
//! | `Q` | `surcharge` | surcharge force on the wedge, N/m |
//!
//! # The failure angle
//! `beta* = argmin N_gamma` over the admissible interval, where `sin(beta)`,
//! `sin(alpha + phi + beta)`, `cot(rho) + cot(beta)` (i.e. `sin(rho + beta)`) and
//! `sin(delta + rho + phi + beta)` are all positive. On that interval the sign of
//! `dN_gamma/dbeta` is the sign of
//! `h(beta) = sin(beta) sin(rho + beta) sin(delta + rho - alpha)
//!          - sin(rho) sin(alpha + phi + beta) sin(delta + rho + phi + beta)`,
//! which product-to-sum identities turn into `2h = A + B cos(2 beta) + C sin(2 beta)`:
//! a sinusoid in `2 beta`, so it has a single sign change on an interval shorter than pi
//! and `N_gamma` has a single minimum. With `u = cot(beta)` it is the quadratic
//! `2h / sin^2(beta) = (A + B) u^2 + 2 C u + (A - B)`, whose root is the closed form of
//! `beta*` (the sloped-terrain generalisation of McKyes' eq. 6.33). The solver brackets
//! the root by the signs of `h` at the interval's ends (a boundary minimum where they
//! agree), takes the stable quadratic root, polishes it by Newton steps kept inside the
//! bracket, and falls back to bisection on `h` if round-off ever puts it outside: about
//! 170 ns an evaluation, to 1e-12 rad or better.
//!
//! # The physical domain
//! `0 < rho < pi`, `-pi/2 < alpha < pi/2`, `0 <= phi < pi/2`, `c, gamma, Q >= 0`, and for a
//! meaningful wedge `rho > alpha` (the blade meets the surface ahead of its edge). Every
//! finite input gives a finite force; see [`fee`] and the clamps below.
//!
//! # The singular case and continuity
//! Where no `beta` is admissible (`delta + rho + phi >= pi`), the seed's fallback
//! `F = C2 (d + D0)` applies (below `d = D0` ramped to 0, see below). Approaching that
//! boundary from the admissible side the admissible interval shrinks to nothing and
//! `N_gamma` (so `F`) grows without bound. We therefore use the fallback as a cap
//! everywhere: `F = min(F_fee, F_fallback(d))`, with `F_fee = +inf` where no `beta` is
//! admissible. A minimum of two continuous functions is continuous, so `F` has no jump at
//! the boundary, and it is finite everywhere. This needs `F_fee -> +inf` at the boundary,
//! which holds whenever the soil has weight: `N_gamma` grows like `1/eps^2` there, the
//! (possibly negative) adhesion term only like `1/eps`. `F` is also kept `>= 0`: the tool
//! pushes the wedge; a negative total would mean it fails without a push. `singular`
//! reports that the fallback branch is the active one. A surface falling away steeper
//! than `phi` (`alpha < -phi`) cannot hold a wedge at all; we evaluate it as `alpha =
//! -phi`, which keeps `F` continuous in `alpha` (the admissible interval would otherwise
//! close at `N_gamma = 0`, far below the fallback).
//!
//! # Departures from the seed
//! - **Failure angle at small `phi`.** `argmin N_gamma` is the seed's (McKyes') choice
//!   because friction sets the failure surface. As `phi -> 0` that stops holding: `N_gamma`
//!   loses its interior minimum (at `phi = 0` it is constant for a smooth wall and rises
//!   from `beta = 0` for a rough one), `beta*` runs to 0 and `N_c ~ 1/beta` to infinity, so
//!   a cohesive soil hit the cap (flagged singular with `delta + rho + phi` far below pi).
//!   From `phi >= SEED_WEDGE_MIN_FRICTION` (5 deg) the FEE keeps the seed's `beta*`
//!   exactly; at `phi = 0` it takes the angle of least total force (the upper-bound
//!   principle; closed form, see `least_force_beta`), which gives Tresca's
//!   `gamma d^2 / 2 + 2 c d` on a smooth vertical wall; between, `beta` moves from one to
//!   the other with a smoothstep weight in `phi`, so `F` is continuous in `phi`.
//!   [`failure_wedge`] stays the seed's `argmin N_gamma`; [`fee_wedge`] is the FEE's.
//!   A surface falling ahead at `alpha -> -phi` degenerates the same way, `alpha + phi`
//!   playing `phi`'s part (`beta* -> 0`, `N_c -> inf`: a blade cutting the far flank of a
//!   dumped pile met 5e14 N/m of cohesion term and the cap), so the blend's weight is of
//!   `min(phi, alpha + phi)`: the seed's wedge wherever both are at least 5 deg.
//! - **Direction of the soil-tool friction.** The seed smooths `delta` and `c_a` with
//!   `tanh(-C1 v.i_b)`, the blade's velocity along its own face, which changes sign where
//!   the face passes vertical although the wedge still slides up it: the friction flipped
//!   and the force halved between 89 and 91 deg. What sets the friction's direction is the
//!   wedge's sliding relative to the blade, so [`moving_tool_friction`] uses that
//!   ([`wedge_sliding_velocity`]; the tanh is the seed's).
//! - **Fallback at small depth.** The seed's `C2 (d + D0)` is `C2 D0` at `d = 0+` (250 kN/m
//!   with the defaults), a jump from no contact. Below `D0` the fallback is the line from 0
//!   to its value at `D0`, `2 C2 d` ([`SingularFallback::force`]); as it is also the cap,
//!   `F -> 0` as `d -> 0` in every regime (a surcharge `Q N_Q` included).

use std::f64::consts::{FRAC_PI_2, PI};

use super::table::PiecewiseLinear;

/// Geometry and soil of one FEE evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeeInput {
    /// Cut depth perpendicular to the surface `d`, m. `d <= 0` is no contact.
    pub depth: f64,
    /// Blade angle with respect to the surface `rho`, rad, in (0, pi).
    pub blade_angle: f64,
    /// Surface angle `alpha`, rad, in (-pi/2, pi/2).
    pub surface_angle: f64,
    /// Soil internal friction angle `phi`, rad, in [0, pi/2).
    pub friction_angle: f64,
    /// Soil cohesion `c`, Pa, >= 0.
    pub cohesion: f64,
    /// Soil moist unit weight `gamma`, N/m^3, >= 0.
    pub unit_weight: f64,
    /// Soil-tool friction angle `delta`, rad, in (-pi/2, pi/2) (negative after the
    /// velocity smoothing when the soil slides down the blade).
    pub tool_friction_angle: f64,
    /// Soil-tool adhesion `c_a`, Pa (signed like `delta`).
    pub adhesion: f64,
    /// Surcharge force on the wedge `Q`, N/m, >= 0.
    pub surcharge: f64,
}

/// The seed's singular-case reaction `F = C2 (d + D0)`, ramped to 0 below `d = D0`
/// ([`SingularFallback::force`]), also the cap of the regular branch (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularFallback {
    /// `C2`, N/m per m of depth (N/m^2).
    pub force_per_depth: f64,
    /// `D0`, m.
    pub depth_offset: f64,
}

impl SingularFallback {
    /// The fallback force at depth `d > 0`, N/m: the seed's `C2 (d + D0)` from `d = D0`
    /// on, and below it the line from 0 to that value, `2 C2 d`, so that the force goes
    /// to 0 with the depth (the seed's form is `C2 D0` at `d = 0+`, a jump from no contact).
    pub fn force(&self, depth: f64) -> f64 {
        let (c2, d0) = (self.force_per_depth, self.depth_offset);
        if depth >= d0 {
            c2 * (depth + d0)
        } else {
            2.0 * c2 * depth
        }
    }
}

impl Default for SingularFallback {
    /// `C2 = 5 MN/m^2`, `D0 = 0.05 m`: several times the largest regular FEE force of the
    /// physical domain at 1 m depth (c = 200 kPa gives about 1 MN/m), so the cap only binds
    /// near the singularity.
    fn default() -> Self {
        Self { force_per_depth: 5.0e6, depth_offset: 0.05 }
    }
}

/// The failure wedge of least resistance: `beta*` and the FEE factors there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FailureWedge {
    /// Failure angle `beta*`, rad.
    pub beta: f64,
    /// Weight factor `N_gamma`.
    pub n_gamma: f64,
    /// Cohesion factor `N_c`.
    pub n_c: f64,
    /// Surcharge factor `N_Q`.
    pub n_q: f64,
    /// Adhesion factor `N_ca`.
    pub n_ca: f64,
}

/// Result of one FEE evaluation, per unit blade width.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FeeOutput {
    /// Tool force on the soil `F`, N/m (>= 0 for physical inputs).
    pub force: f64,
    /// Its component along travel, `F sin(rho + delta - alpha)`, N/m.
    pub fx: f64,
    /// Its upward component, `F cos(rho + delta - alpha)`, N/m.
    pub fz: f64,
    /// Failure angle `beta*`, rad (0 where no `beta` is admissible).
    pub beta: f64,
    /// `N_gamma` at `beta*` (0 where no `beta` is admissible).
    pub n_gamma: f64,
    /// `N_c` at `beta*`.
    pub n_c: f64,
    /// `N_Q` at `beta*`.
    pub n_q: f64,
    /// `N_ca` at `beta*`.
    pub n_ca: f64,
    /// True where the singular fallback ([`SingularFallback::force`]) gives the force.
    pub singular: bool,
}

/// Keep `beta*` this far inside the open admissible interval, so that every factor stays
/// finite (and `0 * N` is 0, never NaN) at a boundary minimum.
const BOUNDARY_MARGIN: f64 = 1e-12;
/// Stop polishing `beta*` when the bracket or the Newton step is below this, rad.
const BETA_TOL: f64 = 1e-13;

/// The FEE factors at failure angle `beta` (equation FEE_coeff).
pub fn factors(beta: f64, blade_angle: f64, surface_angle: f64, phi: f64, delta: f64) -> FailureWedge {
    let (rho, alpha) = (blade_angle, surface_angle);
    let (sb, cb) = beta.sin_cos();
    let (sr, cr) = rho.sin_cos();
    let den = (delta + rho + phi + beta).sin();
    let s_a = (alpha + phi + beta).sin();
    FailureWedge {
        beta,
        n_gamma: (cr / sr + cb / sb) * s_a / (2.0 * den),
        n_q: s_a / den,
        n_c: phi.cos() / (sb * den),
        n_ca: -(rho + phi + beta).cos() / (sr * den),
    }
}

/// Sines and cosines of `rho`, `phi`, `a = alpha + phi` and `b = delta + rho + phi`,
/// shared by the solver, the factors and the force split.
struct Trig {
    rho: f64,
    a: f64,
    b: f64,
    sr: f64,
    cr: f64,
    sp: f64,
    cp: f64,
    sa: f64,
    ca: f64,
    sb: f64,
    cb: f64,
}

/// The end `hi` of the admissible interval `(0, hi)` and `cot(hi)`, or `None` where it is
/// empty: `hi = pi - max(b, rho, a)`, the first of `sin(b + beta)`, `sin(rho + beta)`,
/// `sin(a + beta)` to reach zero.
#[inline]
fn interval_end(t: &Trig) -> Option<(f64, f64)> {
    let mut x = (t.b, t.sb, t.cb);
    for v in [(t.rho, t.sr, t.cr), (t.a, t.sa, t.ca)] {
        if v.0 > x.0 {
            x = v;
        }
    }
    let (x, sx, cx) = x;
    let hi = PI - x;
    if hi <= 4.0 * BOUNDARY_MARGIN {
        return None;
    }
    Some((hi, -cx / sx))
}

/// `beta*` for `(rho, alpha, phi, delta)` with `alpha >= -phi` (so the admissible
/// interval starts at 0), as `(beta, sin beta, cos beta)`, or `None` where no `beta` is
/// admissible.
///
/// With `u = cot(beta)`, which falls from +inf to `cot(hi)` as `beta` crosses the
/// interval, `2 h / sin^2(beta)` is the quadratic `P(u) = (A + B) u^2 + 2 C u + (A - B)`
/// (module docs), so the interior minimum is a root of `P`, found in closed form and
/// polished by Newton steps kept inside the bracket. Should the root fall outside the
/// bracket (round-off near a double root), bisection on `h` in `beta` takes over.
#[inline]
fn solve_beta(t: &Trig) -> Option<(f64, f64, f64)> {
    let (hi, hi_cot) = interval_end(t)?;
    let s_ba = t.sb * t.ca - t.cb * t.sa; // sin(b - a) = sin(delta + rho - alpha)
    let c_ba = t.cb * t.ca + t.sb * t.sa;
    let s_ab = t.sa * t.cb + t.ca * t.sb;
    let c_ab = t.ca * t.cb - t.sa * t.sb;
    let a_ = s_ba * t.cr - t.sr * c_ba;
    let b_ = t.sr * c_ab - s_ba * t.cr;
    let c_ = t.sr * (s_ba - s_ab);
    let (p2, p1, p0) = (a_ + b_, 2.0 * c_, a_ - b_);
    let p = |u: f64| (p2 * u + p1) * u + p0;
    let at_beta = |beta: f64| {
        let (s, c) = beta.sin_cos();
        (beta, s, c)
    };
    // h(0+) has the sign of P(+inf); h(hi) the sign of P(cot hi).
    if (if p2 != 0.0 { p2 } else { p1 }) >= 0.0 {
        return Some(at_beta(BOUNDARY_MARGIN)); // N_gamma rises from beta = 0
    }
    if p(hi_cot) <= 0.0 {
        return Some(at_beta(hi - BOUNDARY_MARGIN)); // N_gamma falls all the way to hi
    }
    // Interior: P(cot hi) > 0 > P(+inf), so P < 0 opens downward (or is linear) and the
    // minimum is its larger root. Stable quadratic formula (no cancellation).
    let mut u = if p2 == 0.0 {
        -p0 / p1
    } else {
        let disc = (p1 * p1 - 4.0 * p2 * p0).max(0.0).sqrt();
        let q = -0.5 * (p1 + p1.signum() * disc);
        let r2 = if q != 0.0 { p0 / q } else { f64::NEG_INFINITY };
        (q / p2).max(r2)
    };
    let (mut lo_u, mut hi_u) = (hi_cot, f64::INFINITY); // P(lo_u) > 0 > P(hi_u)
    let mut converged = false;
    for _ in 0..8 {
        if !(u > lo_u && u < hi_u) {
            break;
        }
        let v = p(u);
        if v > 0.0 {
            lo_u = u;
        } else {
            hi_u = u;
        }
        let step = v / (2.0 * p2 * u + p1);
        u -= step;
        if v == 0.0 || step.abs() <= 1e-15 * (1.0 + u.abs()) {
            // A step this small stays inside the bracket up to round-off.
            converged = u > hi_cot;
            break;
        }
    }
    if converged {
        let beta = FRAC_PI_2 - u.atan(); // acot(u) in (0, pi); u = +inf gives 0
        if beta > BOUNDARY_MARGIN && beta < hi - BOUNDARY_MARGIN {
            let sb = 1.0 / (1.0 + u * u).sqrt();
            return Some((beta, sb, u * sb));
        }
        // A root at (or past, by round-off) an end of the interval: the boundary minimum.
        return Some(at_beta(beta.clamp(BOUNDARY_MARGIN, hi - BOUNDARY_MARGIN)));
    }
    // Fallback: bisection on h in beta (slow, robust).
    let h = |beta: f64| {
        let (s, c) = beta.sin_cos();
        s * (t.sr * c + t.cr * s) * s_ba - t.sr * (t.sa * c + t.ca * s) * (t.sb * c + t.cb * s)
    };
    let (mut lo, mut hi_b) = (BOUNDARY_MARGIN, hi - BOUNDARY_MARGIN);
    while hi_b - lo > BETA_TOL {
        let mid = 0.5 * (lo + hi_b);
        if h(mid) < 0.0 {
            lo = mid;
        } else {
            hi_b = mid;
        }
    }
    Some(at_beta(0.5 * (lo + hi_b)))
}

/// The FEE factors from the shared trig and `(sin beta, cos beta)`.
#[inline]
fn factors_at(t: &Trig, beta: f64, sb: f64, cb: f64) -> FailureWedge {
    let den = t.sb * cb + t.cb * sb; // sin(b + beta)
    let s_a = t.sa * cb + t.ca * sb; // sin(alpha + phi + beta)
    let c_rp = t.cr * t.cp - t.sr * t.sp; // cos(rho + phi)
    let s_rp = t.sr * t.cp + t.cr * t.sp;
    FailureWedge {
        beta,
        n_gamma: (t.cr / t.sr + cb / sb) * s_a / (2.0 * den),
        n_q: s_a / den,
        n_c: t.cp / (sb * den),
        n_ca: -(c_rp * cb - s_rp * sb) / (t.sr * den),
    }
}

/// `beta* = argmin N_gamma` for the given geometry and soil friction, and the factors
/// there, or `None` where no `beta` is admissible (the singular case). Accurate to
/// better than 1e-12 rad.
pub fn failure_wedge(blade_angle: f64, surface_angle: f64, phi: f64, delta: f64) -> Option<FailureWedge> {
    let alpha = surface_angle.max(-phi);
    let t = trig(blade_angle, alpha, phi, delta);
    solve_beta(&t).map(|(beta, sb, cb)| factors_at(&t, beta, sb, cb))
}

/// Friction angle from which the FEE's failure angle is the seed's `beta* = argmin
/// N_gamma` alone, rad (5 deg); below it the angle moves smoothly to the one of least total
/// force (module docs, "Departures from the seed").
pub const SEED_WEDGE_MIN_FRICTION: f64 = 5.0 * PI / 180.0;

/// Weight of the seed's `beta*` at friction angle `phi`: 0 at `phi = 0`, 1 from
/// [`SEED_WEDGE_MIN_FRICTION`] on, smoothstep between (continuous with its slope).
#[inline]
fn seed_weight(phi: f64) -> f64 {
    let x = (phi / SEED_WEDGE_MIN_FRICTION).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The failure angle of least total force `F(beta) = w_g N_gamma + w_c N_c + w_q N_Q + w_a
/// N_ca` with loads `w = [gamma d^2, c d, Q, c_a d]` (the upper-bound principle), kept
/// inside `(0, hi)`, or `None` where `F` does not depend on `beta`.
///
/// With `v = sin(b + beta) / sin(beta) = sin(b) cot(beta) + cos(b)`, which falls
/// monotonically as `beta` crosses the interval (`v > 0` on it), every factor times `v` is
/// a quadratic in `u = cot(beta)`, so `F = A v + B + C / v` exactly: for `A, C > 0` it has
/// the single minimum `v = sqrt(C / A)`, otherwise it is monotone and least at an end.
#[inline]
fn least_force_beta(t: &Trig, hi: f64, [wg, wc, wq, wa]: [f64; 4]) -> Option<f64> {
    let cot_r = t.cr / t.sr;
    let c_rp = t.cr * t.cp - t.sr * t.sp; // cos(rho + phi)
    let s_rp = t.sr * t.cp + t.cr * t.sp;
    // F v = a2 u^2 + a1 u + a0.
    let a2 = 0.5 * wg * t.sa + wc * t.cp;
    let a1 = 0.5 * wg * (t.ca + cot_r * t.sa) + wq * t.sa - wa * c_rp / t.sr;
    let a0 = 0.5 * wg * cot_r * t.ca + wc * t.cp + wq * t.ca + wa * s_rp / t.sr;
    // In v: A = a2 / sin^2(b), C = g / sin^2(b) (the quadratic at u = -cot b, where v = 0).
    let g = (a2 * t.cb - a1 * t.sb) * t.cb + a0 * t.sb * t.sb;
    let beta = if a2 > 0.0 && g > 0.0 {
        // cot(beta) = (v - cos b) / sin b, sin b > 0 on an admissible interval.
        t.sb.atan2((g / a2).sqrt() - t.cb)
    } else if a2 > 0.0 {
        hi // F rises with v: least where v is least
    } else if a2 < 0.0 || g > 0.0 {
        0.0 // F falls with v
    } else if g < 0.0 {
        hi
    } else {
        return None;
    };
    Some(beta.clamp(BOUNDARY_MARGIN, hi - BOUNDARY_MARGIN))
}

/// The wedge the FEE uses for `input` on the shared trig `t` (module docs): the seed's
/// `beta*` from `phi >= SEED_WEDGE_MIN_FRICTION`, below it blended towards the angle of
/// least total force with the loads of `input`.
#[inline]
fn wedge_for(t: &Trig, input: &FeeInput) -> Option<FailureWedge> {
    let (beta_n, sb, cb) = solve_beta(t)?;
    // A surface falling ahead at alpha < 0 leaves the wedge alpha + phi of friction (t.a):
    // as alpha -> -phi, argmin N_gamma degenerates as it does at phi -> 0.
    let s = seed_weight(input.friction_angle.min(t.a));
    if s >= 1.0 {
        return Some(factors_at(t, beta_n, sb, cb));
    }
    let (hi, _) = interval_end(t)?;
    let d = input.depth.max(0.0);
    let loads = [input.unit_weight * d * d, input.cohesion * d, input.surcharge, input.adhesion * d];
    let beta = match least_force_beta(t, hi, loads) {
        Some(b) => b + s * (beta_n - b),
        None => beta_n,
    };
    let (sb, cb) = beta.sin_cos();
    Some(factors_at(t, beta, sb, cb))
}

/// The failure wedge the FEE uses for `input` ([`fee`] evaluates the force on it): the
/// seed's `beta* = argmin N_gamma` ([`failure_wedge`]) where `phi >=`
/// [`SEED_WEDGE_MIN_FRICTION`], the angle of least total force at `phi = 0`, a smooth blend
/// between; `None` where no `beta` is admissible.
pub fn fee_wedge(input: &FeeInput) -> Option<FailureWedge> {
    let phi = input.friction_angle;
    let t = trig(input.blade_angle, input.surface_angle.max(-phi), phi, input.tool_friction_angle);
    wedge_for(&t, input)
}

/// The shared trig of a wedge. `alpha` must already be `>= -phi`. `delta` below `-phi`
/// (soil sliding down the blade, as in back-dragging, with a soil-tool friction above the
/// soil's own) is evaluated at `-phi`: the soil would shear within itself before sliding
/// on the steel. This keeps `b = delta + rho + phi >= rho > 0`, so the admissible interval
/// always starts at `beta = 0`, and is continuous.
#[inline]
fn trig(rho: f64, alpha: f64, phi: f64, delta: f64) -> Trig {
    let delta = delta.max(-phi);
    let (sr, cr) = rho.sin_cos();
    let (sp, cp) = phi.sin_cos();
    let (sa, ca) = (alpha + phi).sin_cos();
    let (sb, cb) = (delta + rho + phi).sin_cos();
    Trig { rho, a: alpha + phi, b: delta + rho + phi, sr, cr, sp, cp, sa, ca, sb, cb }
}

/// Evaluates the FEE: `F = gamma d^2 N_gamma + c d N_c + Q N_Q + c_a d N_ca` at `beta*`,
/// capped by the singular fallback (module docs), and its Cartesian split.
pub fn fee(input: &FeeInput, fallback: &SingularFallback) -> FeeOutput {
    let t = trig(
        input.blade_angle,
        input.surface_angle.max(-input.friction_angle),
        input.friction_angle,
        input.tool_friction_angle,
    );
    let wedge = wedge_for(&t, input);
    // sin/cos(rho + delta - alpha) = sin/cos(b - a), from the shared trig unless alpha was
    // raised to -phi for the wedge or delta to -phi (the split uses the true angles).
    let split = if input.surface_angle >= -input.friction_angle
        && input.tool_friction_angle >= -input.friction_angle
    {
        (t.sb * t.ca - t.cb * t.sa, t.cb * t.ca + t.sb * t.sa)
    } else {
        (input.blade_angle + input.tool_friction_angle - input.surface_angle).sin_cos()
    };
    fee_with_wedge(input, wedge, split, fallback)
}

/// [`fee`] for a wedge already solved by [`fee_wedge`] for the same input (a caller that
/// needs `beta*` before it knows the surcharge solves it once; from
/// `phi >= SEED_WEDGE_MIN_FRICTION` the wedge does not depend on the loads).
pub fn fee_at(input: &FeeInput, wedge: Option<FailureWedge>, fallback: &SingularFallback) -> FeeOutput {
    let split = (input.blade_angle + input.tool_friction_angle - input.surface_angle).sin_cos();
    fee_with_wedge(input, wedge, split, fallback)
}

#[inline]
fn fee_with_wedge(
    input: &FeeInput,
    wedge: Option<FailureWedge>,
    (s, co): (f64, f64),
    fallback: &SingularFallback,
) -> FeeOutput {
    let FeeInput {
        depth: d,
        friction_angle: _,
        cohesion: c,
        unit_weight: gamma,
        adhesion: c_a,
        surcharge: q,
        ..
    } = *input;
    let mut out = match wedge {
        Some(w) => FeeOutput {
            beta: w.beta,
            n_gamma: w.n_gamma,
            n_c: w.n_c,
            n_q: w.n_q,
            n_ca: w.n_ca,
            ..FeeOutput::default()
        },
        None => FeeOutput::default(),
    };
    if !(d > 0.0) {
        return out; // no contact, no force
    }
    let cap = fallback.force(d);
    let regular = wedge.map(|w| gamma * d * d * w.n_gamma + c * d * w.n_c + q * w.n_q + c_a * d * w.n_ca);
    let force = match regular {
        // A passive failure needs a push: a negative total (possible only with negative,
        // i.e. smoothed back-dragging, adhesion) means the wedge fails on its own.
        Some(f) if f < cap => f.max(0.0),
        _ => {
            out.singular = true;
            cap
        }
    };
    out.force = force;
    out.fx = force * s;
    out.fz = force * co;
    out
}

/// The seed's tanh smoothing of the soil-tool friction and adhesion (equation
/// FEE_vel_scaling): `delta' = tanh(-C1 v.i_b) delta`, `c_a' = tanh(-C1 v.i_b) c_a`, where
/// `i_b` points up along the blade face from the cutting edge and `v.i_b` is the blade's
/// velocity along it relative to the soil in contact; `c1` is in s/m. The seed takes the
/// soil at rest (`v` the blade's own velocity); [`moving_tool_friction`] passes the
/// velocity relative to the sliding wedge, `-v_rel` of [`wedge_sliding_velocity`].
pub fn smooth_tool_friction(delta: f64, adhesion: f64, velocity_along_blade: f64, c1: f64) -> (f64, f64) {
    let k = (-c1 * velocity_along_blade).tanh();
    (k * delta, k * adhesion)
}

/// The velocity of the soil wedge relative to the blade, up along the face (`i_b`), m/s,
/// for a blade moving at `velocity = [along travel, up]` (m/s) with failure angle `beta`.
///
/// The wedge moves along its failure plane, inclined `alpha + beta` to the horizontal, and
/// stays on the face, so `v_wedge = v_blade + v_rel i_b`, which gives
/// `v_rel = (v_x sin(alpha + beta) - v_z cos(alpha + beta)) / sin(rho + beta)`; for a blade
/// pushed forward in flat ground `v sin(beta) / sin(rho + beta) > 0` whatever the face
/// angle (the blade's own `v.i_b` changes sign where the face passes vertical).
pub fn wedge_sliding_velocity(velocity: [f64; 2], surface_angle: f64, blade_angle: f64, beta: f64) -> f64 {
    let (s, c) = (surface_angle + beta).sin_cos();
    (velocity[0] * s - velocity[1] * c) / (blade_angle + beta).sin()
}

/// The soil-tool friction and adhesion `(delta', c_a')` for a blade moving at `velocity`
/// (`[along travel, up]`, m/s), with tangent fade `c1` (s/m): the material's `delta` and
/// `c_a` in `input` (those of soil sliding up the face) take the sign and fade of the
/// wedge's sliding velocity relative to the blade, [`wedge_sliding_velocity`] on the
/// wedge [`fee_wedge`] finds for them. Where no wedge is admissible (the singular case) the
/// wedge is taken at `beta = 0`, the limit of the admissible side, so `(delta', c_a')` are
/// continuous there.
pub fn moving_tool_friction(input: &FeeInput, velocity: [f64; 2], c1: f64) -> (f64, f64) {
    smoothed_tool_friction(input, fee_wedge(input), velocity, c1)
}

/// [`moving_tool_friction`] on the FEE's wedge `wedge` for the material's friction.
#[inline]
fn smoothed_tool_friction(
    input: &FeeInput,
    wedge: Option<FailureWedge>,
    velocity: [f64; 2],
    c1: f64,
) -> (f64, f64) {
    let beta = wedge.map_or(0.0, |w| w.beta);
    let alpha = input.surface_angle.max(-input.friction_angle); // as the wedge's
    let v_rel = wedge_sliding_velocity(velocity, alpha, input.blade_angle, beta);
    smooth_tool_friction(input.tool_friction_angle, input.adhesion, -v_rel, c1)
}

/// [`moving_tool_friction`] applied: `input` with `delta'` and `c_a'` in place, and the
/// FEE's wedge for it ([`fee_wedge`]). Where the fade leaves them as they were (a wedge
/// sliding faster than several `1/C1` saturates the tanh) the wedge that decided the
/// direction is the one, so it is solved once.
pub fn moving_wedge(input: &FeeInput, velocity: [f64; 2], c1: f64) -> (FeeInput, Option<FailureWedge>) {
    let first = fee_wedge(input);
    let (delta, adhesion) = smoothed_tool_friction(input, first, velocity, c1);
    let moving = FeeInput { tool_friction_angle: delta, adhesion, ..*input };
    if delta == input.tool_friction_angle && adhesion == input.adhesion {
        (moving, first)
    } else {
        (moving, fee_wedge(&moving))
    }
}

/// The Vortex heuristics around the FEE (seed, "Heuristic Modifications to FEE") and the
/// constants of the singular fallback. Pressures act on the submerged blade area
/// `A_s = L2 * width`, with `L2 = d / sin(rho)` the blade-soil contact length.
///
/// The seed lists `C4..C6` in N/m^3 "per submerged tool area"; a force per area is a
/// pressure, so we take them in Pa and multiply by `A_s` in m^2.
#[derive(Clone, Debug, PartialEq)]
pub struct FeeHeuristics {
    /// Surcharge contribution factor `s_Q` in [0, 1]: `Q` enters the FEE as `s_Q Q`.
    pub surcharge_factor: f64,
    /// `C4`, Pa: upward reaction on the blade per submerged area while it moves down.
    pub move_down_pressure: f64,
    /// `C5`, Pa: downward reaction on the blade per submerged area while it moves up.
    pub move_up_pressure: f64,
    /// `C6`, Pa: the largest FEE force per submerged area. The seed writes
    /// `sign(F) max(|F|, C6)`, but the parameter is named a maximum and Vortex uses it to
    /// limit the force, so it is a cap here: `|F| <= C6 A_s`.
    pub max_pressure: f64,
    /// Force scale table `f_F(e)` against void ratio: `F' = f_F(e) F`.
    pub force_scale: PiecewiseLinear,
    /// First-order filter factor `a` in [0, 1): `F_k = a F_{k-1} + (1 - a) F_new`.
    pub filter: f64,
    /// Tangent force fade-out coefficient `C1`, s/m (see [`moving_tool_friction`]).
    pub tangent_fade: f64,
    /// Singular-case reaction `C2 (d + D0)`, ramped to 0 below `D0`
    /// ([`SingularFallback::force`]).
    pub singular: SingularFallback,
}

impl Default for FeeHeuristics {
    /// Heuristics off: the plain FEE (`s_Q = 1`, no reactions, no cap, scale 1, no filter).
    fn default() -> Self {
        Self {
            surcharge_factor: 1.0,
            move_down_pressure: 0.0,
            move_up_pressure: 0.0,
            max_pressure: f64::INFINITY,
            force_scale: PiecewiseLinear::constant(1.0),
            filter: 0.0,
            tangent_fade: 100.0,
            singular: SingularFallback::default(),
        }
    }
}

impl FeeHeuristics {
    /// The tool force on the soil `(fx, fz)` of one blade slice, N, from the FEE output
    /// per unit width `out`, after force scaling at void ratio `e`, the `C6` cap and the
    /// move-down/up reactions. `width` is the slice's width (m), `blade_angle` its `rho`,
    /// `depth` its `d`, `vertical_velocity` the blade's (m/s, up positive).
    ///
    /// The seed adds `C4 A_s` and `C5 A_s` to `F_z` with the same sign; we give each the
    /// sign that resists the motion (the blade is pushed up while it moves down), smoothed
    /// with `tanh(C1 v_z)` so the force has no jump when the motion reverses.
    pub fn slice_force(
        &self,
        out: &FeeOutput,
        depth: f64,
        blade_angle: f64,
        width: f64,
        void_ratio: f64,
        vertical_velocity: f64,
    ) -> (f64, f64) {
        if !(depth > 0.0) {
            return (0.0, 0.0);
        }
        // A blade lying almost flat (sin rho -> 0) has a long but finite contact.
        let area = depth / blade_angle.sin().abs().max(1e-3) * width;
        let scaled = self.force_scale.eval(void_ratio) * out.force * width;
        let cap = self.max_pressure * area;
        let capped = if scaled.abs() > cap { cap.copysign(scaled) } else { scaled };
        let k = if out.force != 0.0 { capped / out.force } else { 0.0 };
        let t = (self.tangent_fade * vertical_velocity).tanh();
        let reaction =
            if t < 0.0 { self.move_down_pressure * area * t } else { self.move_up_pressure * area * t };
        (k * out.fx, k * out.fz + reaction)
    }
}

/// The seed's first-order low-pass filter of a force, `F_k = a F_{k-1} + (1 - a) F_new`.
/// The first sample passes unfiltered.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceFilter {
    /// The factor `a` in [0, 1); 0 is no filtering.
    pub factor: f64,
    state: Option<[f64; 2]>,
}

impl ForceFilter {
    /// A filter with factor `a`.
    pub fn new(factor: f64) -> Self {
        Self { factor, state: None }
    }

    /// Feeds one sample `(fx, fz)` and returns the filtered force.
    pub fn update(&mut self, fx: f64, fz: f64) -> [f64; 2] {
        let a = self.factor;
        let next = match self.state {
            Some([px, pz]) => [a * px + (1.0 - a) * fx, a * pz + (1.0 - a) * fz],
            None => [fx, fz],
        };
        self.state = Some(next);
        next
    }

    /// Forgets the filter's history.
    pub fn reset(&mut self) {
        self.state = None;
    }
}

#[cfg(test)]
mod tests;
