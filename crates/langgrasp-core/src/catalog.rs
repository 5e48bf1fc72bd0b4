//! The object catalogue of `spec/objects.md`: the 22 canonical objects,
//! their categories and parts, typical sizes, and the places a `place` step
//! may name.

use serde::{Deserialize, Serialize};

/// An object category of the catalogue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Category {
    /// Hand tools.
    Tool,
    /// Office items.
    Office,
    /// Food.
    Food,
    /// Containers.
    Container,
    /// Cleaning items.
    Cleaning,
}

impl Category {
    /// The lower-case name used in `objects.md`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Category::Tool => "tool",
            Category::Office => "office",
            Category::Food => "food",
            Category::Container => "container",
            Category::Cleaning => "cleaning",
        }
    }
}

/// One catalogue entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectInfo {
    /// Canonical name (lower case, singular).
    pub name: &'static str,
    /// Category.
    pub category: Category,
    /// Part names.
    pub parts: &'static [&'static str],
    /// Typical size, metres: length × width × height.
    pub size_m: [f32; 3],
    /// What it is for (from `objects.md`).
    pub notes: &'static str,
    /// Whether a `place` step may name it as a destination.
    pub accepts_items: bool,
}

impl ObjectInfo {
    /// Whether `part` is one of this object's parts.
    pub fn has_part(&self, part: &str) -> bool {
        self.parts.contains(&part)
    }
}

macro_rules! obj {
    ($name:literal, $cat:ident, [$($p:literal),*], [$l:expr, $w:expr, $h:expr], $accepts:expr, $notes:literal) => {
        ObjectInfo {
            name: $name,
            category: Category::$cat,
            parts: &[$($p),*],
            size_m: [$l, $w, $h],
            notes: $notes,
            accepts_items: $accepts,
        }
    };
}

/// The catalogue, in the order of `objects.md`.
pub const OBJECTS: [ObjectInfo; 22] = [
    obj!(
        "hammer",
        Tool,
        ["handle", "head"],
        [0.30, 0.10, 0.03],
        false,
        "striking nails; head is metal and heavy"
    ),
    obj!(
        "screwdriver",
        Tool,
        ["handle", "shaft"],
        [0.20, 0.03, 0.03],
        false,
        "turning screws; shaft ends in the tip"
    ),
    obj!(
        "spoon",
        Tool,
        ["handle", "bowl"],
        [0.17, 0.04, 0.02],
        false,
        "eating, stirring, scooping"
    ),
    obj!(
        "fruit knife",
        Tool,
        ["handle", "blade"],
        [0.22, 0.025, 0.015],
        false,
        "cutting fruit, opening packages; blade is sharp"
    ),
    obj!(
        "scissors",
        Office,
        ["handle", "blade"],
        [0.18, 0.08, 0.01],
        false,
        "cutting paper, tape, opening packages; blade is sharp"
    ),
    obj!(
        "pen",
        Office,
        ["body", "cap"],
        [0.14, 0.012, 0.012],
        false,
        "writing"
    ),
    obj!(
        "marker",
        Office,
        ["body", "cap"],
        [0.13, 0.02, 0.02],
        false,
        "writing on a whiteboard, labelling"
    ),
    obj!(
        "mouse",
        Office,
        ["body"],
        [0.11, 0.06, 0.04],
        false,
        "computer mouse"
    ),
    obj!(
        "tape",
        Office,
        ["body"],
        [0.10, 0.10, 0.05],
        false,
        "roll of adhesive tape; sealing boxes"
    ),
    obj!(
        "cell phone",
        Office,
        ["body"],
        [0.15, 0.07, 0.008],
        false,
        "calling, messaging"
    ),
    obj!(
        "banana",
        Food,
        ["body"],
        [0.19, 0.04, 0.04],
        false,
        "fruit, about 89 kcal per 100 g"
    ),
    obj!(
        "apple",
        Food,
        ["body"],
        [0.08, 0.08, 0.08],
        false,
        "fruit, about 52 kcal per 100 g"
    ),
    obj!(
        "orange",
        Food,
        ["body"],
        [0.08, 0.08, 0.08],
        false,
        "fruit, about 47 kcal per 100 g; rich in vitamin C"
    ),
    obj!(
        "carrot",
        Food,
        ["body"],
        [0.18, 0.03, 0.03],
        false,
        "vegetable, about 41 kcal per 100 g"
    ),
    obj!(
        "mug",
        Container,
        ["handle", "body"],
        [0.12, 0.08, 0.10],
        true,
        "drinking hot drinks; may hold water"
    ),
    obj!(
        "cup",
        Container,
        ["body"],
        [0.08, 0.08, 0.10],
        true,
        "drinking water; no handle"
    ),
    obj!(
        "water bottle",
        Container,
        ["cap", "body"],
        [0.07, 0.07, 0.22],
        false,
        "holds drinking water"
    ),
    obj!(
        "bowl",
        Container,
        ["rim", "body"],
        [0.15, 0.15, 0.06],
        true,
        "holds food"
    ),
    obj!(
        "plate",
        Container,
        ["rim"],
        [0.22, 0.22, 0.02],
        true,
        "holds food; flat, grasp by the rim"
    ),
    obj!(
        "basket",
        Container,
        ["handle", "body"],
        [0.30, 0.20, 0.15],
        true,
        "holds and carries items; things are placed into it"
    ),
    obj!(
        "vase",
        Container,
        ["neck", "body"],
        [0.10, 0.10, 0.25],
        false,
        "holds flowers; fragile"
    ),
    obj!(
        "sponge",
        Cleaning,
        ["body"],
        [0.10, 0.07, 0.03],
        false,
        "wiping and cleaning surfaces"
    ),
];

/// Looks an object up by its canonical name.
pub fn object(name: &str) -> Option<&'static ObjectInfo> {
    OBJECTS.iter().find(|o| o.name == name)
}

/// Every canonical object name.
pub fn object_names() -> impl Iterator<Item = &'static str> {
    OBJECTS.iter().map(|o| o.name)
}

/// A named place a `place` (or `handover`) step may go to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Place {
    /// The table top.
    Table,
    /// A shelf of the cabinet scene.
    Cabinet,
    /// The user's hand (only for `handover`).
    User,
}

impl Place {
    /// The lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Place::Table => "table",
            Place::Cabinet => "cabinet",
            Place::User => "user",
        }
    }
}

/// The two scene platforms of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    /// A desktop scene: items lying on a table top.
    Table,
    /// An open-front cabinet with shelves and side walls.
    Cabinet,
}

impl SceneKind {
    /// The lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            SceneKind::Table => "table",
            SceneKind::Cabinet => "cabinet",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_matches_the_spec() {
        assert_eq!(OBJECTS.len(), 22);
        let mut names: Vec<_> = object_names().collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), 22, "names are unique");
        assert_eq!(object("hammer").unwrap().parts, &["handle", "head"]);
        assert!(object("mug").unwrap().has_part("handle"));
        assert!(!object("mug").unwrap().has_part("blade"));
        assert_eq!(object("plate").unwrap().parts, &["rim"]);
        let containers: Vec<_> = OBJECTS
            .iter()
            .filter(|o| o.accepts_items)
            .map(|o| o.name)
            .collect();
        assert_eq!(containers, ["mug", "cup", "bowl", "plate", "basket"]);
        assert!(object("wrench").is_none());
    }
}
