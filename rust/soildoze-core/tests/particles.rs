//! Soil particles: stability, rest, angle of repose, the ledger over long blade runs,
//! determinism and the particle-free scenes.
mod common;

use soildoze_core::config::ParticlesConfig;
use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::env::rig::{BladeRig, RigCommand};
use soildoze_core::particles::Particles;
use soildoze_core::rng::Rng;
use soildoze_core::soil::SceneMaterial;
use soildoze_core::terrain::grid::{Grid, Layer};
use soildoze_core::world::SoilWorld;

/// The scene's materials (sand over loam) with their constants.
fn materials() -> Vec<SceneMaterial> {
    let scene = Scene::load("blade_particles", &[]).unwrap();
    SoilWorld::new(&scene, 0, None).unwrap().materials
}

/// A flat grid of `n` x `n` cells of 0.05 m with its surface at z = 0.
fn flat_grid(n: usize) -> Grid {
    let cell = 0.05;
    let half = 0.5 * n as f64 * cell;
    let mut g = Grid::new(n, n, cell, [-half, -half], vec![-0.5; n * n]);
    for i in 0..n * n {
        g.push_layer(i, Layer { thickness: 0.5, void_ratio: 0.7, material: 0, disturbed: false });
    }
    g
}

fn max_speed(p: &Particles) -> f64 {
    p.vel.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).fold(0.0, f64::max)
}

fn no_merge() -> ParticlesConfig {
    ParticlesConfig { merge: false, ..ParticlesConfig::default() }
}

#[test]
fn overlapping_spawns_do_not_explode_at_any_time_step() {
    let mats = materials();
    for dt in [1.0 / 30.0, 1.0 / 60.0, 1.0 / 120.0, 1.0 / 240.0] {
        let mut grid = flat_grid(40);
        let mut p = Particles::new(&no_merge(), &mats, 1, Rng::new(0));
        let mut rng = Rng::new(1);
        // 400 particles in a ball of 0.12 m half buried in the ground: every one overlaps
        // dozens of others and many overlap the grid.
        for _ in 0..400 {
            let q = [rng.uniform(-0.12, 0.12), rng.uniform(-0.12, 0.12), rng.uniform(-0.06, 0.12)];
            let solid = p.materials[0].solid;
            p.push(q, [0.0; 3], 0, solid);
        }
        p.step(&mut grid, None, None, dt);
        let v = max_speed(&p);
        assert!(v.is_finite() && v < 4.0, "dt {dt}: max speed {v} m/s after one step");
        for q in &p.pos {
            assert!(q[2] >= grid.sample(q[0], q[1]), "dt {dt}: a particle is below the grid");
        }
    }
}

/// A mound of `n` particles with 20 deg flanks (below the angle of repose) on flat ground,
/// built bottom-up from square layers of touching particles, each layer in the hollows of
/// the one below, jittered so that neighbours overlap a little.
fn mound(p: &mut Particles, n: usize, seed: u64) {
    let r = p.config.radius_m;
    let mut rng = Rng::new(seed);
    let (s, dz) = (2.0 * r, r * 2f64.sqrt());
    let shrink = dz / 20f64.to_radians().tan();
    let solid = p.materials[0].solid;
    let big = 1.2;
    let m = (big / s) as i64 + 1;
    'layers: for k in 0.. {
        let radius = big - k as f64 * shrink;
        assert!(radius > 0.0, "the mound holds fewer than {n} particles");
        let shift = if k % 2 == 1 { 0.5 * s } else { 0.0 };
        for j in -m..=m {
            for i in -m..=m {
                let (x, y) = (i as f64 * s + shift, j as f64 * s + shift);
                if x * x + y * y > radius * radius {
                    continue;
                }
                let q = [
                    x + rng.uniform(-0.02, 0.02) * r,
                    y + rng.uniform(-0.02, 0.02) * r,
                    r + k as f64 * dz + rng.uniform(-0.02, 0.0) * r,
                ];
                p.push(q, [0.0; 3], 0, solid);
                if p.len() == n {
                    break 'layers;
                }
            }
        }
    }
}

