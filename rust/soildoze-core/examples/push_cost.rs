//! What shoving loose soil costs the blade: `cargo run --release -p soildoze-core --example
//! push_cost`. A blade skimming flat sand (d = 0) at 0.5 m/s with a 2.5 kN pile ahead
//! (`blade_fee`), then with 5.1 kN of sand particles ahead (`blade_particles`, merging off);
//! prints the mean force along travel once the soil moves with the blade.
use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::terrain::grid::{Grid, Layer};
use soildoze_core::tool::blade::BladePose;
use soildoze_core::world::SoilWorld;

const SPEED: f64 = 0.5;

/// The mean force along travel and the mean pile weight over the last 3/4 of `steps`.
fn skim(world: &mut SoilWorld, steps: usize, settle: usize) -> (f64, f64) {
    let dt = world.scene.dt_s;
    let mut pose = BladePose { edge: [1.0, 0.0, 0.0], yaw: 0.0, angle: 80f64.to_radians() };
    for _ in 0..settle {
        world.step(pose, [0.0; 3]);
    }
    let (mut fx, mut pile) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        pile.push(world.ledger().pile * world.materials[0].solid_unit_weight);
        pose.edge[0] += SPEED * dt;
        fx.push(world.step(pose, [SPEED, 0.0, 0.0]).wrench.force[0]);
    }
    let mean = |v: &[f64]| v[steps / 4..].iter().sum::<f64>() / (steps - steps / 4) as f64;
    (mean(&fx), mean(&pile))
}

fn main() {
    // The pile: 2.5 kN of sand spread over the slices.
    let scene = Scene::load("blade_fee", &[]).unwrap();
    let mut world = SoilWorld::new(&scene, 0, None).unwrap();
    let n = world.blade.slices.len();
    let weight = 2500.0;
    for k in 0..n {
        world.pile.add(k, 0, weight / world.materials[0].solid_unit_weight / n as f64);
    }
    let (fx, now) = skim(&mut world, 90, 0);
    println!(
        "pile of {weight:.0} N (mean {now:.0} N as its ends leave windrows), d = 0, {SPEED} m/s: \
         mean fx {fx:.0} N ({:.3} W)",
        fx / now
    );

    // The particles: a heap of 5.1 kN against the face on flat sand.
    let scene =
        Scene::load("blade_particles", &[("particles.merge".into(), OverrideValue::Bool(false))]).unwrap();
    let mut world = SoilWorld::new(&scene, 0, None).unwrap();
    let (nx, ny, cell, origin) =
        (world.grid.nx(), world.grid.ny(), world.grid.cell_size(), world.grid.origin());
    let mut g = Grid::new(nx, ny, cell, origin, vec![-1.0; nx * ny]);
    for i in 0..nx * ny {
        g.push_layer(i, Layer { thickness: 1.0, void_ratio: 0.7, material: 0, disturbed: false });
    }
    world.grid = g;
    let p = world.particles.as_mut().unwrap();
    let (r, solid) = (p.config.radius_m, p.materials[0].solid);
    let each = solid * p.materials[0].unit_weight;
    let want = (5100.0 / each).round() as usize;
    let (height, tan) = (0.55, 33f64.to_radians().tan());
    'fill: for k in 0.. {
        let z = r + 2.0 * r * k as f64;
        let nx = ((height - z) / tan / (2.0 * r)) as usize;
        for j in 0..19 {
            for i in 0..nx {
                let q = [1.0 + 1.2 * r + 2.0 * r * i as f64, -0.9 + 0.1 * j as f64, z];
                for dy in [0.0, 2.0 * r] {
                    p.push([q[0], q[1] + dy, q[2]], [0.0; 3], 0, solid);
                    if p.len() == want {
                        break 'fill;
                    }
                }
            }
        }
    }
    let weight = p.len() as f64 * each;
    let (fx, _) = skim(&mut world, 120, 30);
    println!("particles of {weight:.0} N, d = 0, {SPEED} m/s: mean fx {fx:.0} N ({:.3} W)", fx / weight);
}
