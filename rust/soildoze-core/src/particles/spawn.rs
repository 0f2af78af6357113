//! Carved soil entering the particles: solids wait per slice and material until they make
//! a full particle, which is placed in front of the blade in the slice it came from.

use super::*;

impl Particles {
    /// Carved solids of material `m` from slice `k`: they wait to become particles.
    pub fn add_carved(&mut self, k: usize, m: usize, solid: f64) {
        let n = self.materials.len();
        self.pending[k * n + m] += solid;
        self.fed[k] = true;
    }

    /// Turns the waiting solids into particles in front of the blade's face, each in
    /// its slice, spread over the face up to the cut `depth[k]` (m) above the edge.
    pub fn spawn(&mut self, blade: &BladeBox, depths: &[f64]) -> usize {
        let n = self.materials.len();
        let r = self.config.radius_m;
        let (edge, up, lat, normal) = blade.frame();
        let w_s = blade.width / self.slices as f64;
        let s = blade.pose.angle.sin().max(0.2);
        let mut spawned = 0;
        for k in 0..self.slices {
            let fed = std::mem::replace(&mut self.fed[k], false);
            let top = (depths.get(k).copied().unwrap_or(0.0).max(2.0 * r) / s).min(blade.height);
            let lo = -0.5 * blade.width + k as f64 * w_s;
            for m in 0..n {
                let full = self.materials[m].solid;
                loop {
                    let waiting = self.pending[k * n + m];
                    let amount = if waiting >= full {
                        full
                    } else if !fed && waiting > 0.0 {
                        waiting
                    } else {
                        break;
                    };
                    self.pending[k * n + m] = if amount == waiting { 0.0 } else { waiting - amount };
                    let a = self.rng.uniform(r.min(0.5 * top), top.max(r));
                    let l = lo + self.rng.uniform(r.min(0.5 * w_s), (w_s - r).max(0.5 * w_s));
                    let off = r * 1.05;
                    let p = [
                        edge[0] + a * up[0] + l * lat[0] + off * normal[0],
                        edge[1] + a * up[1] + l * lat[1] + off * normal[1],
                        edge[2] + a * up[2] + l * lat[2] + off * normal[2],
                    ];
                    self.push(p, [0.0; 3], m as u16, amount);
                    spawned += 1;
                    self.spawned_now += 1;
                }
            }
        }
        spawned
    }
}
