//! The rigid compact track loader (rapier3d) on its static limits and against energy
//! gain: released controls, parked on cross slopes, a slowly raised tilt, the
//! Janosi-Hanamoto slip on a grade, a slammed blade, the blade's vertical reaction, a stall
//! and its release, skid steering, and determinism; and chosen by a scene.

use soildoze_core::config::{CtlConfig, OverrideValue, Scene};
use soildoze_core::env::task::GradingTask;
use soildoze_core::info::{Info, InfoValue};
use soildoze_core::soil::state::GRAVITY;
use soildoze_core::vehicle::ctl::janosi_hanamoto;
use soildoze_core::vehicle::tractive::level_scene;
use soildoze_core::vehicle::{CtlCommand, RigidCtl};
use soildoze_core::world::SoilWorld;

const RELEASED: CtlCommand = CtlCommand { tracks: [0.0; 2], lift: 0.0, pitch: 0.0 };

/// Level sand (c = 1 kPa, phi = 36 deg at its void ratio), blade clear of the ground.
fn on_sand(dt: f64, slope_x: f64, slope_y: f64) -> (SoilWorld, RigidCtl) {
    let mut s = level_scene("sand", dt).unwrap();
    s.terrain.slope_x = slope_x;
    s.terrain.slope_y = slope_y;
    let w = SoilWorld::new(&s, 0, None).unwrap();
    let mut m = RigidCtl::new(CtlConfig::load("ctl").unwrap(), &w, 8.0, 0.0, 0.0, dt);
    m.set_arms(&w, 0.3, 0.0);
    (w, m)
}

fn finite(m: &RigidCtl) {
    let s = &m.state;
    assert!(
        s.position.iter().chain(&s.blade_force).chain(&m.velocity()).all(|v| v.is_finite()),
        "non-finite state {s:?}"
    );
}

#[test]
fn released_controls_on_flat_ground_gain_no_energy_at_60_and_240_hz() {
    for rate in [60.0, 240.0] {
        let dt = 1.0 / rate;
        let (mut w, mut m) = on_sand(dt, 0.0, 0.0);
        let e0 = m.energy();
        let mut e_max = e0;
        for _ in 0..(10.0 / dt).round() as usize {
            m.step(&mut w, &RELEASED);
            finite(&m);
            e_max = e_max.max(m.energy());
        }
        // Kinetic (translation and rotation: heave, pitch, roll) plus potential: sinking
        // into the sand only loses energy.
        assert!(e_max - e0 < 1.0, "gained {} J at {rate} Hz", e_max - e0);
        let v = m.velocity();
        assert!(v.iter().all(|x| x.abs() < 1e-3), "still moving at {v:?} after 10 s at {rate} Hz");
        assert!(!m.tipped());
    }
}

#[test]
fn parked_on_a_15_degree_cross_slope_it_holds_and_stays_upright() {
    let dt = 1.0 / 60.0;
    let (mut w, mut m) = on_sand(dt, 0.0, 15f64.to_radians().tan());
    let p0 = m.state.position;
    for _ in 0..(10.0 / dt) as usize {
        m.step(&mut w, &RELEASED);
        finite(&m);
    }
    let p = m.state.position;
    let slid = (p[0] - p0[0]).hypot(p[1] - p0[1]);
    assert!(slid < 0.3, "slid {slid} m in 10 s");
    assert!(!m.tipped());
    // Lying on the slope (15 deg), a little more where the downhill track sinks deeper.
    let roll = m.state.chassis_roll.to_degrees();
    assert!(roll > 14.0 && roll < 20.0, "roll {roll} deg");
}

#[test]
fn parked_on_a_60_degree_cross_slope_it_tips_or_slides_away_within_5_s() {
    let dt = 1.0 / 60.0;
    let (mut w, mut m) = on_sand(dt, 0.0, 60f64.to_radians().tan());
    let p0 = m.state.position;
    let mut gone = false;
    for _ in 0..(5.0 / dt) as usize {
        m.step(&mut w, &RELEASED);
        let p = m.state.position;
        if m.tipped() || (p[1] - p0[1]).abs() > 1.0 {
            gone = true;
            break;
        }
    }
    assert!(gone, "still there after 5 s: {:?}", m.state);
}

