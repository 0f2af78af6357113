//! Tractive performance of the compact track loader, as a field test measures it: drawbar
//! pull against slip on level ground of one soil, and the cutting depth at which the
//! blade stalls the machine. `cargo run --release -p soildoze-core --example tractive`
//! prints both as tables. And the slope at which its contact's Mohr-Coulomb strength lets
//! go, the static limit a tilt table is checked against.

use crate::config::Scene;
use crate::error::SimResult;
use crate::vehicle::{CtlCommand, MachineWorld};

/// A level 30 m strip of `soil` (a preset name or a material file) with the machine at
/// its start, blade slicing as in `envs/ctl_default.toml`, no erosion or compaction (the
/// soil under the test stays what it was).
pub fn level_scene(soil: &str, dt: f64) -> SimResult<Scene> {
    let text = format!(
        r#"name = "tractive_{soil}"
dt_s = {dt}

[grid]
length_m = 30.0
width_m = 5.0
cell_size_m = 0.1
origin_m = [0.0, -2.5]
bedrock_depth_m = 1.5

[terrain]
base_height_m = 0.0

[[soil.layers]]
material = "{soil}"

[blade]
width_m = 2.13
height_m = 0.6
thickness_m = 0.02
angle_deg = 80.0
slices = 8
start_x_m = 4.0

[fee]
cutoff_distance_m = 0.8
weight_lambda = 3.0

[vehicle]
model = "ctl"
start_x_m = 3.0
start_y_m = 0.0
"#
    );
    Scene::from_toml(&text, "tractive", &[])
}

/// One point of a drawbar-pull test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrawbarPoint {
    /// The drawbar load, N.
    pub pull: f64,
    /// Mean track slip at steady state.
    pub slip: f64,
    /// Steady forward speed, m/s.
    pub speed: f64,
}

/// Steady slip and speed of the machine, blade raised, belts at `belt` (fraction of top
/// speed), against each drawbar load in `pulls` (N) on level `soil`: each after `settle`
/// s from rest, averaged over the following second.
pub fn drawbar_curve(
    soil: &str,
    belt: f64,
    pulls: &[f64],
    settle: f64,
    base_dir: Option<&std::path::Path>,
) -> SimResult<Vec<DrawbarPoint>> {
    let scene = level_scene(soil, 1.0 / 60.0)?;
    let mut out = Vec::with_capacity(pulls.len());
    for &pull in pulls {
        let mut m = MachineWorld::new(&scene, 0, base_dir)?;
        let dt = scene.dt_s;
        // Raise the blade clear first (half a second at the full rate).
        let raise = CtlCommand { tracks: [0.0; 2], lift: 1.0, pitch: 0.0 };
        for _ in 0..(0.5 / dt) as usize {
            m.step(&raise);
        }
        let cmd = CtlCommand { tracks: [belt; 2], lift: 0.0, pitch: 0.0 };
        for _ in 0..(settle / dt) as usize {
            m.ctl.step_with_drawbar(&mut m.soil, &cmd, pull);
        }
        let n = (1.0 / dt) as usize;
        let (mut slip, mut speed) = (0.0, 0.0);
        for _ in 0..n {
            m.ctl.step_with_drawbar(&mut m.soil, &cmd, pull);
            slip += 0.5 * (m.ctl.state.slip[0] + m.ctl.state.slip[1]);
            speed += m.ctl.state.speed;
        }
        out.push(DrawbarPoint { pull, slip: slip / n as f64, speed: speed / n as f64 });
    }
    Ok(out)
}