#[test]
fn a_resting_pile_of_5000_loses_kinetic_energy_monotonically_and_stays_above_the_grid() {
    let mats = materials();
    let mut grid = flat_grid(64);
    let mut p = Particles::new(&no_merge(), &mats, 1, Rng::new(0));
    mound(&mut p, 5000, 3);
    assert_eq!(p.len(), 5000);
    let mut ke = Vec::new();
    for _ in 0..90 {
        p.step(&mut grid, None, None, 1.0 / 60.0);
        ke.push(p.kinetic_energy());
    }
    // Monotonic down to the solver's noise floor: particles near the sleep threshold wake
    // and sleep, worth up to about 1% of the first step's energy; 2% is allowed.
    let floor = 0.02 * ke[0];
    for w in ke.windows(2) {
        assert!(w[1] <= w[0] + floor, "kinetic energy rose: {ke:?}");
    }
    assert!(ke.last().unwrap() < &(0.5 * ke[0]), "{ke:?}");
    for q in &p.pos {
        assert!(q[2] >= grid.sample(q[0], q[1]), "below the grid: {q:?}");
    }
}

/// Slope of a conical pile from the highest particle in each ring around the axis.
fn pile_angle(p: &Particles) -> f64 {
    let r = p.config.radius_m;
    let n = p.len() as f64;
    let (cx, cy) = (p.pos.iter().map(|q| q[0]).sum::<f64>() / n, p.pos.iter().map(|q| q[1]).sum::<f64>() / n);
    let ring = 2.0 * r;
    let mut top = vec![0.0f64; 200];
    for q in &p.pos {
        let d = ((q[0] - cx).powi(2) + (q[1] - cy).powi(2)).sqrt();
        let b = ((d / ring) as usize).min(199);
        top[b] = top[b].max(q[2] + r);
    }
    let peak = top.iter().copied().fold(0.0, f64::max);
    // Fit the flank between 25% and 85% of the peak's height.
    let pts: Vec<(f64, f64)> = top
        .iter()
        .enumerate()
        .filter(|(_, &h)| h > 0.25 * peak && h < 0.85 * peak)
        .map(|(b, &h)| ((b as f64 + 0.5) * ring, h))
        .collect();
    assert!(pts.len() >= 3, "too few rings on the flank: {top:?}");
    let m = pts.len() as f64;
    let (sx, sy) = (pts.iter().map(|a| a.0).sum::<f64>() / m, pts.iter().map(|a| a.1).sum::<f64>() / m);
    let sxy: f64 = pts.iter().map(|a| (a.0 - sx) * (a.1 - sy)).sum();
    let sxx: f64 = pts.iter().map(|a| (a.0 - sx).powi(2)).sum();
    (-sxy / sxx).atan()
}

#[test]
fn a_poured_pile_settles_at_the_angle_of_repose() {
    let mats = materials();
    let repose = mats[0].material.erosion.angle_of_repose_deg;
    let mut grid = flat_grid(80);
    let mut p = Particles::new(&no_merge(), &mats, 1, Rng::new(0));
    let mut rng = Rng::new(9);
    let r = p.config.radius_m;
    let solid = p.materials[0].solid;
    for step in 0..900 {
        if step < 600 {
            for _ in 0..5 {
                let q = [rng.uniform(-r, r), rng.uniform(-r, r), 0.8 + rng.uniform(0.0, 4.0 * r)];
                p.push(q, [0.0, 0.0, -1.0], 0, solid);
            }
        }
        p.step(&mut grid, None, None, 1.0 / 60.0);
    }
    let angle = pile_angle(&p).to_degrees();
    eprintln!("poured pile of {} particles: {angle:.1} deg (repose {repose} deg)", p.len());
    assert!((angle - repose).abs() < 5.0, "pile at {angle} deg, repose {repose} deg");
}