/// The sliding angle on a tilt table: Mohr-Coulomb `A c + W cos(a) tan(phi) = W sin(a)`.
fn sliding_angle(area: f64, c: f64, tan_phi: f64, weight: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, std::f64::consts::FRAC_PI_2);
    for _ in 0..60 {
        let a = 0.5 * (lo + hi);
        if weight * a.sin() < area * c + weight * a.cos() * tan_phi {
            lo = a;
        } else {
            hi = a;
        }
    }
    lo
}

#[test]
fn a_slowly_raised_cross_slope_slides_it_within_10_percent_of_the_static_limit() {
    // The ground is tilted by turning gravity about the heading (a tilt table under a
    // rigid machine), 0.5 deg/s from 25 deg.
    let dt = 1.0 / 60.0;
    let (mut w, mut m) = on_sand(dt, 0.0, 0.0);
    let t = &m.config.tracks;
    let area = 2.0 * t.width_m * t.contact_length_m;
    let (_, soil) = w.soil_at(8.0, 0.0).unwrap();
    let weight = m.mass() * GRAVITY;
    let slide = sliding_angle(area, soil.cohesion, soil.friction_angle.tan(), weight);
    // Which limit comes first: sliding (about 37 deg on this sand) or tipping about the
    // downhill track (about 51 deg with the arms at 0.3 rad).
    let tip = (0.5 * t.gauge_m / m.com_height()).atan();
    assert!(slide < tip, "tipping ({tip}) before sliding ({slide}) on this sand");
    let rate = 0.5f64.to_radians();
    let start = 25f64.to_radians();
    let mut found = None;
    for i in 0..(60.0 / dt) as usize {
        let a = start + rate * i as f64 * dt;
        // Downhill is -y: gravity leans that way.
        m.set_gravity([0.0, -GRAVITY * a.sin(), -GRAVITY * a.cos()]);
        m.step(&mut w, &RELEASED);
        finite(&m);
        assert!(!m.tipped(), "tipped at {} deg before sliding", a.to_degrees());
        // Sliding: faster than the slip law's creep (at most its 0.05 m/s floor).
        if m.velocity()[1] < -0.1 {
            found = Some(a);
            break;
        }
    }
    let a = found.expect("did not slide by 55 deg");
    println!(
        "slid at {:.2} deg; Mohr-Coulomb limit {:.2} deg, tipping limit {:.2} deg",
        a.to_degrees(),
        slide.to_degrees(),
        tip.to_degrees()
    );
    let err = (a - slide).abs() / slide;
    assert!(err < 0.1, "slid at {} deg, static limit {} deg", a.to_degrees(), slide.to_degrees());
}

#[test]
fn on_flat_sand_and_up_a_grade_the_speed_settles_at_the_belt_speed_less_the_slip() {
    let dt = 1.0 / 60.0;
    let lane = 0.8;
    for grade_deg in [0.0f64, 10.0] {
        let (mut w, mut m) = on_sand(dt, grade_deg.to_radians().tan(), 0.0);
        let belt = lane / m.config.tracks.max_speed_m_s;
        let cmd = CtlCommand { tracks: [belt; 2], lift: 0.0, pitch: 0.0 };
        for _ in 0..(4.0 / dt) as usize {
            m.step(&mut w, &cmd);
        }
        let n = (1.0 / dt) as usize;
        let mut v = 0.0;
        for _ in 0..n {
            m.step(&mut w, &cmd);
            finite(&m);
            v += m.state.speed / n as f64;
        }
        // Janosi-Hanamoto: S j(s) = W sin(a), S = A c + W cos(a) tan(phi).
        let a = grade_deg.to_radians();
        let t = &m.config.tracks;
        let p = m.state.position;
        let (mat, soil) = w.soil_at(p[0], p[1]).unwrap();
        let k = w.materials[mat].material.terramechanics.shear_modulus_k_m;
        let weight = m.mass() * GRAVITY;
        let strength = 2.0 * t.width_m * t.contact_length_m * soil.cohesion
            + weight * a.cos() * soil.friction_angle.tan();
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..60 {
            let s = 0.5 * (lo + hi);
            if strength * janosi_hanamoto(s, t.contact_length_m, k) < weight * a.sin() {
                lo = s;
            } else {
                hi = s;
            }
        }
        let predicted = lane * (1.0 - lo);
        println!("grade {grade_deg} deg: speed {v:.5} m/s, predicted {predicted:.5} (slip {lo:.5})");
        // Within a fifth of the slip's speed loss, and a millimetre per second.
        let tol = 0.2 * lane * lo + 1e-3;
        assert!(
            (v - predicted).abs() < tol,
            "speed {v} m/s against {predicted} (slip {lo}) on {grade_deg} deg"
        );
        assert!(m.state.yaw.abs() < 0.01, "turned {} rad with equal belts", m.state.yaw);
    }
}

