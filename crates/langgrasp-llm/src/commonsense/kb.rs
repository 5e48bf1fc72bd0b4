//! The knowledge base of the commonsense parser, over the 22 catalogue
//! objects of `spec/objects.md`: names and synonyms, categories, the needs
//! each object serves (with an affinity score), attributes (colour, shape,
//! calories, size) and the part conventions of `spec/intent-benchmark.md`.

use langgrasp_core::catalog::{self, Category, ObjectInfo};

/// Why the robot grasps an object, which decides the part it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Purpose {
    /// The robot moves or uses the object itself: it holds the handle
    /// (tools), the handle (mug, basket), the rim (plate), the neck (vase).
    Use,
    /// The robot hands the object to a person: it holds the working end of
    /// a tool (hammer head, blade, screwdriver shaft) so the person gets the
    /// handle; containers as for [`Purpose::Use`].
    HandOver,
}

/// The part the robot holds, following the conventions of
/// `spec/intent-benchmark.md` ("Part conventions").
///
/// | object | use / move | hand over |
/// |---|---|---|
/// | hammer | handle | head |
/// | screwdriver | handle | shaft |
/// | fruit knife, scissors | handle | blade |
/// | spoon | handle | bowl (either end is acceptable) |
/// | mug, basket | handle | handle |
/// | plate | rim | rim |
/// | vase | neck | neck |
/// | bowl | rim | rim (any part is acceptable) |
/// | pen, marker | none: either part | none |
/// | everything else | body | body (any part is acceptable) |
///
/// A pen or a marker is held wherever it is best seen: its body is often
/// half hidden and its cap small, and neither end matters to the person who
/// takes it or to the container it goes into.
pub(crate) fn grasp_part(object: &str, purpose: Purpose) -> Option<&'static str> {
    let part = match (object, purpose) {
        ("pen" | "marker", _) => return None,
        ("hammer", Purpose::HandOver) => "head",
        ("screwdriver", Purpose::HandOver) => "shaft",
        ("fruit knife" | "scissors", Purpose::HandOver) => "blade",
        ("spoon", Purpose::HandOver) => "bowl",
        ("hammer" | "screwdriver" | "fruit knife" | "scissors" | "spoon", Purpose::Use) => "handle",
        ("mug" | "basket", _) => "handle",
        ("plate" | "bowl", _) => "rim",
        ("vase", _) => "neck",
        _ => "body",
    };
    let info = catalog::object(object)?;
    info.has_part(part).then_some(part)
}

/// Every need the parser recognises: what the user wants to do or has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum Need {
    /// Thirst: something with water in it, else something to drink from.
    Thirst,
    /// A drink of unspecified kind: any drinking vessel.
    Drink,
    /// A hot drink (coffee, tea).
    HotDrink,
    /// Hunger: food.
    Hunger,
    /// Soup, cereal and other spoon food.
    SpoonFood,
    /// Vitamin C.
    VitaminC,
    /// Writing in general.
    Write,
    /// Writing on a whiteboard or labelling (needs [`Need::Write`]).
    WriteBoard,
    /// Writing on paper, signing (needs [`Need::Write`]).
    WritePaper,
    /// Cutting in general.
    Cut,
    /// Cutting food (needs [`Need::Cut`]).
    CutFood,
    /// Cutting paper, string, tape (needs [`Need::Cut`]).
    CutPaper,
    /// Opening packages.
    OpenPackage,
    /// Sealing boxes, sticking things.
    Seal,
    /// Turning screws.
    Screw,
    /// Repairing something in general.
    Fix,
    /// Driving nails, hanging pictures.
    Nail,
    /// Calling, messaging.
    Call,
    /// Cleaning spills, wiping.
    Clean,
    /// Flowers.
    Flowers,
    /// Working at a computer (pointing, clicking).
    Computer,
    /// Carrying things around.
    Carry,
}

