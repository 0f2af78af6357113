//! The info of a grading step: every key the env reports beside its observation, defined
//! once here and converted generically by the binding (the single env's dict, the vector
//! env's arrays). The keys are the same on every step of a scene: a value that does not
//! exist this step (the soil under an edge off the grid) is NaN, or an empty name.

use crate::env::task::GradingTask;
use crate::info::Info;

/// How far ahead of the edge the ground truth is read, m: the soil being cut next.
const TRUTH_AHEAD_M: f64 = 0.1;

impl GradingTask {
    /// The info of the last step (after a reset: of the episode's start).
    pub fn info(&self) -> Info {
        let s = self.last();
        let mut d = Info::with_capacity(32);
        d.float("reward_progress", s.reward.progress);
        d.float("reward_stall", s.reward.stall);
        d.float("reward_effort", s.reward.effort);
        d.flag("stalled", s.stalled);
        d.floats("blade_force_n", &s.blade_force);
        d.float("speed_m_s", s.speed);
        d.float("volume_error_m3", s.volume_error);
        d.float("rms_error_m", s.rms_error);
        let ledger = s.ledger;
        d.float("soil_solid_volume_m3", ledger.grid + ledger.pile + ledger.particles);
        d.float("spilled_solid_volume_m3", ledger.spilled);
        let edge = self.edge();
        d.floats("edge_m", &edge);
        // The FEE of the last step over the blade's slices in contact.
        let c = self.world.blade.contact();
        for (name, v) in
            ["fee_term_gamma_n", "fee_term_c_n", "fee_term_q_n", "fee_term_ca_n"].into_iter().zip(c.terms)
        {
            d.float(name, v);
        }
        d.float("fee_depth_m", c.depth);
        d.float("fee_beta_rad", c.beta);
        d.float("fee_surcharge_n_m", c.surcharge);
        // Ground truth of the soil just ahead of the edge.
        match self.world.soil_at(edge[0] + TRUTH_AHEAD_M, edge[1]) {
            Some((m, p)) => {
                d.text("soil_material", &self.world.materials[m].material.name);
                d.float("soil_friction_angle_rad", p.friction_angle);
                d.float("soil_cohesion_pa", p.cohesion);
                d.float("soil_unit_weight_n_m3", p.unit_weight);
                d.float("soil_void_ratio", p.void_ratio);
                d.float("soil_relative_density", p.relative_density);
            }
            None => {
                d.text("soil_material", "");
                for k in [
                    "soil_friction_angle_rad",
                    "soil_cohesion_pa",
                    "soil_unit_weight_n_m3",
                    "soil_void_ratio",
                    "soil_relative_density",
                ] {
                    d.float(k, f64::NAN);
                }
            }
        }
        self.carrier().add_info(&mut d);
        if self.config.site.is_some() {
            d.float("reward_time", s.reward.time);
            d.float("reward_fail", s.reward.fail);
            d.flag("leveled", s.leveled);
            d.flag("out_of_bounds", s.out_of_bounds);
            let t = self.target();
            d.floats("target_grade", &[t.z0, t.slope, t.x_ref]);
        }
        d
    }
}