#[test]
fn a_blade_slammed_into_sand_and_pressed_does_not_launch_the_machine() {
    for rate in [60.0, 240.0] {
        let dt = 1.0 / rate;
        let (mut w, mut m) = on_sand(dt, 0.0, 0.0);
        let total0 = w.ledger().total();
        // Up to the stop with the tracks stopped, then full down and held pressed.
        let mut e_raised = f64::NAN;
        let mut e_max_after: f64 = f64::NEG_INFINITY;
        let mut vz_max: f64 = 0.0;
        let mut least_load = f64::INFINITY;
        for i in 0..(10.0 / dt).round() as usize {
            let t = i as f64 * dt;
            let lift = if t < 3.5 { 1.0 } else { -1.0 };
            if lift < 0.0 && e_raised.is_nan() {
                e_raised = m.energy();
            }
            m.step(&mut w, &CtlCommand { tracks: [0.0; 2], lift, pitch: 0.0 });
            finite(&m);
            if lift < 0.0 {
                e_max_after = e_max_after.max(m.energy());
                vz_max = vz_max.max(m.velocity()[2].abs());
                least_load = least_load.min(m.state.track_load.iter().sum::<f64>());
            }
            assert!(m.state.track_load.iter().all(|&n| n >= 0.0));
        }
        assert!(e_max_after <= e_raised + 1.0, "gained {} J slamming at {rate} Hz", e_max_after - e_raised);
        println!("{rate} Hz: energy after the raise {e_raised:.1} J, most after {e_max_after:.1} J, |vz| <= {vz_max:.4} m/s, tracks' load >= {least_load:.0} N");
        // Never off the ground: the tracks always carry some of the weight.
        assert!(least_load > 0.1 * m.mass() * GRAVITY, "tracks' load fell to {least_load} N at {rate} Hz");
        assert!(vz_max < 0.3, "vertical speed {vz_max} m/s slamming at {rate} Hz");
        // At rest, pressed into the sand: the tracks and the blade carry the weight.
        let load: f64 = m.state.track_load.iter().sum();
        let weight = m.mass() * GRAVITY;
        let up = -m.state.blade_force[2];
        assert!(
            (load + up - weight).abs() < 0.03 * weight,
            "tracks {load} N + blade {up} N against {weight} N"
        );
        assert!(m.velocity().iter().all(|v| v.abs() < 0.02), "moving at {:?}", m.velocity());
        assert!(!m.tipped());
        let drift = (w.ledger().total() - total0).abs();
        assert!(drift < 1e-9 * total0, "soil ledger drifted by {drift} m^3");
    }
}

#[test]
fn cutting_sand_the_blade_s_vertical_reaction_reaches_the_tracks() {
    for rate in [60.0, 240.0] {
        let dt = 1.0 / rate;
        let (mut w, mut m) = on_sand(dt, 0.0, 0.0);
        m.set_arms(&w, -0.04, 0.0);
        let cmd = CtlCommand { tracks: [0.8 / m.config.tracks.max_speed_m_s; 2], lift: 0.0, pitch: 0.0 };
        for _ in 0..(3.0 / dt) as usize {
            m.step(&mut w, &cmd);
        }
        let n = (2.0 / dt) as usize;
        let (mut load, mut up, mut pitch) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            m.step(&mut w, &cmd);
            finite(&m);
            load += m.state.track_load.iter().sum::<f64>() / n as f64;
            up += -m.state.blade_force[2] / n as f64;
            pitch += m.state.chassis_pitch / n as f64;
        }
        let weight = m.mass() * GRAVITY;
        println!("{rate} Hz: tracks {load:.0} N, soil up on the blade {up:.0} N, weight {weight:.0} N, pitch {pitch:.4} rad, speed {:.3}", m.state.speed);
        // The soil pushes the cutting blade up: the tracks carry that much less.
        assert!(up > 0.05 * weight, "the cut carries only {up} N");
        assert!(
            (load + up - weight).abs() < 0.03 * weight,
            "tracks {load} N + blade {up} N against {weight} N"
        );
        // And its moment lifts the nose.
        assert!(pitch > 0.0, "pitch {pitch} rad while cutting");
    }
}

