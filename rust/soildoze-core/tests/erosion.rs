//! Erosion over whole runs of the soil world: a cut in undisturbed clay stands (its height
//! is far below the clay's critical height), loose gravel runs to its angle of repose
//! whichever way its faces point (along the grid's axes and its diagonals alike), and the
//! soil ledger stays exact.

use soildoze_core::config::{ErosionConfig, Scene};
use soildoze_core::terrain::Grid;
use soildoze_core::tool::blade::BladePose;
use soildoze_core::world::SoilWorld;

/// `blade_default` on flat ground of one material (`relative_density` for every stratum,
/// or the material's own), erosion on and allowed to converge within a step, compaction
/// off (nothing but erosion changes the soil once the blade has left).
fn flat_scene(material: &str, relative_density: Option<f64>) -> Scene {
    let mut scene = Scene::load("blade_default", &[]).unwrap();
    scene.terrain.slope_x = 0.0;
    scene.terrain.slope_y = 0.0;
    scene.terrain.noise = None;
    scene.terrain.mounds = None;
    for l in &mut scene.soil.layers {
        l.material = material.to_owned();
        l.relative_density = relative_density;
    }
    scene.compaction = None;
    scene.erosion = Some(ErosionConfig { max_iterations: 50, rate: 0.5 });
    scene
}

/// Cuts `depth` m deep for `distance` m from (x, y) along heading `yaw`, leaves the pile
/// ahead of the blade, takes the blade off the grid and lets erosion work for `settle`
/// steps. Returns the world and its ledger's total before and after.
fn cut_and_settle(
    scene: &Scene,
    (x, y, yaw): (f64, f64, f64),
    depth: f64,
    distance: f64,
    settle: usize,
) -> (SoilWorld, f64, f64) {
    let mut world = SoilWorld::new(scene, 3, None).unwrap();
    let before = world.ledger().total();
    let speed = 0.5;
    let dt = scene.dt_s;
    let mut pose = BladePose { edge: [x, y, -depth], yaw, angle: 80f64.to_radians() };
    let f = pose.forward();
    let v = [speed * f[0], speed * f[1], 0.0];
    for _ in 0..(distance / (speed * dt)).round() as usize {
        pose.edge[0] += v[0] * dt;
        pose.edge[1] += v[1] * dt;
        world.step(pose, v);
    }
    world.release_pile(&pose);
    // Far off the grid's corner and high above it: the blade neither cuts nor holds soil.
    let away = BladePose { edge: [50.0, 50.0, 5.0], ..pose };
    for _ in 0..settle {
        world.step(away, [0.0; 3]);
    }
    let after = world.ledger().total();
    (world, before, after)
}

/// The face of the 2x2-cell block with corner cell (ix, iy): the angle from the horizontal
/// of the plane fitted through its four centres, degrees.
fn face_deg(g: &Grid, ix: usize, iy: usize) -> f64 {
    let h = |ix: usize, iy: usize| g.height(g.index(ix, iy));
    let (h00, h10, h01, h11) = (h(ix, iy), h(ix + 1, iy), h(ix, iy + 1), h(ix + 1, iy + 1));
    let l = g.cell_size();
    let gx = ((h10 - h00) + (h11 - h01)) / (2.0 * l);
    let gy = ((h01 - h00) + (h11 - h10)) / (2.0 * l);
    gx.hypot(gy).atan().to_degrees()
}

/// The steepest 2x2-cell face of the whole grid, degrees, and its block's corner cell.
fn steepest_face(g: &Grid) -> (f64, (usize, usize)) {
    let mut best = (0.0, (0, 0));
    for iy in 0..g.ny() - 1 {
        for ix in 0..g.nx() - 1 {
            let a = face_deg(g, ix, iy);
            if a > best.0 {
                best = (a, (ix, iy));
            }
        }
    }
    best
}

fn assert_ledger_exact(before: f64, after: f64) {
    assert!(((after - before) / before).abs() < 1e-12, "ledger {before} -> {after}");
}

