//! A side profile along the blade's path: the ground, the target grade, the blade and its
//! pile, seen from the side, as earthmoving people look at a cut.
//!
//! The frame's x is the distance along the path (`s`, m; left to right), its y the
//! elevation (`z`, m; up), with the vertical scale exaggerated to fill the frame (a lane
//! is tens of metres long, its relief centimetres to a metre). Back to front: the sky
//! ([`Style::background`]); the soil under the ground line, brown, red-brown where it
//! stands above the target (to cut); the gap between the ground and a target above it,
//! blue (to fill); the target grade, a dashed green line; particles; the pile, sand
//! coloured; the blade, a dark capsule from the cutting edge to its top.

use soildoze_core::{SimError, SimResult};

use crate::{check_size, draw_polygon, draw_segment, put, Frame, PixelMap, Polygon, Segment, Style, View};

const SOIL: [u8; 3] = [122, 96, 70];
const CUT: [u8; 3] = [176, 92, 62];
const FILL: [u8; 3] = [70, 112, 176];
const TARGET: [u8; 3] = [90, 210, 110];
const PILE: [u8; 3] = [214, 170, 96];
const BLADE: [u8; 3] = [25, 25, 25];
const PARTICLE: [u8; 3] = [236, 200, 130];

/// What a side profile shows, in (s, z) along the path, m.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Profile<'a> {
    /// Distance along the path of each station, m, increasing (at least 2 stations).
    pub s: &'a [f64],
    /// Ground elevation at each station, m.
    pub ground: &'a [f64],
    /// Target grade at each station, m (non-finite: no grade there).
    pub target: &'a [f64],
    /// The blade: cutting edge `a`, top `b`, plate width.
    pub blade: Option<Segment>,
    /// The pile against the blade, a polygon in (s, z) (fewer than 3 points: none).
    pub pile: &'a [[f64; 2]],
    /// Particles near the path, (s, z), m; non-finite ones are skipped.
    pub particles: &'a [[f64; 2]],
}

impl Profile<'_> {
    fn validate(&self) -> SimResult<()> {
        let n = self.s.len();
        if n < 2 {
            return Err(SimError::invalid("profile.s", "at least 2 stations", n));
        }
        if !self.s.windows(2).all(|w| w[1] > w[0]) || !self.s.iter().all(|v| v.is_finite()) {
            return Err(SimError::invalid("profile.s", "finite, increasing stations", "others"));
        }
        for (name, v) in [("profile.ground", self.ground), ("profile.target", self.target)] {
            if v.len() != n {
                return Err(SimError::invalid(name, &format!("{n} values (one per station)"), v.len()));
            }
        }
        if !self.ground.iter().all(|v| v.is_finite()) {
            return Err(SimError::invalid("profile.ground", "finite elevations", "NaN or inf"));
        }
        if let Some(b) = &self.blade {
            if !(b.a.iter().chain(&b.b).all(|v| v.is_finite()) && b.width_m.is_finite() && b.width_m >= 0.0) {
                return Err(SimError::invalid(
                    "profile.blade",
                    "finite ends and width >= 0",
                    format!("{b:?}"),
                ));
            }
        }
        if !self.pile.iter().flatten().all(|v| v.is_finite()) {
            return Err(SimError::invalid("profile.pile", "finite points", "NaN or inf"));
        }
        Ok(())
    }

    /// The elevations the frame spans: everything drawn, 0.25 m of margin, at least 1 m.
    fn z_range(&self) -> [f64; 2] {
        let finite = |v: &&f64| v.is_finite();
        let mut zs: Vec<f64> = self.ground.iter().chain(self.target.iter().filter(finite)).copied().collect();
        if let Some(b) = &self.blade {
            zs.extend([b.a[1], b.b[1]]);
        }
        zs.extend(self.pile.iter().map(|p| p[1]));
        let lo = zs.iter().copied().fold(f64::INFINITY, f64::min) - 0.25;
        let hi = zs.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 0.25;
        let pad = 0.5 * (1.0 - (hi - lo)).max(0.0);
        [lo - pad, hi + pad]
    }
}

/// Linear interpolation of `v` over stations `s` at `x` (clamped at the ends), with the
/// index hint `k` advanced monotonically (columns are visited left to right).
fn sample(s: &[f64], v: &[f64], x: f64, k: &mut usize) -> f64 {
    while *k + 2 < s.len() && s[*k + 1] < x {
        *k += 1;
    }
    let (s0, s1) = (s[*k], s[*k + 1]);
    let t = ((x - s0) / (s1 - s0)).clamp(0.0, 1.0);
    let (a, b) = (v[*k], v[*k + 1]);
    if !a.is_finite() || !b.is_finite() {
        return if t < 0.5 { a } else { b };
    }
    a + t * (b - a)
}