#[test]
fn two_runs_give_identical_bytes() {
    let go = || {
        let (mut w, mut m) = on_sand(1.0 / 60.0, 0.0, 0.0);
        let mut out = String::new();
        for i in 0..300 {
            let t = i as f64 / 60.0;
            m.step(&mut w, &CtlCommand { tracks: [0.4, 0.3], lift: (t * 2.0).sin(), pitch: (t * 3.0).cos() });
            out += &format!("{:?}{:?}\n", m.state, m.velocity());
        }
        out + &format!("{:?}", w.grid.surface())
    };
    assert_eq!(go(), go());
}

fn rigid_scene(overrides: &[(&str, OverrideValue)]) -> Scene {
    let mut o: Vec<(String, OverrideValue)> =
        vec![("vehicle.dynamics".into(), OverrideValue::Str("rigid".into()))];
    o.extend(overrides.iter().map(|(k, v)| (k.to_string(), v.clone())));
    Scene::load("soildoze_v0", &o).expect("the scene loads")
}

#[test]
fn a_scene_chooses_the_rigid_machine_and_the_task_ends_when_it_tips() {
    let flag = |task: &GradingTask| {
        let mut info = Info::default();
        task.carrier().add_info(&mut info);
        info.get("tipped").cloned()
    };
    // The default stays the quasi-static machine, which reports no tipping.
    let quasi = GradingTask::new(&Scene::load("soildoze_v0", &[]).unwrap(), 0, None).unwrap();
    assert_eq!(flag(&quasi), None);
    let mut task = GradingTask::new(&rigid_scene(&[]), 0, None).unwrap();
    assert_eq!(flag(&task), Some(InfoValue::Bool(false)));
    for _ in 0..30 {
        let info = task.step([0.0, 0.0]);
        assert!(!info.terminated && info.speed > 0.0, "{info:?}");
    }
    // On a 60 degree cross slope the episode ends within 5 s with the machine tipped.
    let steep = rigid_scene(&[
        ("terrain.slope_y", OverrideValue::Float(60f64.to_radians().tan())),
        ("terrain.mounds.count", OverrideValue::Int(0)),
    ]);
    let mut task = GradingTask::new(&steep, 0, None).unwrap();
    let c = task.config.clone();
    let steps = (5.0 / (steep.dt_s * c.frame_skip as f64)) as usize;
    let ended = (0..steps).any(|_| task.step([0.0, 0.0]).terminated);
    assert!(ended, "the episode did not end on a 60 deg cross slope");
    assert_eq!(flag(&task), Some(InfoValue::Bool(true)));
}

#[test]
fn on_a_15_degree_cross_slope_soildoze_v0_s_rigid_loader_drives_its_lane() {
    let chassis_y = |task: &GradingTask| {
        let mut info = Info::default();
        task.carrier().add_info(&mut info);
        match info.get("chassis_position_m") {
            Some(InfoValue::Floats(p)) => p[1],
            other => panic!("no chassis position: {other:?}"),
        }
    };
    let scene = rigid_scene(&[("terrain.slope_y", OverrideValue::Float(15f64.to_radians().tan()))]);
    let mut task = GradingTask::new(&scene, 0, None).unwrap();
    let y0 = chassis_y(&task);
    let lane_end = task.config.lane_end_x_m;
    let mut steps = 0;
    while !task.step([0.0, 0.0]).terminated {
        steps += 1;
        assert!(steps < 2 * task.lane_steps(), "the lane did not end");
    }
    let slid = (chassis_y(&task) - y0).abs();
    println!("{steps} env steps, slid {slid:.3} m across the slope");
    assert!(!task.carrier().tipped(), "tipped on 15 deg");
    assert!(task.edge()[0] >= lane_end, "stopped at x = {} before the lane's end", task.edge()[0]);
    assert!(slid < 0.3, "slid {slid} m down the slope over the lane");
}

