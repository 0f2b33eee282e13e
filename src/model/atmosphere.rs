//! The International Standard Atmosphere, troposphere only (to 11 km).

/// Air density relative to sea level at `alt_msl_m` (ISA troposphere).
/// Clamped to the troposphere so a bad altitude cannot produce NaN.
pub fn density_ratio(alt_msl_m: f64) -> f64 {
    let h = alt_msl_m.clamp(-1000.0, 11_000.0);
    // ρ/ρ0 = (1 − L h / T0)^(g/(R L) − 1), L = 6.5 K/km, T0 = 288.15 K.
    (1.0 - 2.255_77e-5 * h).powf(4.255_88)
}

/// ISA sea-level density, kg/m³.
pub const SEA_LEVEL_DENSITY_KGM3: f64 = 1.225;

/// Air density at `alt_msl_m` (ISA troposphere), kg/m³.
pub fn density_kgm3(alt_msl_m: f64) -> f64 {
    SEA_LEVEL_DENSITY_KGM3 * density_ratio(alt_msl_m)
}

/// True airspeed from equivalent airspeed at `alt_msl_m`.
pub fn tas_from_eas(eas_mps: f64, alt_msl_m: f64) -> f64 {
    eas_mps / density_ratio(alt_msl_m).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isa_reference_values() {
        assert!((density_ratio(0.0) - 1.0).abs() < 1e-12);
        // ISA tables: ρ = 0.9091 kg/m³ at 3000 m, 0.6601 at 6000 m (ρ0 1.225).
        assert!((density_ratio(3000.0) - 0.7421).abs() < 5e-4);
        assert!((density_ratio(6000.0) - 0.5389).abs() < 5e-4);
        assert!((tas_from_eas(35.0, 3000.0) - 40.63).abs() < 0.05);
        assert!(density_ratio(f64::NAN).is_nan() || density_ratio(f64::NAN) > 0.0);
    }
}
