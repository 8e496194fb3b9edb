//! Material presets by name (E, ν, density with their sources), in one consistent unit system.
//!
//! Presets are given in the **mm–N–MPa–tonne** system: lengths in mm, forces in N, moduli and
//! stresses in MPa, densities in t/mm³ (so that density × gravity in mm/s² × volume in mm³ is a
//! force in N, and density × volume is a mass in tonnes). A problem written in another unit
//! system must give its values explicitly instead of a preset (or override every key).

/// A named material: Young's modulus (MPa), Poisson's ratio, density (t/mm³), and its source.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preset {
    /// The name used in problem files.
    pub name: &'static str,
    /// Young's modulus, MPa.
    pub youngs_modulus: f64,
    /// Poisson's ratio.
    pub poisson_ratio: f64,
    /// Density, t/mm³ (1 g/cm³ = 1e-9 t/mm³).
    pub density: f64,
    /// Where the numbers come from.
    pub source: &'static str,
}

/// The presets, by name (matched case-insensitively, ignoring `-`, `_` and spaces).
pub const PRESETS: [Preset; 5] = [
    Preset {
        name: "SS304",
        youngs_modulus: 193_000.0,
        poisson_ratio: 0.29,
        density: 8.00e-9,
        source: "AISI 304 stainless steel, annealed: ASM Aerospace Specification Metals / MatWeb (E 193 GPa, nu 0.29, 8.00 g/cm3)",
    },
    Preset {
        name: "Al6061",
        youngs_modulus: 68_900.0,
        poisson_ratio: 0.33,
        density: 2.70e-9,
        source: "aluminium 6061-T6: ASM Aerospace Specification Metals / MatWeb (E 68.9 GPa, nu 0.33, 2.70 g/cm3)",
    },
    Preset {
        name: "Ti6Al4V",
        youngs_modulus: 113_800.0,
        poisson_ratio: 0.342,
        density: 4.43e-9,
        source: "Ti-6Al-4V (grade 5), annealed: ASM Aerospace Specification Metals / MatWeb (E 113.8 GPa, nu 0.342, 4.43 g/cm3)",
    },
    Preset {
        name: "PLA",
        youngs_modulus: 3_500.0,
        poisson_ratio: 0.36,
        density: 1.24e-9,
        source: "polylactic acid, typical of printed parts: NatureWorks Ingeo 4043D data sheet (tensile modulus 3.6 GPa, 1.24 g/cm3), nu 0.36 (common handbook value)",
    },
    Preset {
        name: "unit",
        youngs_modulus: 1.0,
        poisson_ratio: 0.3,
        density: 1.0,
        source: "dimensionless E = 1, nu = 0.3, density 1 (top88 and textbook benchmarks)",
    },
];

/// The preset called `name`, if any.
pub fn preset(name: &str) -> Option<&'static Preset> {
    let key = |s: &str| {
        s.chars()
            .filter(|c| !matches!(c, '-' | '_' | ' '))
            .collect::<String>()
            .to_ascii_lowercase()
    };
    let k = key(name);
    PRESETS.iter().find(|p| key(p.name) == k)
}

/// The preset names, for error messages.
pub fn preset_names() -> String {
    PRESETS
        .iter()
        .map(|p| format!("\"{}\"", p.name))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_found_by_loose_names() {
        assert_eq!(preset("ss-304").map(|p| p.name), Some("SS304"));
        assert_eq!(preset("al_6061").map(|p| p.name), Some("Al6061"));
        assert!(preset("unobtainium").is_none());
    }

    #[test]
    fn preset_values_are_physical() {
        for p in PRESETS {
            assert!(p.youngs_modulus > 0.0 && p.poisson_ratio > 0.0 && p.poisson_ratio < 0.5);
            assert!(p.density > 0.0);
        }
    }
}