#[test]
fn an_unknown_dynamics_is_refused_naming_the_key() {
    let o = vec![("vehicle.dynamics".to_string(), OverrideValue::Str("floppy".into()))];
    let err = Scene::load("soildoze_v0", &o).unwrap_err().to_string();
    assert!(err.contains("vehicle.dynamics") || err.contains("dynamics"), "{err}");
    assert!(err.contains("quasi_static") && err.contains("rigid"), "{err}");
}

#[test]
fn a_cut_it_cannot_push_stalls_it_and_the_soil_does_not_pull_it_back() {
    for rate in [60.0, 240.0] {
        let dt = 1.0 / rate;
        let s = level_scene("clay", dt).unwrap();
        let mut w = SoilWorld::new(&s, 0, None).unwrap();
        let mut m = RigidCtl::new(CtlConfig::load("ctl").unwrap(), &w, 4.0, 0.0, 0.0, dt);
        // The arms at their lowest: a cut of about 0.28 m in stiff clay.
        m.set_arms(&w, m.config.arm.limits_rad[0], 0.0);
        let full = CtlCommand { tracks: [1.0; 2], lift: 0.0, pitch: 0.0 };
        let steps = (4.0 / dt) as usize;
        let (mut held, mut limit) = (0.0, 0.0);
        for i in 0..steps {
            m.step(&mut w, &full);
            finite(&m);
            if i >= steps - (1.0 / dt) as usize {
                held += m.state.blade_force[0] * dt;
                limit += m.state.traction_limit * dt;
            }
        }
        // Stalled, the soil holds it with what the tracks push (their strength), no more.
        assert!(held <= 1.05 * limit, "blade {held} N over the tracks' strength {limit} N at {rate} Hz");
        // The blade, not something else, stalls it. (At 240 Hz the stalled cut chatters with
        // a period of three steps between about 10 and 19 kN: the mean is lower there.)
        assert!(held > 0.5 * limit, "the stall is not the blade's: {held} N against {limit} N");
        let s = m.state;
        println!(
            "{rate} Hz stalled: speed {:.4} m/s, slip {:?}, blade {held:.0} N, tracks' strength {limit:.0} N (last second)",
            s.speed, s.slip
        );
        assert!(s.speed.abs() < 0.05, "not stalled: {} m/s at {rate} Hz", s.speed);
        assert!(s.slip.iter().all(|&x| x > 0.9), "tracks not slipping: {:?}", s.slip);
        // Reversing: the soil lets it go at once.
        let back = CtlCommand { tracks: [-0.3; 2], lift: 0.0, pitch: 0.0 };
        let target = -0.3 * m.config.tracks.max_speed_m_s;
        for _ in 0..(1.0 / dt) as usize {
            m.step(&mut w, &back);
            let heading = [s.yaw.cos(), s.yaw.sin()];
            let pull = -(m.state.blade_force[0] * heading[0] + m.state.blade_force[1] * heading[1]);
            assert!(pull <= 1.0, "the soil pulls the reversing machine forward with {pull} N");
        }
        assert!(m.state.speed < 0.9 * target, "reversing at only {} m/s at {rate} Hz", m.state.speed);
    }
}

#[test]
fn opposite_belts_turn_it_on_the_spot_slower_than_the_belts_alone_would() {
    let dt = 1.0 / 60.0;
    let (mut w, mut m) = on_sand(dt, 0.0, 0.0);
    let v = 0.3 * m.config.tracks.max_speed_m_s;
    let start = m.state.position;
    let mut rate = 0.0;
    for i in 0..(4.0 / dt) as usize {
        m.step(&mut w, &CtlCommand { tracks: [0.3, -0.3], lift: 0.0, pitch: 0.0 });
        finite(&m);
        if i as f64 * dt >= 3.0 {
            rate += m.state.yaw_rate * dt;
        }
    }
    // Left forward, right back: clockwise. Without slip `2 v / gauge`; the tracks' lateral
    // resistance (their soil strength, dragged sideways along their length) slows it.
    let kinematic = -2.0 * v / m.config.tracks.gauge_m;
    println!("yaw rate {rate:.3} rad/s, kinematic {kinematic:.3}");
    assert!(rate < 0.3 * kinematic && rate > kinematic, "yaw rate {rate} rad/s against {kinematic}");
    let p = m.state.position;
    let moved = (p[0] - start[0]).hypot(p[1] - start[1]);
    assert!(moved < 0.5, "travelled {moved} m turning on the spot");
}