impl Need {
    /// A short phrase for the plan's task sentence.
    pub(crate) fn describe(self) -> &'static str {
        match self {
            Need::Thirst => "is thirsty",
            Need::Drink => "wants a drink",
            Need::HotDrink => "wants a hot drink",
            Need::Hunger => "is hungry",
            Need::SpoonFood => "wants to eat soup or other spoon food",
            Need::VitaminC => "wants vitamin C",
            Need::Write | Need::WriteBoard | Need::WritePaper => "wants to write",
            Need::Cut | Need::CutFood | Need::CutPaper => "wants to cut something",
            Need::OpenPackage => "wants to open a package",
            Need::Seal => "wants to seal a box",
            Need::Screw => "wants to turn a screw",
            Need::Fix => "wants to repair something",
            Need::Nail => "wants to drive a nail",
            Need::Call => "wants to make a call",
            Need::Clean => "wants to clean up",
            Need::Flowers => "wants to put flowers in water",
            Need::Computer => "needs to point and click at a computer",
            Need::Carry => "wants to carry things",
        }
    }

    /// A refining need only counts when its parent need is present.
    pub(crate) fn parent(self) -> Option<Need> {
        match self {
            Need::WriteBoard | Need::WritePaper => Some(Need::Write),
            Need::CutFood | Need::CutPaper => Some(Need::Cut),
            _ => None,
        }
    }

    /// How well `object` serves this need (0 = not at all). Equal scores
    /// mean equally good candidates: the parser asks which one.
    pub(crate) fn affinity(self, object: &str) -> f32 {
        let table: &[(&str, f32)] = match self {
            Need::Thirst => &[("water bottle", 3.0), ("cup", 2.0), ("mug", 1.5)],
            Need::Drink => &[("mug", 2.0), ("cup", 2.0), ("water bottle", 2.0)],
            Need::HotDrink => &[("mug", 3.0), ("cup", 1.0)],
            Need::Hunger => &[
                ("banana", 2.0),
                ("apple", 2.0),
                ("orange", 2.0),
                ("carrot", 1.5),
            ],
            Need::SpoonFood => &[("spoon", 3.0), ("bowl", 1.0)],
            Need::VitaminC => &[("orange", 3.0), ("apple", 1.0)],
            Need::Write => &[("pen", 2.0), ("marker", 2.0)],
            Need::WriteBoard => &[("marker", 2.0)],
            Need::WritePaper => &[("pen", 1.0)],
            Need::Cut => &[("fruit knife", 2.0), ("scissors", 2.0)],
            Need::CutFood => &[("fruit knife", 2.0)],
            Need::CutPaper => &[("scissors", 2.0)],
            Need::OpenPackage => &[("scissors", 3.0), ("fruit knife", 2.0)],
            Need::Seal => &[("tape", 3.0)],
            Need::Screw => &[("screwdriver", 3.0)],
            Need::Fix => &[("screwdriver", 1.5), ("hammer", 1.0), ("tape", 1.0)],
            Need::Nail => &[("hammer", 3.0)],
            Need::Call => &[("cell phone", 3.0)],
            Need::Clean => &[("sponge", 3.0)],
            Need::Flowers => &[("vase", 3.0)],
            Need::Computer => &[("mouse", 3.0)],
            Need::Carry => &[("basket", 3.0)],
        };
        table
            .iter()
            .find(|(o, _)| *o == object)
            .map_or(0.0, |(_, s)| *s)
    }
}

/// A named group of objects ("food", "tools", "electronics").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Group {
    /// A catalogue category.
    Category(Category),
    /// Fruit: banana, apple, orange.
    Fruit,
    /// Vegetables: carrot.
    Vegetable,
    /// Electronics: cell phone, mouse.
    Electronics,
    /// Stationery: pen, marker, tape, scissors.
    Stationery,
    /// Dishes: bowl, plate, cup, mug.
    Dishes,
    /// Cutlery: spoon, fruit knife.
    Cutlery,
    /// Anything one drinks from: mug, cup, water bottle.
    Drinkware,
    /// Sharp things: fruit knife, scissors.
    Sharp,
    /// Everything in the scene.
    Everything,
}

