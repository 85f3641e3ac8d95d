//! The paper's foods and slice types.
//!
//! Foods come from `data/food-catalog.csv` (reference labels and physical
//! values, compiled into the binary): the 21 raw foods of the paper and the
//! 7 boiled variants of its cooked-vs-uncooked study. Slice types are the
//! paper's 14: eight normal cuts from 3 to 50 mm, four angled cuts at ±30°,
//! and two in-hand cuts between the tongs. A trial's slice *number* (1–10 in
//! the playing set) maps to a slice type per food by [`slice_type_of`].

use pwf_protocol::messages::{Hardness, Juiciness, Trial, TrialKind};

const CATALOG_CSV: &str = include_str!("../../data/food-catalog.csv");

/// Outline of a slice's cut face seen from above.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// Discs: apple, carrot, cucumber, …
    Round,
    /// Long narrow pieces: celery, bell pepper.
    Strip,
    /// Squares: bread, cheddar, spam.
    Rectangle,
    /// Lumpy outlines: steak, pear, strawberry.
    Irregular,
}

/// One food of the catalog, raw or boiled.
#[derive(Debug, Clone, PartialEq)]
pub struct Food {
    /// Name as in the paper, e.g. `bell pepper`.
    pub name: String,
    /// Boiled for 10 minutes.
    pub cooked: bool,
    /// Human hardness label.
    pub hardness: Hardness,
    /// Human juiciness label.
    pub juiciness: Juiciness,
    /// Young's modulus of the flesh, kPa.
    pub youngs_modulus_kpa: f64,
    /// Water content, % by mass.
    pub water_pct: f64,
    /// Juice a firm squeeze expresses, % of the slice's mass: what the
    /// juiciness label judges, which total water does not settle (a carrot
    /// holds as much water as an apple and gives far less of it).
    pub juice_pct: f64,
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Outline of the cut face.
    pub shape: Shape,
    /// Typical cross-section of a slice, mm.
    pub size_mm: f64,
    /// Cut-face colour, RGB.
    pub face_rgb: [u8; 3],
    /// Skin or crust colour at the rim, RGB.
    pub rim_rgb: [u8; 3],
}

impl Food {
    /// The id chunk used in trial ids: `bell-pepper`, `apple-boiled`.
    pub fn slug(&self) -> String {
        let base = self.name.replace(' ', "-");
        if self.cooked {
            format!("{base}-boiled")
        } else {
            base
        }
    }

    /// Index of this food among the raw foods (boiled ones share their raw index).
    pub fn raw_index(&self) -> usize {
        catalog()
            .iter()
            .filter(|f| !f.cooked)
            .position(|f| f.name == self.name)
            .expect("every boiled food has a raw one")
    }
}

fn parse_rgb(field: &str) -> [u8; 3] {
    let parts: Vec<u8> = field
        .split('-')
        .map(|p| p.parse().expect("catalog colour is r-g-b"))
        .collect();
    [parts[0], parts[1], parts[2]]
}

/// One row of the catalog file, as its header names the columns.
#[derive(serde::Deserialize)]
struct CatalogRow {
    food: String,
    cooked: String,
    hardness: Hardness,
    juiciness: Juiciness,
    youngs_modulus_kpa: f64,
    water_pct: f64,
    juice_pct: f64,
    density_kg_m3: f64,
    shape: Shape,
    size_mm: f64,
    face_rgb: String,
    rim_rgb: String,
}

/// Every food of the catalog, raw ones first, in the file's order.
pub fn foods() -> Vec<Food> {
    catalog().to_vec()
}

/// The catalog, parsed once: every simulated sample looks its food up.
fn catalog() -> &'static [Food] {
    static CATALOG: std::sync::OnceLock<Vec<Food>> = std::sync::OnceLock::new();
    CATALOG.get_or_init(parse_catalog)
}

