//! Force versus compression of a slice.
//!
//! A slice of thickness `h` pressed by a contact of area `A` to depth `d`
//! (strain ε = d/h) resists with `F = E·A·ε/(1−ε)²`: linear elastic at small
//! strain with the food's Young's modulus `E`, stiffening as the flesh
//! densifies, so even bread stops before the probe reaches the board. A
//! viscous term `c·v`, larger for juicier food, adds to it while moving.

use super::catalog::Food;

/// Fingertip area of the closed gripper pushing down, m².
pub const PUSH_AREA_M2: f64 = 1.5e-4;
/// Area of one gripper pad squeezing a slice, m².
pub const PAD_AREA_M2: f64 = 4.0e-4;

/// One contact between the arm and a slice.
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    /// E·A, N.
    stiffness_n: f64,
    /// Uncompressed length along the compression, m.
    length_m: f64,
    /// Viscous coefficient, N·s/m.
    damping_n_s_m: f64,
}

impl Contact {
    /// The contact of area `area_m2` compressing `length_m` of `food`.
    pub fn new(food: &Food, area_m2: f64, length_m: f64) -> Self {
        Self {
            stiffness_n: food.youngs_modulus_kpa * 1e3 * area_m2,
            length_m,
            damping_n_s_m: 2.0 + 0.4 * food.water_pct,
        }
    }

    /// Reaction force at `depth_m` while compressing at `speed_m_s`.
    pub fn force_n(&self, depth_m: f64, speed_m_s: f64) -> f64 {
        if depth_m <= 0.0 {
            return 0.0;
        }
        let strain = (depth_m / self.length_m).min(0.95);
        self.stiffness_n * strain / (1.0 - strain).powi(2) + self.damping_n_s_m * speed_m_s
    }

    /// Quasi-static depth at which the reaction reaches `force_n`: the
    /// smaller root of `c(1−ε)² = ε` with `c = F/(E·A)`.
    pub fn depth_for_force_m(&self, force_n: f64) -> f64 {
        let c = force_n / self.stiffness_n;
        let strain = ((2.0 * c + 1.0) - (4.0 * c + 1.0).sqrt()) / (2.0 * c);
        strain * self.length_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::catalog::food;

    #[test]
    fn depth_for_force_inverts_the_force_law() {
        for name in ["carrot", "bread", "tomato"] {
            let contact = Contact::new(&food(name, false).unwrap(), PUSH_AREA_M2, 0.01);
            let depth = contact.depth_for_force_m(10.0);
            assert!((contact.force_n(depth, 0.0) - 10.0).abs() < 1e-9, "{name}");
            assert!(depth < 0.01, "{name} bottoms out");
        }
    }

    #[test]
    fn harder_food_compresses_less() {
        let d = |name| {
            Contact::new(&food(name, false).unwrap(), PUSH_AREA_M2, 0.01).depth_for_force_m(10.0)
        };
        assert!(d("carrot") < d("tomato"));
        assert!(d("tomato") < d("bread"));
    }
}