impl Group {
    /// Whether `info` belongs to the group.
    pub(crate) fn contains(self, info: &ObjectInfo) -> bool {
        let n = info.name;
        match self {
            Group::Category(c) => info.category == c,
            Group::Fruit => matches!(n, "banana" | "apple" | "orange"),
            Group::Vegetable => n == "carrot",
            Group::Electronics => matches!(n, "cell phone" | "mouse"),
            Group::Stationery => matches!(n, "pen" | "marker" | "tape" | "scissors"),
            Group::Dishes => matches!(n, "bowl" | "plate" | "cup" | "mug"),
            Group::Cutlery => matches!(n, "spoon" | "fruit knife"),
            Group::Drinkware => matches!(n, "mug" | "cup" | "water bottle"),
            Group::Sharp => is_sharp(n),
            Group::Everything => true,
        }
    }

    /// The word used in questions and messages.
    pub(crate) fn noun(self) -> &'static str {
        match self {
            Group::Category(Category::Tool) => "tool",
            Group::Category(Category::Office) => "office item",
            Group::Category(Category::Food) => "food",
            Group::Category(Category::Container) => "container",
            Group::Category(Category::Cleaning) => "cleaning item",
            Group::Fruit => "fruit",
            Group::Vegetable => "vegetable",
            Group::Electronics => "electronic device",
            Group::Stationery => "stationery item",
            Group::Dishes => "dish",
            Group::Cutlery => "piece of cutlery",
            Group::Drinkware => "thing to drink from",
            Group::Sharp => "sharp item",
            Group::Everything => "item",
        }
    }
}

/// Whether the object has a sharp blade (`objects.md`: "blade is sharp").
pub(crate) fn is_sharp(object: &str) -> bool {
    catalog::object(object).is_some_and(|o| o.notes.contains("sharp"))
}

/// Energy density in kcal per 100 g, read from the catalogue notes
/// ("about 89 kcal per 100 g"); `None` for non-food.
pub(crate) fn kcal_per_100g(object: &str) -> Option<f32> {
    let notes = catalog::object(object)?.notes;
    let end = notes.find(" kcal")?;
    let start = notes[..end].rfind(' ').map_or(0, |i| i + 1);
    notes[start..end].parse().ok()
}

/// Typical colours (only where the object's colour is known in general:
/// food).
pub(crate) fn colours(object: &str) -> &'static [&'static str] {
    match object {
        "banana" => &["yellow"],
        "apple" => &["red", "green"],
        "orange" => &["orange"],
        "carrot" => &["orange"],
        _ => &[],
    }
}

/// Shape and material words that tell objects apart.
pub(crate) fn has_trait(object: &str, word: &str) -> bool {
    match word {
        "round" => matches!(object, "apple" | "orange" | "bowl" | "plate" | "tape"),
        "long" => matches!(
            object,
            "banana" | "carrot" | "pen" | "marker" | "screwdriver" | "fruit knife" | "spoon"
        ),
        "sharp" => is_sharp(object),
        "heavy" => object == "hammer",
        "fragile" => matches!(object, "vase" | "mug" | "cup" | "plate" | "bowl"),
        "tall" => matches!(object, "vase" | "water bottle"),
        "flat" => matches!(object, "plate" | "cell phone"),
        "metal" => matches!(object, "hammer" | "fruit knife" | "spoon" | "scissors"),
        _ => colours(object).contains(&word),
    }
}

/// Volume of the catalogue's typical bounding box, m³.
pub(crate) fn volume_m3(object: &str) -> f32 {
    catalog::object(object).map_or(0.0, |o| o.size_m.iter().product())
}