fn parse_catalog() -> Vec<Food> {
    csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .from_reader(CATALOG_CSV.as_bytes())
        .deserialize::<CatalogRow>()
        .map(|row| {
            let row = row.unwrap_or_else(|e| panic!("the shipped food catalog: {e}"));
            Food {
                name: row.food,
                cooked: row.cooked == "yes",
                hardness: row.hardness,
                juiciness: row.juiciness,
                youngs_modulus_kpa: row.youngs_modulus_kpa,
                water_pct: row.water_pct,
                juice_pct: row.juice_pct,
                density_kg_m3: row.density_kg_m3,
                shape: row.shape,
                size_mm: row.size_mm,
                face_rgb: parse_rgb(&row.face_rgb),
                rim_rgb: parse_rgb(&row.rim_rgb),
            }
        })
        .collect()
}

/// The paper's 21 raw foods.
pub fn raw_foods() -> Vec<Food> {
    foods().into_iter().filter(|f| !f.cooked).collect()
}

/// The 7 boiled variants.
pub fn boiled_foods() -> Vec<Food> {
    foods().into_iter().filter(|f| f.cooked).collect()
}

/// Finds a food by name (`apple`, `bell pepper` or `bell-pepper`), raw or boiled.
pub fn food(name: &str, cooked: bool) -> Option<Food> {
    let wanted = name.replace('-', " ");
    catalog()
        .iter()
        .find(|f| f.name == wanted && f.cooked == cooked)
        .cloned()
}

/// One of the 14 slice types.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceType {
    /// 1–14.
    pub id: u8,
    /// Thickness, mm.
    pub thickness_mm: f64,
    /// Cut angle from vertical, degrees.
    pub angle_deg: f64,
    /// Cut between the tongs rather than on the board.
    pub in_hand: bool,
}

/// The 14 slice types: normal 3–50 mm, angled ±30°, in-hand.
pub const SLICE_TYPES: [SliceType; 14] = {
    const fn s(id: u8, thickness_mm: f64, angle_deg: f64, in_hand: bool) -> SliceType {
        SliceType {
            id,
            thickness_mm,
            angle_deg,
            in_hand,
        }
    }
    [
        s(1, 3.0, 0.0, false),
        s(2, 6.0, 0.0, false),
        s(3, 10.0, 0.0, false),
        s(4, 15.0, 0.0, false),
        s(5, 20.0, 0.0, false),
        s(6, 30.0, 0.0, false),
        s(7, 40.0, 0.0, false),
        s(8, 50.0, 0.0, false),
        s(9, 10.0, 30.0, false),
        s(10, 10.0, -30.0, false),
        s(11, 20.0, 30.0, false),
        s(12, 20.0, -30.0, false),
        s(13, 10.0, 0.0, true),
        s(14, 20.0, 0.0, true),
    ]
};

/// Slices per food in the paper's playing set.
pub const SLICES_PER_FOOD: u8 = 10;

/// The slice type of slice `number` (1-based) of a food: consecutive numbers
/// walk the 14 types from an offset that differs per food, so that the
/// playing set covers every type.
pub fn slice_type_of(food: &Food, number: u8) -> SliceType {
    let offset = food.raw_index() * 3;
    SLICE_TYPES[(offset + usize::from(number.max(1)) - 1) % SLICE_TYPES.len()]
}

/// The trial record (with labels) for one food, slice number and trial.
pub fn trial(food: &Food, slice_number: u8, trial: u32) -> Trial {
    let slice = slice_type_of(food, slice_number);
    Trial {
        id: format!("{}/s{slice_number:02}/t{trial}", food.slug()),
        kind: TrialKind::Play,
        cut_trial: None,
        food: food.name.clone(),
        cooked: food.cooked,
        slice_type: slice.id,
        trial,
        hardness: food.hardness,
        juiciness: food.juiciness,
        thickness_mm: slice.thickness_mm,
        angle_deg: slice.angle_deg,
        in_hand: slice.in_hand,
    }
}

/// The cutting trial that makes slice `slice_number` of a food: the same
/// labels as the slice's playing trials, which name it in their `cut_trial`.
pub fn cut_trial(food: &Food, slice_number: u8) -> Trial {
    Trial {
        id: format!("{}/s{slice_number:02}/cut", food.slug()),
        kind: TrialKind::Cut,
        ..trial(food, slice_number, 0)
    }
}

