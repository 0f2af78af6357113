//! SoilDozeLevel-v0's site task: piles dumped by the seed, a target grade whose cut and
//! fill balance, the belts driven by the action, the site's bounds; and the blade's
//! spreading of what it carries (`pile.spread_under_edge`).

use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::env::GradingTask;
use soildoze_core::tool::blade::BladePose;
use soildoze_core::world::SoilWorld;

fn level_scene(piles: [usize; 2], volume: [f64; 2]) -> Scene {
    let mut scene = Scene::load("soildoze_level_v0", &[]).unwrap();
    let site = scene.task.as_mut().unwrap().site.as_mut().unwrap();
    site.pile_count = piles;
    site.pile_volume_m3 = volume;
    scene
}

/// The surface minus the target over the site's cells, m, and the cell area.
fn site_errors(t: &GradingTask) -> (Vec<f64>, f64) {
    let g = &t.world.grid;
    let site = t.config.site.as_ref().unwrap();
    let target = t.target();
    let mut out = Vec::new();
    for iy in 0..g.ny() {
        for ix in 0..g.nx() {
            let [x, y] = g.cell_center(ix, iy);
            if (site.site_x_m[0]..=site.site_x_m[1]).contains(&x)
                && (site.site_y_m[0]..=site.site_y_m[1]).contains(&y)
            {
                out.push(g.surface()[g.index(ix, iy)] - target.at(x));
            }
        }
    }
    (out, g.cell_area())
}

#[test]
fn a_dumped_pile_is_a_cone_of_the_drawn_volume_at_the_soils_repose() {
    // One pile of 1.5 m^3 against the same seed's ground without it: the surface rises by
    // the cone's bulk volume (within its cells' discretisation, 2 %), no higher than the
    // cone's apex, and the grid gains its solids at the loose void ratio.
    for seed in [0, 1, 2] {
        let bare = GradingTask::new(&level_scene([0, 0], [1.5, 1.5]), seed, None).unwrap();
        let dumped = GradingTask::new(&level_scene([1, 1], [1.5, 1.5]), seed, None).unwrap();
        let (a, b) = (bare.world.grid.surface(), dumped.world.grid.surface());
        let area = bare.world.grid.cell_area();
        let rise: Vec<f64> = a.iter().zip(b).map(|(a, b)| b - a).collect();
        let bulk: f64 = rise.iter().sum::<f64>() * area;
        let m = &dumped.world.materials[0];
        let apex = (3.0 * 1.5 / (std::f64::consts::PI * m.tan_repose)).cbrt() * m.tan_repose;
        eprintln!(
            "seed {seed}: bulk {bulk:.4} m^3, highest rise {:.3} m (apex {apex:.3})",
            rise.iter().fold(0.0f64, |x, &y| x.max(y))
        );
        assert!((bulk - 1.5).abs() < 0.03, "seed {seed}: {bulk} m^3 dumped against 1.5");
        assert!(rise.iter().all(|&r| r >= 0.0 && r <= apex + 1e-9));
        let solids = dumped.ledger().grid - bare.ledger().grid;
        assert!((solids - bulk / (1.0 + m.loose_void_ratio)).abs() < 1e-9 * bulk, "{solids} m^3 of solids");
    }
}

#[test]
fn the_target_balances_cut_and_fill_and_its_slope_is_within_its_bound() {
    let scene = Scene::load("soildoze_level_v0", &[]).unwrap();
    let max = scene.task.as_ref().unwrap().site.as_ref().unwrap().grade_slope_max;
    let mut slopes = Vec::new();
    for seed in 0..6 {
        let t = GradingTask::new(&scene, seed, None).unwrap();
        let (d, area) = site_errors(&t);
        let (net, abs) = (d.iter().sum::<f64>() * area, d.iter().map(|v| v.abs()).sum::<f64>() * area);
        // A plane through the mean, sloping about the site's centre: the sum vanishes.
        assert!(net.abs() < 1e-9 * abs, "seed {seed}: cut minus fill {net} m^3 of {abs}");
        assert!((abs - t.last().volume_error).abs() < 1e-9 * abs, "seed {seed}: the task's error differs");
        assert!(t.target().slope.abs() <= max);
        slopes.push(t.target().slope);
    }
    assert!(slopes.windows(2).any(|w| w[0] != w[1]), "every seed drew the same slope");
}