/// Names and synonyms of the objects (multi-word phrases allowed, lower
/// case, singular; plurals are derived). The canonical name comes first.
pub(crate) const OBJECT_WORDS: &[(&str, &[&str])] = &[
    ("hammer", &["hammer", "mallet", "claw hammer"]),
    (
        "screwdriver",
        &["screwdriver", "screw driver", "phillips", "flathead"],
    ),
    (
        "spoon",
        &["spoon", "teaspoon", "tablespoon", "soup spoon", "soupspoon"],
    ),
    (
        "fruit knife",
        &[
            "fruit knife",
            "knife",
            "paring knife",
            "kitchen knife",
            "small knife",
        ],
    ),
    (
        "scissors",
        &["scissors", "scissor", "pair of scissors", "shears"],
    ),
    (
        "pen",
        &[
            "pen",
            "ballpoint",
            "ballpoint pen",
            "ball pen",
            "biro",
            "ink pen",
        ],
    ),
    (
        "marker",
        &[
            "marker",
            "marker pen",
            "felt tip",
            "felt pen",
            "sharpie",
            "highlighter",
            "whiteboard marker",
            "board marker",
        ],
    ),
    ("mouse", &["mouse", "computer mouse", "wireless mouse"]),
    (
        "tape",
        &[
            "tape",
            "roll of tape",
            "tape roll",
            "sticky tape",
            "adhesive tape",
            "scotch tape",
            "duct tape",
            "masking tape",
            "packing tape",
        ],
    ),
    (
        "cell phone",
        &[
            "cell phone",
            "cellphone",
            "phone",
            "mobile",
            "mobile phone",
            "smartphone",
            "smart phone",
            "telephone",
            "iphone",
            "handy",
        ],
    ),
    ("banana", &["banana"]),
    ("apple", &["apple"]),
    ("orange", &["orange", "tangerine", "mandarin", "clementine"]),
    ("carrot", &["carrot"]),
    ("mug", &["mug", "coffee mug", "tea mug"]),
    (
        "cup",
        &["cup", "glass", "tumbler", "drinking glass", "paper cup"],
    ),
    (
        "water bottle",
        &[
            "water bottle",
            "bottle",
            "bottle of water",
            "drinking bottle",
            "flask",
        ],
    ),
    ("bowl", &["bowl", "soup bowl", "cereal bowl"]),
    ("plate", &["plate", "dish", "platter", "dinner plate"]),
    ("basket", &["basket", "picnic basket", "shopping basket"]),
    ("vase", &["vase", "flower vase"]),
    ("sponge", &["sponge", "scrubber", "scouring pad"]),
];

/// Group words. `true` marks a mass noun ("the food" means all of it).
pub(crate) const GROUP_WORDS: &[(&str, Group, bool)] = &[
    ("tool", Group::Category(Category::Tool), false),
    ("food", Group::Category(Category::Food), true),
    ("snack", Group::Category(Category::Food), false),
    ("groceries", Group::Category(Category::Food), true),
    ("produce", Group::Category(Category::Food), true),
    ("fruit", Group::Fruit, true),
    ("vegetable", Group::Vegetable, false),
    ("veggie", Group::Vegetable, false),
    ("veggies", Group::Vegetable, true),
    ("veg", Group::Vegetable, true),
    ("electronics", Group::Electronics, true),
    ("electronic device", Group::Electronics, false),
    ("electronic", Group::Electronics, false),
    ("gadget", Group::Electronics, false),
    ("device", Group::Electronics, false),
    ("stationery", Group::Stationery, true),
    ("office supplies", Group::Category(Category::Office), true),
    ("office supply", Group::Category(Category::Office), false),
    ("office thing", Group::Category(Category::Office), false),
    ("office item", Group::Category(Category::Office), false),
    ("office stuff", Group::Category(Category::Office), true),
    ("office", Group::Category(Category::Office), false),
    ("container", Group::Category(Category::Container), false),
    ("vessel", Group::Category(Category::Container), false),
    (
        "cleaning supplies",
        Group::Category(Category::Cleaning),
        true,
    ),
    ("cleaning", Group::Category(Category::Cleaning), false),
    ("dishes", Group::Dishes, true),
    ("tableware", Group::Dishes, true),
    ("crockery", Group::Dishes, true),
    ("dishware", Group::Dishes, true),
    ("cutlery", Group::Cutlery, true),
    ("silverware", Group::Cutlery, true),
    ("utensil", Group::Cutlery, false),
    ("drinkware", Group::Drinkware, true),
    ("sharp", Group::Sharp, false),
];