/// Why the world cannot simulate `trial`, if it cannot: a food the catalog
/// does not hold, or a slice that is none of the 14 slice types. Trials
/// come from the network (a conductor's skill, a tick's scene), so every
/// simulated agent checks them with this before the world sees them: the
/// world's functions take a checked trial for granted.
pub fn check_simulable(trial: &Trial) -> Result<(), String> {
    if food(&trial.food, trial.cooked).is_none() {
        let state = if trial.cooked { "boiled" } else { "raw" };
        return Err(format!(
            "trial {:?}: the catalog has no {state} food {:?}",
            trial.id, trial.food
        ));
    }
    let slice = SLICE_TYPES
        .iter()
        .find(|s| s.id == trial.slice_type)
        .ok_or_else(|| {
            format!(
                "trial {:?}: slice type {} is not one of 1-14",
                trial.id, trial.slice_type
            )
        })?;
    let matches = slice.thickness_mm == trial.thickness_mm
        && slice.angle_deg == trial.angle_deg
        && slice.in_hand == trial.in_hand;
    if !matches {
        return Err(format!(
            "trial {:?}: {} mm at {}° (in hand: {}) is not slice type {}",
            trial.id, trial.thickness_mm, trial.angle_deg, trial.in_hand, trial.slice_type
        ));
    }
    Ok(())
}

/// The food a trial record refers to; the trial must have passed
/// [`check_simulable`].
pub fn food_of(trial: &Trial) -> Food {
    food(&trial.food, trial.cooked).unwrap_or_else(|| panic!("unknown food {:?}", trial.food))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_catalog_foods_and_slice_types_are_simulable() {
        let apple = food("apple", false).unwrap();
        let good = trial(&apple, 3, 0);
        assert_eq!(check_simulable(&good), Ok(()));
        let banana = Trial {
            food: "banana split".into(),
            ..good.clone()
        };
        assert!(check_simulable(&banana)
            .unwrap_err()
            .contains("no raw food"));
        let thick = Trial {
            thickness_mm: 1e300,
            ..good.clone()
        };
        assert!(check_simulable(&thick).is_err());
        let nan = Trial {
            angle_deg: f64::NAN,
            ..good.clone()
        };
        assert!(check_simulable(&nan).is_err());
        let slice_99 = Trial {
            slice_type: 99,
            ..good
        };
        assert!(check_simulable(&slice_99).is_err());
    }

    #[test]
    fn catalog_has_the_papers_21_foods_and_7_boiled_variants() {
        assert_eq!(raw_foods().len(), 21);
        let boiled: Vec<String> = boiled_foods().into_iter().map(|f| f.name).collect();
        assert_eq!(
            boiled,
            [
                "apple",
                "bell pepper",
                "carrot",
                "celery",
                "jalapeno",
                "pear",
                "potato"
            ]
        );
        assert_eq!(food("bell-pepper", true).unwrap().hardness, Hardness::Soft);
    }

    #[test]
    fn slice_types_span_3_to_50_mm_and_30_degrees() {
        let thick: Vec<f64> = SLICE_TYPES.iter().map(|s| s.thickness_mm).collect();
        assert_eq!(thick.iter().cloned().fold(f64::MAX, f64::min), 3.0);
        assert_eq!(thick.iter().cloned().fold(0.0, f64::max), 50.0);
        assert!(SLICE_TYPES.iter().any(|s| s.angle_deg == 30.0));
        assert!(SLICE_TYPES.iter().any(|s| s.angle_deg == -30.0));
        assert!(SLICE_TYPES.iter().any(|s| s.in_hand));
    }

    #[test]
    fn the_playing_set_covers_every_slice_type() {
        let mut seen = [false; 14];
        for food in raw_foods() {
            for number in 1..=SLICES_PER_FOOD {
                seen[usize::from(slice_type_of(&food, number).id) - 1] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
}
