//! Soil state: void ratio, relative density and moist unit weight (seed, "Specifying
//! Density of Soil").

/// Density of water, kg/m^3.
pub const WATER_DENSITY: f64 = 1000.0;
/// Specific weight of water, N/m^3 (the seed's gamma_w).
pub const WATER_UNIT_WEIGHT: f64 = 9810.0;
/// Standard gravity, m/s^2, consistent with [`WATER_UNIT_WEIGHT`] / [`WATER_DENSITY`].
pub const GRAVITY: f64 = WATER_UNIT_WEIGHT / WATER_DENSITY;

/// Relative density `I_d` in [0, 1] (the seed writes it in percent) of void ratio `e`:
/// `I_d = (e_max - e) / (e_max - e_min)`. Not clamped: a void ratio outside
/// `[e_min, e_max]` gives a value outside [0, 1].
pub fn relative_density(e: f64, e_min: f64, e_max: f64) -> f64 {
    (e_max - e) / (e_max - e_min)
}

/// Void ratio of relative density `i_d` in [0, 1]; the inverse of [`relative_density`].
pub fn void_ratio(i_d: f64, e_min: f64, e_max: f64) -> f64 {
    e_max - i_d * (e_max - e_min)
}

/// Moist unit weight, N/m^3: `gamma = rho_p / rho_w * gamma_w * (1 + w) / (1 + e)` for
/// particle density `rho_p` (kg/m^3), gravimetric water content `w` and void ratio `e`.
pub fn moist_unit_weight(particle_density: f64, water_content: f64, e: f64) -> f64 {
    particle_density / WATER_DENSITY * WATER_UNIT_WEIGHT * (1.0 + water_content) / (1.0 + e)
}

/// Solid volume of a bulk volume `v` at void ratio `e`: `v / (1 + e)` (the soil ledger's
/// unit: compaction changes `e` and `v`, never this).
pub fn solid_volume(v: f64, e: f64) -> f64 {
    v / (1.0 + e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_density_round_trips_and_hits_its_ends() {
        let (e_min, e_max) = (0.45, 0.85);
        assert_eq!(relative_density(e_max, e_min, e_max), 0.0);
        assert_eq!(relative_density(e_min, e_min, e_max), 1.0);
        for k in 0..=10 {
            let i_d = k as f64 / 10.0;
            let e = void_ratio(i_d, e_min, e_max);
            assert!((relative_density(e, e_min, e_max) - i_d).abs() < 1e-14);
        }
    }

    #[test]
    fn unit_weight_of_dry_quartz_sand_matches_textbook() {
        // Gs = 2.65, e = 0.6, dry: gamma_d = Gs gamma_w / (1 + e) = 16.25 kN/m^3 (Das,
        // Principles of Geotechnical Engineering, eq. 3.17).
        let g = moist_unit_weight(2650.0, 0.0, 0.6);
        assert!((g - 2.65 * 9810.0 / 1.6).abs() < 1e-9);
        // Water adds its mass fraction: gamma = gamma_d (1 + w).
        let g_moist = moist_unit_weight(2650.0, 0.1, 0.6);
        assert!((g_moist - 1.1 * g).abs() < 1e-9);
        // Looser soil weighs less per volume.
        assert!(moist_unit_weight(2650.0, 0.1, 0.8) < g_moist);
    }

    #[test]
    fn solid_volume_is_invariant_under_compaction() {
        // One cubic metre at e = 0.8 compacted to e = 0.5 keeps its solids.
        let vs = solid_volume(1.0, 0.8);
        let v_after = vs * (1.0 + 0.5);
        assert!((solid_volume(v_after, 0.5) - vs).abs() < 1e-15);
    }
}