/// Need cues: phrase, need, strong. A strong cue can start a request of
/// its own ("I am thirsty"); a weak cue only adds evidence.
pub(crate) const NEED_WORDS: &[(&str, Need, bool)] = &[
    ("thirsty", Need::Thirst, true),
    ("thirst", Need::Thirst, true),
    ("parched", Need::Thirst, true),
    ("dehydrated", Need::Thirst, true),
    ("water", Need::Thirst, true),
    ("hydrate", Need::Thirst, true),
    ("drink", Need::Drink, true),
    ("beverage", Need::Drink, true),
    ("sip", Need::Drink, true),
    ("juice", Need::Drink, false),
    ("milk", Need::Drink, false),
    ("coffee", Need::HotDrink, true),
    ("tea", Need::HotDrink, true),
    ("cocoa", Need::HotDrink, true),
    ("hot chocolate", Need::HotDrink, true),
    ("espresso", Need::HotDrink, true),
    ("latte", Need::HotDrink, true),
    ("cappuccino", Need::HotDrink, true),
    ("hot drink", Need::HotDrink, true),
    ("hungry", Need::Hunger, true),
    ("hunger", Need::Hunger, true),
    ("starving", Need::Hunger, true),
    ("starved", Need::Hunger, true),
    ("famished", Need::Hunger, true),
    ("peckish", Need::Hunger, true),
    ("eat", Need::Hunger, false),
    ("bite", Need::Hunger, false),
    ("soup", Need::SpoonFood, true),
    ("cereal", Need::SpoonFood, true),
    ("yogurt", Need::SpoonFood, true),
    ("yoghurt", Need::SpoonFood, true),
    ("porridge", Need::SpoonFood, true),
    ("oatmeal", Need::SpoonFood, true),
    ("stew", Need::SpoonFood, true),
    ("broth", Need::SpoonFood, true),
    ("pudding", Need::SpoonFood, true),
    ("ice cream", Need::SpoonFood, true),
    ("stir", Need::SpoonFood, true),
    ("scoop", Need::SpoonFood, true),
    ("vitamin c", Need::VitaminC, true),
    ("vitamin", Need::VitaminC, true),
    ("vitamins", Need::VitaminC, true),
    ("citrus", Need::VitaminC, true),
    ("write", Need::Write, true),
    ("writing", Need::Write, true),
    ("note", Need::Write, true),
    ("jot", Need::Write, true),
    ("scribble", Need::Write, true),
    ("draw", Need::Write, true),
    ("sketch", Need::Write, true),
    ("sign", Need::Write, true),
    ("signature", Need::Write, true),
    ("autograph", Need::Write, true),
    ("label", Need::Write, true),
    ("whiteboard", Need::WriteBoard, false),
    ("white board", Need::WriteBoard, false),
    ("board", Need::WriteBoard, false),
    ("label", Need::WriteBoard, false),
    ("poster", Need::WriteBoard, false),
    ("highlight", Need::WriteBoard, false),
    ("sign", Need::WritePaper, false),
    ("signature", Need::WritePaper, false),
    ("form", Need::WritePaper, false),
    ("paper", Need::WritePaper, false),
    ("letter", Need::WritePaper, false),
    ("document", Need::WritePaper, false),
    ("notebook", Need::WritePaper, false),
    ("cheque", Need::WritePaper, false),
    ("cut", Need::Cut, true),
    ("slice", Need::Cut, true),
    ("sliced", Need::Cut, true),
    ("chop", Need::Cut, true),
    ("dice", Need::Cut, true),
    ("carve", Need::Cut, true),
    ("trim", Need::Cut, true),
    ("peel", Need::Cut, true),
    ("peel", Need::CutFood, false),
    ("cutting", Need::Cut, true),
    ("slicing", Need::Cut, true),
    ("chopping", Need::Cut, true),
    ("peeling", Need::Cut, true),
    ("peeling", Need::CutFood, false),
    ("opening", Need::OpenPackage, true),
    ("sealing", Need::Seal, true),
    ("hammering", Need::Nail, true),
    ("nailing", Need::Nail, true),
    ("calling", Need::Call, true),
    ("cleaning", Need::Clean, true),
    ("wiping", Need::Clean, true),
    ("drinking", Need::Drink, true),
    ("eating", Need::Hunger, false),
    ("stirring", Need::SpoonFood, true),
    ("signing", Need::Write, true),
    ("screwing", Need::Screw, true),
    ("tightening", Need::Screw, true),
    ("fixing", Need::Fix, false),
    ("clicking", Need::Computer, true),
    ("paper", Need::CutPaper, false),
    ("ribbon", Need::CutPaper, false),
    ("string", Need::CutPaper, false),
    ("thread", Need::CutPaper, false),
    ("fabric", Need::CutPaper, false),
    ("cloth", Need::CutPaper, false),
    ("coupon", Need::CutPaper, false),
    ("hair", Need::CutPaper, false),
    ("open", Need::OpenPackage, true),
    ("unbox", Need::OpenPackage, true),
    ("unwrap", Need::OpenPackage, true),
    ("package", Need::OpenPackage, false),
    ("parcel", Need::OpenPackage, false),
    ("envelope", Need::OpenPackage, false),
    ("delivery", Need::OpenPackage, false),
    ("seal", Need::Seal, true),
    ("stick", Need::Seal, true),
    ("wrap", Need::Seal, true),
    ("glue", Need::Seal, true),
    ("fasten", Need::Seal, true),
    ("tape up", Need::Seal, true),
    ("cardboard", Need::Seal, false),
    ("screw", Need::Screw, true),
    ("unscrew", Need::Screw, true),
    ("tighten", Need::Screw, true),
    ("loosen", Need::Screw, true),
    ("bolt", Need::Screw, false),
    ("loose", Need::Screw, false),
    ("fix", Need::Fix, false),
    ("repair", Need::Fix, false),
    ("assemble", Need::Fix, false),
    ("mend", Need::Fix, false),
    ("nail", Need::Nail, true),
    ("hang", Need::Nail, true),
    ("hanging", Need::Nail, true),
    ("picture", Need::Nail, false),
    ("frame", Need::Nail, false),
    ("painting", Need::Nail, false),
    ("pound", Need::Nail, true),
    ("hammer in", Need::Nail, true),
    ("drive", Need::Nail, false),
    ("peg", Need::Nail, false),
    ("tack", Need::Nail, false),
    ("call", Need::Call, true),
    ("ring", Need::Call, true),
    ("dial", Need::Call, true),
    ("text", Need::Call, true),
    ("message", Need::Call, true),
    ("phone call", Need::Call, true),
    ("talk to", Need::Call, false),
    ("mother", Need::Call, false),
    ("mom", Need::Call, false),
    ("mum", Need::Call, false),
    ("dad", Need::Call, false),
    ("email", Need::Call, false),
    ("spill", Need::Clean, true),
    ("spilled", Need::Clean, true),
    ("spilt", Need::Clean, true),
    ("mess", Need::Clean, true),
    ("messy", Need::Clean, true),
    ("wipe", Need::Clean, true),
    ("clean", Need::Clean, true),
    ("dirty", Need::Clean, true),
    ("stain", Need::Clean, true),
    ("scrub", Need::Clean, true),
    ("clean up", Need::Clean, true),
    ("wash", Need::Clean, true),
    ("crumbs", Need::Clean, true),
    ("sticky", Need::Clean, false),
    ("leak", Need::Clean, false),
    ("flower", Need::Flowers, true),
    ("bouquet", Need::Flowers, true),
    ("rose", Need::Flowers, true),
    ("tulip", Need::Flowers, true),
    ("daisy", Need::Flowers, true),
    ("lily", Need::Flowers, true),
    ("blossom", Need::Flowers, true),
    ("click", Need::Computer, true),
    ("cursor", Need::Computer, true),
    ("scroll", Need::Computer, true),
    ("laptop", Need::Computer, true),
    ("computer", Need::Computer, true),
    ("pc", Need::Computer, true),
    ("point", Need::Computer, false),
    ("browse", Need::Computer, false),
    ("carry", Need::Carry, true),
    ("shopping", Need::Carry, false),
    ("picnic", Need::Carry, false),
];