/// Renders a `width` by `height` side profile of `profile` over its stations' span.
///
/// Errors ([`SimError::InvalidArgument`], naming the field): a size outside
/// 1..=[`crate::MAX_SIDE_PX`], fewer than 2 or non-increasing stations, arrays of another
/// length than the stations, non-finite ground, blade or pile points.
pub fn render_side_profile(
    profile: &Profile,
    width: usize,
    height: usize,
    style: &Style,
) -> SimResult<Frame> {
    check_size(width, height)?;
    profile.validate()?;
    let mut frame = Frame::new(width, height)?;
    let [z0, z1] = profile.z_range();
    let (s0, s1) = (profile.s[0], profile.s[profile.s.len() - 1]);
    let view = View { x0: s0, x1: s1, y0: z0, y1: z1 };
    let px = PixelMap::new(&view, width, height);
    let (mut kg, mut kt) = (0, 0);
    for c in 0..width {
        let x = px.to_world(c as f64 + 0.5, 0.0)[0];
        let g = sample(profile.s, profile.ground, x, &mut kg);
        let t = sample(profile.s, profile.target, x, &mut kt);
        // The target's row, for its dashed line (2 px on, 2 off).
        let t_row = if t.is_finite() { Some(px.to_px([x, t])[1]) } else { None };
        for r in 0..height {
            let z = px.to_world(0.0, r as f64 + 0.5)[1];
            let mut rgb = if z <= g {
                if t.is_finite() && z > t {
                    CUT
                } else {
                    SOIL
                }
            } else if t.is_finite() && z <= t {
                FILL
            } else {
                style.background
            };
            if let Some(tr) = t_row {
                if (r as f64 + 0.5 - tr).abs() <= 0.75 && (c / 3) % 2 == 0 {
                    rgb = TARGET;
                }
            }
            put(&mut frame, c, r, rgb);
        }
    }
    if style.particle_size_px > 0 {
        let size = style.particle_size_px as isize;
        for p in profile.particles.iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
            let [u, v] = px.to_px(*p);
            let (c0, r0) =
                ((u - 0.5 * size as f64).round() as isize, (v - 0.5 * size as f64).round() as isize);
            for r in r0.max(0)..(r0 + size).min(height as isize) {
                for c in c0.max(0)..(c0 + size).min(width as isize) {
                    put(&mut frame, c as usize, r as usize, PARTICLE);
                }
            }
        }
    }
    if profile.pile.len() >= 3 {
        let pile = Polygon { points: profile.pile.to_vec(), color: PILE };
        draw_polygon(&mut frame, &pile, &px, &mut Vec::new());
    }
    if let Some(b) = &profile.blade {
        draw_segment(&mut frame, &Segment { color: BLADE, ..*b }, &px);
    }
    Ok(frame)
}

/// `top` over `bottom` in one frame (both of the same width).
pub fn stack(top: Frame, bottom: Frame) -> SimResult<Frame> {
    if top.width != bottom.width {
        return Err(SimError::invalid(
            "bottom.width",
            &format!("{} px (the top's)", top.width),
            bottom.width,
        ));
    }
    let mut rgb = top.rgb;
    rgb.extend_from_slice(&bottom.rgb);
    Ok(Frame { width: top.width, height: top.height + bottom.height, rgb })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 10 m path: the ground 0.3 m below the target (at 0) for s < 5 and 0.3 m above it
    /// after, the blade's edge at s = 5, z = 0, its top 0.6 m up, a pile ahead of it.
    fn scene() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let s: Vec<f64> = (0..=100).map(|i| i as f64 * 0.1).collect();
        let ground = s.iter().map(|&x| if x < 5.0 { -0.3 } else { 0.3 }).collect();
        let target = vec![0.0; s.len()];
        (s, ground, target)
    }

    #[test]
    fn the_profile_shows_fill_behind_cut_ahead_and_the_blade() {
        let (s, ground, target) = scene();
        let blade = Segment { a: [5.0, 0.0], b: [4.9, 0.6], width_m: 0.08, color: [0; 3] };
        let pile = [[5.05, 0.0], [5.05, 0.4], [5.6, 0.3]];
        let p = Profile {
            s: &s,
            ground: &ground,
            target: &target,
            blade: Some(blade),
            pile: &pile,
            particles: &[],
        };
        let (w, h) = (200, 100);
        let f = render_side_profile(&p, w, h, &Style::default()).unwrap();
        assert_eq!((f.width, f.height, f.rgb.len()), (w, h, w * h * 3));
        let count = |rgb: [u8; 3], cols: std::ops::Range<usize>| {
            cols.flat_map(|c| (0..h).map(move |r| (c, r))).filter(|&(c, r)| f.pixel(c, r) == rgb).count()
        };
        // Behind the blade the ground is below grade (fill), ahead above it (cut).
        assert!(count(FILL, 0..90) > 500 && count(FILL, 110..200) == 0);
        assert!(count(CUT, 110..200) > 500 && count(CUT, 0..90) == 0);
        assert!(count(TARGET, 0..200) > 50);
        assert!(count(BLADE, 95..102) > 20 && count(BLADE, 0..90) == 0);
        assert!(count(PILE, 100..115) > 20);
        // Sky above everything.
        assert_eq!(f.pixel(20, 0), Style::default().background);
    }

    #[test]
    fn bad_profiles_are_refused_by_field() {
        let (s, ground, target) = scene();
        let short = &ground[..10];
        let p = Profile { s: &s, ground: short, target: &target, ..Profile::default() };
        let err = render_side_profile(&p, 10, 10, &Style::default()).unwrap_err().to_string();
        assert!(err.contains("profile.ground"), "{err}");
        let p = Profile { s: &s[..1], ground: &ground[..1], target: &target[..1], ..Profile::default() };
        assert!(render_side_profile(&p, 10, 10, &Style::default())
            .unwrap_err()
            .to_string()
            .contains("profile.s"));
        let p = Profile { s: &s, ground: &ground, target: &target, ..Profile::default() };
        assert!(render_side_profile(&p, 0, 10, &Style::default()).is_err());
        let a = Frame::new(4, 2).unwrap();
        let b = Frame::new(4, 3).unwrap();
        assert_eq!(stack(a.clone(), b).unwrap().height, 5);
        assert!(stack(a, Frame::new(5, 3).unwrap()).is_err());
    }
}