#[test]
fn ledger_holds_over_a_long_random_blade_run_with_particles() {
    let scene = Scene::load("blade_particles", &[]).unwrap();
    let mut world = SoilWorld::new(&scene, 7, None).unwrap();
    let start = world.ledger().total();
    let mut driver = common::RandomBlade::new(42, scene.dt_s);
    let mut most = 0;
    for step in 0..3000 {
        let (pose, vel) = driver.next();
        let r = world.step(pose, vel);
        assert!(r.wrench.force.iter().chain(&r.wrench.torque).all(|v| v.is_finite()), "step {step}");
        let parts = world.particles.as_ref().unwrap();
        most = most.max(parts.len());
        assert!(parts.pos.iter().all(|q| q.iter().all(|c| c.is_finite())), "step {step}");
        if step % 250 == 0 {
            let now = world.ledger().total();
            assert!(((now - start) / start).abs() < 1e-9, "step {step}: {start} -> {now}");
        }
    }
    let end = world.ledger();
    assert!(((end.total() - start) / start).abs() < 1e-9, "{start} -> {end:?}");
    assert_eq!(end.pile, 0.0, "with particles nothing joins the pile");
    assert!(most > 100, "the blade made only {most} particles");
}

#[test]
fn the_particle_limit_merges_instead_of_deleting() {
    let scene = Scene::load("blade_particles", &[("max_particles".into(), OverrideValue::Int(300))]).unwrap();
    let mut rig = BladeRig::new(&scene, 2, None).unwrap();
    let (s, before, after) =
        rig.run(&RigCommand { depth: 0.15, speed: 1.0, duration: 3.0, blade_angle: None }).unwrap();
    assert!(s.particles.iter().all(|&n| n <= 300.0), "over the limit");
    assert!(s.particles.contains(&300.0), "the limit was never reached");
    assert!(((after.total() - before.total()) / before.total()).abs() < 1e-9);
}

#[test]
fn same_seed_same_particles_bit_for_bit() {
    let scene = Scene::load("blade_particles", &[]).unwrap();
    let cmd = RigCommand { depth: 0.12, speed: 0.8, duration: 2.0, blade_angle: None };
    let run = |seed| {
        let mut rig = BladeRig::new(&scene, seed, None).unwrap();
        let (s, _, _) = rig.run(&cmd).unwrap();
        let p = rig.world.particles.as_ref().unwrap();
        let bits: Vec<u64> =
            p.pos.iter().flatten().chain(p.vel.iter().flatten()).map(|v| v.to_bits()).collect();
        (s.fx.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), s.particles, bits)
    };
    let a = run(4);
    assert!(a.1.last().unwrap() > &0.0);
    assert_eq!(a, run(4));
    assert_ne!(a.2, run(5).2);
}

#[test]
fn particles_load_the_wedge_and_are_absent_without_the_table() {
    let scene = Scene::load("blade_particles", &[]).unwrap();
    let mut rig = BladeRig::new(&scene, 0, None).unwrap();
    let (s, _, _) =
        rig.run(&RigCommand { depth: 0.1, speed: 0.8, duration: 2.0, blade_angle: None }).unwrap();
    assert!(s.surcharge.last().unwrap() > &0.0, "the particles in front made no surcharge");
    assert!(s.pile_solid.iter().all(|&v| v == 0.0));

    for name in ["blade_default", "blade_fee"] {
        let w = SoilWorld::new(&Scene::load(name, &[]).unwrap(), 0, None).unwrap();
        assert!(w.particles.is_none(), "{name} has particles");
        assert_eq!(w.ledger().particles, 0.0);
    }
    let off = Scene::load("blade_particles", &[("particles".into(), OverrideValue::Bool(false))]).unwrap();
    assert!(SoilWorld::new(&off, 0, None).unwrap().particles.is_none());
    let err = Scene::load("blade_particles", &[("particles.radius_m".into(), OverrideValue::Float(-1.0))])
        .unwrap_err()
        .to_string();
    assert!(err.contains("particles.radius_m") && err.contains("-1"), "{err}");
}
