//! Tractive performance of the compact track loader on each preset soil:
//! `cargo run --release -p soildoze-core --example tractive`. Prints drawbar pull against
//! slip (blade raised, belts at 1 m/s, level ground) and the cut depth that stalls the
//! machine, as Markdown tables.
use soildoze_core::vehicle::tractive::{drawbar_curve, stall_depth};

fn main() {
    let soils = ["sand", "loam", "clay", "gravel"];
    let belt = 1.0 / 3.3;
    let pulls: Vec<f64> = (0..=8).map(|k| 5000.0 * k as f64).collect();
    println!("Drawbar pull (kN) against steady slip, belts at 1 m/s, blade raised:\n");
    print!("| soil |");
    for p in &pulls {
        print!(" {:.0} kN |", p / 1000.0);
    }
    println!();
    println!("|---|{}", "---|".repeat(pulls.len()));
    for soil in soils {
        let curve = drawbar_curve(soil, belt, &pulls, 3.0, None).expect("the test runs");
        print!("| {soil} |");
        for p in curve {
            print!(" {:.3} |", p.slip);
        }
        println!();
    }
    println!("\nCut depth at which the machine driving at 1 m/s slows below 10% of its free speed:\n");
    println!("| soil | stall depth (m) | speed there (m/s) |\n|---|---|---|");
    for soil in soils {
        match stall_depth(soil, belt, 0.1, None).expect("the test runs") {
            Some((d, v)) => println!("| {soil} | {d:.3} | {v:.3} |"),
            None => println!("| {soil} | no stall down to the arms' lowest | - |"),
        }
    }
}