/// The machine driving at `belt` into level `soil` with its arms held at `lift` (rad):
/// the cutting depth it settled at (m below the original ground) and its speed after
/// `secs` s.
pub fn cut_at(
    soil: &str,
    belt: f64,
    lift: f64,
    secs: f64,
    base_dir: Option<&std::path::Path>,
) -> SimResult<(f64, f64)> {
    let scene = level_scene(soil, 1.0 / 60.0)?;
    let mut m = MachineWorld::new(&scene, 0, base_dir)?;
    let dt = scene.dt_s;
    // Set the arms first, tracks stopped, at the cylinder's rate.
    for _ in 0..(2.0 / dt) as usize {
        let err = lift - m.ctl.state.lift;
        let rate = (err / (m.ctl.config.arm.max_rate_rad_s * dt)).clamp(-1.0, 1.0);
        m.step(&CtlCommand { tracks: [0.0; 2], lift: rate, pitch: 0.0 });
    }
    let cmd = CtlCommand { tracks: [belt; 2], lift: 0.0, pitch: 0.0 };
    let mut depth: f64 = 0.0;
    for _ in 0..(secs / dt) as usize {
        m.step(&cmd);
        depth = depth.max(-m.ctl.state.blade_pose.edge[2]);
    }
    Ok((depth, m.ctl.state.speed))
}

/// The shallowest cut (m) at which the machine driving at `belt` on level `soil` slows
/// below `fraction` of its unloaded speed, found over the arms' travel below level, and
/// the speed there; `None` if even the deepest cut does not stall it.
pub fn stall_depth(
    soil: &str,
    belt: f64,
    fraction: f64,
    base_dir: Option<&std::path::Path>,
) -> SimResult<Option<(f64, f64)>> {
    let scene = level_scene(soil, 1.0 / 60.0)?;
    let m = MachineWorld::new(&scene, 0, base_dir)?;
    let low = m.ctl.config.arm.limits_rad[0];
    let free = cut_at(soil, belt, 0.05, 4.0, base_dir)?.1;
    let stalls = |lift: f64| -> SimResult<(bool, f64, f64)> {
        let (d, v) = cut_at(soil, belt, lift, 4.0, base_dir)?;
        Ok((v < fraction * free, d, v))
    };
    let (deep, d, v) = stalls(low)?;
    if !deep {
        return Ok(None);
    }
    // Bisect the lift angle between level (no cut) and the lowest.
    let (mut hi, mut lo) = (0.0, low);
    let mut best = (d, v);
    for _ in 0..6 {
        let mid = 0.5 * (hi + lo);
        let (s, d, v) = stalls(mid)?;
        if s {
            lo = mid;
            best = (d, v);
        } else {
            hi = mid;
        }
    }
    Ok(Some(best))
}

/// The slope (rad) at which a weight `weight` (N) resting on a contact of `area` (m^2)
/// slides: where its pull down the slope `W sin(a)` meets the contact's Mohr-Coulomb
/// strength `A c + W cos(a) tan(phi)` (`cohesion` in Pa). Found by bisection over
/// [0, pi/2] to the last bit; pi/2 when the contact holds even a vertical face.
pub fn sliding_angle(area: f64, cohesion: f64, tan_phi: f64, weight: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, std::f64::consts::FRAC_PI_2);
    for _ in 0..60 {
        let a = 0.5 * (lo + hi);
        if weight * a.sin() < area * cohesion + weight * a.cos() * tan_phi {
            lo = a;
        } else {
            hi = a;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::sliding_angle;

    #[test]
    fn a_cohesionless_contact_slides_at_its_friction_angle_and_cohesion_holds_it_steeper() {
        // Without cohesion the weight cancels: tan(a) = tan(phi) (the textbook block).
        let phi = 36f64.to_radians();
        assert!((sliding_angle(1.0, 0.0, phi.tan(), 40_000.0) - phi).abs() < 1e-12);
        // With it, the balance holds at the angle found, and the angle is steeper.
        let (area, c, w) = (0.96, 30_000.0, 40_000.0);
        let a = sliding_angle(area, c, phi.tan(), w);
        assert!(a > phi);
        assert!((w * a.sin() - (area * c + w * a.cos() * phi.tan())).abs() < 1e-6);
        // A contact that holds a vertical face gives the vertical.
        assert_eq!(sliding_angle(1.0, 1e9, phi.tan(), w), std::f64::consts::FRAC_PI_2);
    }
}