#[test]
fn the_belts_drive_reverse_and_skid_steer_the_machine() {
    let scene = Scene::load("soildoze_level_v0", &[]).unwrap();
    let run = |belts: [f64; 2], steps: usize| {
        let mut t = GradingTask::new(&scene, 4, None).unwrap();
        let mut speed = 0.0;
        for _ in 0..steps {
            speed = t.step([belts[0], belts[1], 0.3, 0.0]).speed;
        }
        (t, speed)
    };
    // A belt command of 1 is the task's 1 m/s; the tracks slip a little on loam.
    let (fwd, v) = run([1.0, 1.0], 20);
    assert!((0.9..=1.0).contains(&v), "forward at {v} m/s");
    let (_, v) = run([-0.5, -0.5], 20);
    assert!((-0.5..=-0.45).contains(&v), "reverse at {v} m/s");
    assert!(fwd.edge()[1].abs() < 0.05, "straight ahead drifted {} m", fwd.edge()[1]);
    // Counter-rotating at 0.3: a turn to the left (+yaw) on the spot.
    let (spin, _) = run([-0.3, 0.3], 10);
    let yaw = spin.pose().yaw;
    assert!(yaw > 0.3, "turned {yaw} rad in 1 s");
}

#[test]
fn leaving_the_site_ends_the_episode_with_the_fail_penalty() {
    let scene = Scene::load("soildoze_level_v0", &[]).unwrap();
    let mut t = GradingTask::new(&scene, 0, None).unwrap();
    let site = t.config.site.clone().unwrap();
    let mut last = None;
    for _ in 0..200 {
        let s = t.step([-1.0, -1.0, 0.3, 0.0]);
        if s.terminated {
            last = Some(s);
            break;
        }
    }
    let s = last.expect("backing off the site never ended the episode");
    assert!(s.out_of_bounds && !s.leveled);
    assert_eq!(s.reward.fail, -site.fail_penalty);
    assert!(t.edge()[0] < site.site_x_m[0] - site.bounds_margin_m);
}

#[test]
fn a_blade_above_the_ground_spreads_what_it_carries_to_its_edge() {
    // Cut 0.1 m for a metre to load the pile, then carry it on with the edge 5 cm above
    // the original ground: spreading fills the strip behind the edge up to the edge, not
    // above it, until the pile is spent; without it the ground there stays bare.
    let gap = 0.05;
    let xs: Vec<f64> = (0..19).map(|k| 1.7 + 0.1 * k as f64).collect();
    let run = |spread: bool| {
        let ov = [("pile.spread_under_edge".to_owned(), OverrideValue::Bool(spread))];
        let scene = Scene::load("blade_default", &ov).unwrap();
        let mut world = SoilWorld::new(&scene, 0, None).unwrap();
        let z0 = world.grid.sample(1.0, 0.0);
        let ground: Vec<f64> = xs.iter().map(|&x| world.grid.sample(x, 0.0)).collect();
        let before = world.ledger().total();
        let dt = scene.dt_s;
        let mut pose = BladePose { edge: [0.5, 0.0, z0 - 0.1], yaw: 0.0, angle: 80f64.to_radians() };
        let v = 0.5;
        while pose.edge[0] < 1.5 {
            pose.edge[0] += v * dt;
            world.step(pose, [v, 0.0, 0.0]);
        }
        let carried = world.pile.total();
        pose.edge[2] = z0 + gap;
        while pose.edge[0] < 4.0 {
            pose.edge[0] += v * dt;
            world.step(pose, [v, 0.0, 0.0]);
        }
        assert!((world.ledger().total() - before).abs() < 1e-12, "the ledger drifted");
        // The ground along the centreline from 1.7 m to 3.5 m, before and after.
        let after: Vec<f64> = xs.iter().map(|&x| world.grid.sample(x, 0.0)).collect();
        (carried, world.pile.total(), ground, after, z0 + gap)
    };
    let (carried, left, ground, after, edge) = run(true);
    eprintln!("carried {carried:.4} m^3 of solids, {left:.4} left; edge {edge:.3}, ground {ground:.3?} -> {after:.3?}");
    assert!(carried > 0.0 && left < 0.1 * carried, "the pile was not spread: {left} of {carried} m^3 left");
    // Where the pile was still carried (the first half metre) the ground is at the edge.
    for (x, z) in xs.iter().zip(&after).take(5) {
        assert!((z - edge).abs() < 0.01, "at x {x}: {z} m, the edge at {edge}");
    }
    for ((x, z), g) in xs.iter().zip(&after).zip(&ground) {
        assert!(*z <= edge.max(*g) + 0.01, "at x {x}: spread to {z} m above the edge {edge}");
    }
    let (_, kept, ground, bare, edge) = run(false);
    for ((x, z), g) in xs.iter().zip(&bare).zip(&ground) {
        if *g < edge - 0.01 {
            assert!((z - g).abs() < 1e-9, "at x {x}: without spreading {g} m became {z}");
        }
    }
    assert!(kept > left);
}