#[test]
fn a_shallow_cut_in_undisturbed_clay_stands_and_stays_undisturbed() {
    // Clay at its own density: c 30 kPa, phi 22 deg, gamma 17.6 kN/m^3, so its critical
    // height 4 c / gamma tan(45 deg + phi / 2) is about 10 m; a 0.2 m cut is 2 % of it.
    let scene = flat_scene("clay", None);
    let (world, before, after) = cut_and_settle(&scene, (1.0, 0.0, 0.0), 0.2, 0.8, 240);
    assert_ledger_exact(before, after);
    let g = &world.grid;
    // The trench's back wall, where the blade went in at x = 1 m, across the middle of the
    // blade's width (its sides carry the windrows): a step of 0.2 m over one cell. The
    // pile, left at x = 1.8 m, is loose clay and runs back down the trench at 40 deg, but
    // not this far.
    let (wall_x0, wall_x1) = (0.7, 1.25);
    let (_, iy0) = g.cell_at(1.0, -0.5).unwrap();
    let (_, iy1) = g.cell_at(1.0, 0.5).unwrap();
    let (ix0, _) = g.cell_at(wall_x0, 0.0).unwrap();
    let (ix1, _) = g.cell_at(wall_x1, 0.0).unwrap();
    for iy in iy0..iy1 {
        let steepest = (ix0..ix1).map(|ix| face_deg(g, ix, iy)).fold(0.0, f64::max);
        assert!(steepest > 60.0, "row {iy}: the wall slumped to {steepest:.1} deg");
        for ix in ix0..=ix1 {
            let top = g.top(g.index(ix, iy)).unwrap();
            assert!(!top.disturbed, "cell ({ix}, {iy}) near the wall is disturbed: {top:?}");
        }
    }
    // The floor is 0.2 m below the lip: the cut is really there.
    let lip = g.height(g.index(ix0, iy0));
    let floor = g.height(g.index(ix1, iy0));
    assert!((lip - floor - 0.2).abs() < 0.02, "lip {lip}, floor {floor}");
}

/// Loose gravel (the strata at their loosest) cut 0.1 m deep with the blade heading
/// `yaw_deg`, its pile left ahead of the blade: every face relaxes to 38 deg, within 3 deg.
fn loose_gravel_runs_to_repose(yaw_deg: f64, start: (f64, f64)) {
    let scene = flat_scene("gravel", Some(0.0));
    let repose = 38.0;
    let (world, before, after) =
        cut_and_settle(&scene, (start.0, start.1, yaw_deg.to_radians()), 0.1, 0.6, 240);
    assert_ledger_exact(before, after);
    let (steepest, at) = steepest_face(&world.grid);
    assert!(
        (steepest - repose).abs() <= 3.0,
        "heading {yaw_deg} deg: steepest face {steepest:.2} deg at {at:?}, repose {repose} deg"
    );
}

#[test]
fn loose_gravel_cut_along_an_axis_relaxes_to_repose() {
    loose_gravel_runs_to_repose(0.0, (1.5, 0.0));
}

#[test]
fn loose_gravel_cut_along_a_diagonal_relaxes_to_repose() {
    // The trench, its windrows and the pile all run along the grid's diagonal.
    loose_gravel_runs_to_repose(45.0, (1.5, -0.4));
}

#[test]
fn at_the_scenes_own_pace_loose_gravel_still_settles_at_repose() {
    // blade_default relaxes one round per step at rate 0.4: slower, to the same slopes.
    let mut scene = flat_scene("gravel", Some(0.0));
    scene.erosion = Scene::load("blade_default", &[]).unwrap().erosion;
    assert_eq!(scene.erosion, Some(ErosionConfig { max_iterations: 1, rate: 0.4 }));
    let (world, before, after) = cut_and_settle(&scene, (1.5, -0.4, 45f64.to_radians()), 0.1, 0.6, 600);
    assert_ledger_exact(before, after);
    let (steepest, at) = steepest_face(&world.grid);
    assert!((steepest - 38.0).abs() <= 3.0, "steepest face {steepest:.2} deg at {at:?}, repose 38 deg");
}

#[test]
fn a_diagonal_windrow_of_disturbed_gravel_settles_at_repose() {
    // Dense gravel (its own density) whose pile is dumped as one windrow along the
    // diagonal: only the loose soil of the windrow moves, and it stands at repose.
    let scene = flat_scene("gravel", None);
    let (world, before, after) = cut_and_settle(&scene, (1.5, -0.4, 45f64.to_radians()), 0.1, 0.6, 240);
    assert_ledger_exact(before, after);
    let g = &world.grid;
    // The steepest face among blocks whose highest cell is topped by disturbed soil.
    let mut steepest = 0.0_f64;
    for iy in 0..g.ny() - 1 {
        for ix in 0..g.nx() - 1 {
            let cells = [(ix, iy), (ix + 1, iy), (ix, iy + 1), (ix + 1, iy + 1)].map(|(x, y)| g.index(x, y));
            let high = cells.into_iter().max_by(|&a, &b| g.height(a).total_cmp(&g.height(b))).unwrap();
            if g.top(high).is_some_and(|l| l.disturbed) {
                steepest = steepest.max(face_deg(g, ix, iy));
            }
        }
    }
    assert!((steepest - 38.0).abs() <= 3.0, "steepest loose face {steepest:.2} deg, repose 38 deg");
}
