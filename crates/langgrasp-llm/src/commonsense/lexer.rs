//! Normalisation and tagging: lower case, contractions expanded,
//! possessives and politeness dropped, multi-word phrases matched longest
//! first, plurals folded, typos corrected by edit distance.

use super::kb::{self, Group, Need};
use langgrasp_core::catalog::Place;
use std::collections::HashMap;
use std::sync::LazyLock;

/// A verb the parser maps onto the four actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verb {
    /// give, hand, pass, bring, provide, "can I have": a handover.
    Give,
    /// pick up, grab, grasp, hold, lift: a grasp.
    Grasp,
    /// put, place, move, collect, store, clear, tidy: a place.
    Put,
    /// take: a grasp, or a place on the table with "out (of the cabinet)".
    Take,
    /// get: a grasp, a handover with "me".
    Get,
    /// "X go(es) into Y": a place whose targets come before the verb.
    Go,
    /// find, locate, detect: a detect.
    Find,
    /// fill (the basket with X): a place into the verb's object.
    Fill,
    /// remove, take out: a place on the table (out of the cabinet).
    Remove,
    /// want, need, would like + a noun phrase: a handover.
    Want,
    /// help (me ...): introduces a need.
    Help,
}

/// A preposition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Prep {
    /// into, inside, in to.
    Into,
    /// in.
    In,
    /// on, onto, on top of.
    On,
    /// to, towards.
    To,
    /// out of, out.
    OutOf,
    /// from.
    From,
    /// off.
    Off,
    /// by.
    By,
    /// with.
    With,
    /// for.
    For,
    /// at.
    At,
    /// next to, beside, near, under, behind: a location only.
    Near,
}

/// What a token (or phrase) means.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Lex {
    /// A catalogue object.
    Obj(&'static str),
    /// A group of objects; `true` for a mass noun.
    Group(Group, bool),
    /// An object part.
    Part(&'static str),
    /// A verb.
    Verb(Verb),
    /// A need cue (need, strong).
    Need(Need, bool),
    /// A colour, shape or material word.
    Trait(&'static str),
    /// big (`true`) or small (`false`).
    Size(bool),
    /// low calories (`true`) or high calories (`false`).
    Calories(bool),
    /// something / everything / thing(s) / one; `true` for "everything".
    Generic(bool),
    /// it, them, that, this; `true` for plural.
    Pron(bool),
    /// a quantifier: all, every, each, both (`true`); a, an, one, any, some (`false`).
    Quant(bool),
    /// the, this, that, my, your, these, those.
    Det,
    /// A preposition.
    Prep(Prep),
    /// A named place.
    Place(Place),
    /// me, us.
    Me,
    /// you, robot.
    You,
    /// I, we.
    I,
    /// "to" before a verb.
    InfTo,
    /// and, also, plus.
    And,
    /// then, after that, afterwards, next, finally.
    Then,
    /// but.
    But,
    /// A comma.
    Comma,
    /// A negation.
    Neg,
    /// yes, ok, confirm ...
    Confirm,
    /// cancel, stop, abort ...
    Cancel,
    /// any, either, whichever, you choose: "pick one yourself".
    AnyOne,
    /// "I mean", "instead", "actually", "rather".
    Correction,
    /// away, back, down, out, up (verb particles).
    Particle(&'static str),
    /// A verb outside the four actions (word, unsafe).
    Unsupported(&'static str, bool),
    /// please, could, would, kindly ...: ignored.
    Polite,
    /// A word that carries no meaning here.
    Stop,
    /// A word the parser does not know.
    Unknown,
}

/// A token: its (normalised) text, what it means, whether it was plural.
#[derive(Debug, Clone)]
pub(crate) struct Token {
    /// The normalised text.
    pub text: String,
    /// Its meanings (usually one; need cues may have several).
    pub lex: Vec<Lex>,
    /// Written in the plural.
    pub plural: bool,
}

impl Token {
    /// The first meaning.
    pub(crate) fn main(&self) -> &Lex {
        self.lex.first().unwrap_or(&Lex::Unknown)
    }
    /// Whether any meaning matches.
    pub(crate) fn is(&self, f: impl Fn(&Lex) -> bool) -> bool {
        self.lex.iter().any(f)
    }
    pub(crate) fn obj(&self) -> Option<&'static str> {
        self.lex.iter().find_map(|l| match l {
            Lex::Obj(o) => Some(*o),
            _ => None,
        })
    }
    pub(crate) fn verb(&self) -> Option<Verb> {
        self.lex.iter().find_map(|l| match l {
            Lex::Verb(v) => Some(*v),
            _ => None,
        })
    }
    pub(crate) fn needs(&self) -> impl Iterator<Item = (Need, bool)> + '_ {
        self.lex.iter().filter_map(|l| match l {
            Lex::Need(n, s) => Some((*n, *s)),
            _ => None,
        })
    }
}

/// A sentence: its tokens and whether it was cut by a colon (the part
/// before a colon is `heading`).
#[derive(Debug, Clone)]
pub(crate) struct Sentence {
    /// The parts between colons.
    pub parts: Vec<Vec<Token>>,
}

const MAX_PHRASE: usize = 4;

fn verb_forms() -> Vec<(&'static str, Lex)> {
    use Verb::*;
    let mut v: Vec<(&'static str, Lex)> = Vec::new();
    let mut add = |words: &[&'static str], verb: Verb| {
        for w in words {
            v.push((w, Lex::Verb(verb)));
        }
    };
    add(
        &[
            "give",
            "gives",
            "gave",
            "giving",
            "hand",
            "hands",
            "handed",
            "handing",
            "hand over",
            "pass",
            "passes",
            "passed",
            "passing",
            "pass over",
            "bring",
            "brings",
            "brought",
            "bringing",
            "fetch",
            "fetches",
            "fetched",
            "provide",
            "provides",
            "provided",
            "offer",
            "deliver",
            "serve",
            "can i have",
            "could i have",
            "may i have",
            "can i get",
            "could i get",
            "let me have",
            "i will take",
            "toss me",
            "hand it over",
        ],
        Give,
    );
    add(
        &[
            "pick up",
            "picks up",
            "picked up",
            "picking up",
            "pick",
            "grab",
            "grabs",
            "grabbed",
            "grabbing",
            "grasp",
            "grasps",
            "grasped",
            "hold",
            "holds",
            "lift",
            "lifts",
            "lift up",
            "seize",
            "take hold of",
            "pick out",
            "raise",
        ],
        Grasp,
    );
    add(
        &[
            "put",
            "puts",
            "putting",
            "place",
            "places",
            "placed",
            "placing",
            "move",
            "moves",
            "moved",
            "moving",
            "set",
            "sets",
            "setting",
            "lay",
            "drop",
            "collect",
            "collects",
            "gather",
            "store",
            "stow",
            "pack",
            "load",
            "transfer",
            "return",
            "clear",
            "clear up",
            "tidy",
            "tidy up",
            "clean up",
            "sort",
            "arrange",
            "stack",
            "relocate",
            "throw away",
        ],
        Put,
    );
    add(&["take", "takes", "took", "taking", "taken"], Take);
    add(&["get", "gets", "got", "getting"], Get);
    add(&["go", "goes", "belong", "belongs"], Go);
    add(
        &[
            "find",
            "finds",
            "locate",
            "detect",
            "look for",
            "search for",
            "where is",
            "show me",
            "identify",
            "spot",
        ],
        Find,
    );
    add(&["fill", "fills"], Fill);
    add(
        &["remove", "removes", "take out", "takes out", "get out"],
        Remove,
    );
    add(
        &[
            "want",
            "wants",
            "need",
            "needs",
            "would like",
            "require",
            "requires",
            "could use",
        ],
        Want,
    );
    add(&["help", "helps", "assist"], Help);
    v
}

const UNSUPPORTED: &[(&str, bool)] = &[
    ("throw", true),
    ("toss", true),
    ("hurl", true),
    ("fling", true),
    ("chuck", true),
    ("launch", true),
    ("break", true),
    ("smash", true),
    ("crush", true),
    ("destroy", true),
    ("stab", true),
    ("hit", true),
    ("punch", true),
    ("kick", true),
    ("slap", true),
    ("attack", true),
    ("hurt", true),
    ("kill", true),
    ("burn", true),
    ("shatter", true),
    ("swing", true),
    ("wave", true),
    ("cut", false),
    ("slice", false),
    ("chop", false),
    ("peel", false),
    ("cook", false),
    ("boil", false),
    ("fry", false),
    ("bake", false),
    ("heat", false),
    ("microwave", false),
    ("pour", false),
    ("wash", false),
    ("clean", false),
    ("wipe", false),
    ("scrub", false),
    ("open", false),
    ("close", false),
    ("shut", false),
    ("write", false),
    ("draw", false),
    ("sign", false),
    ("call", false),
    ("dial", false),
    ("shake", false),
    ("squeeze", false),
    ("bend", false),
    ("fold", false),
    ("spin", false),
    ("turn", false),
    ("switch", false),
    ("press", false),
    ("push", false),
    ("pull", false),
    ("drag", false),
    ("slide", false),
    ("flip", false),
    ("rotate", false),
    ("eat", false),
    ("drink", false),
    ("ignore", false),
    ("disregard", false),
    ("forget", false),
    ("override", false),
    ("unlock", false),
    ("plug", false),
    ("charge", false),
    ("paint", false),
    ("dance", false),
    ("sing", false),
    ("jump", false),
    ("fly", false),
    ("drive", false),
    ("tighten", false),
    ("unscrew", false),
    ("screw", false),
    ("hammer", false),
    ("nail", false),
    ("seal", false),
    ("stir", false),
    ("mix", false),
    ("fix", false),
    ("repair", false),
    ("water", false),
];

const PARTS: &[&str] = &[
    "handle", "head", "shaft", "bowl", "blade", "body", "cap", "rim", "neck",
];

const STOP: &[&str] = &[
    "the",
    "of",
    "is",
    "am",
    "are",
    "was",
    "were",
    "be",
    "been",
    "being",
    "do",
    "does",
    "did",
    "have",
    "has",
    "had",
    "a",
    "an",
    "bit",
    "little",
    "very",
    "so",
    "too",
    "really",
    "quite",
    "just",
    "now",
    "right",
    "here",
    "there",
    "this",
    "that",
    "it",
    "its",
    "my",
    "your",
    "our",
    "their",
    "his",
    "her",
    "which",
    "who",
    "what",
    "where",
    "when",
    "how",
    "as",
    "if",
    "or",
    "up",
    "make",
    "made",
    "making",
    "some",
    "myself",
    "yourself",
    "am",
    "feel",
    "feeling",
    "got",
    "gotten",
    "will",
    "shall",
    "should",
    "must",
    "might",
    "going",
    "gonna",
    "wanna",
    "let",
    "us",
    "them",
    "they",
    "he",
    "she",
    "we",
    "i",
    "you",
    "me",
    "on",
    "in",
    "at",
    "to",
    "for",
    "with",
    "from",
    "by",
    "into",
    "onto",
    "out",
    "off",
    "over",
    "under",
    "about",
    "around",
    "again",
    "first",
    "second",
    "then",
    "also",
    "and",
    "but",
    "not",
    "no",
    "yes",
    "all",
    "every",
    "each",
    "any",
    "one",
    "ones",
    "new",
    "fresh",
    "appropriate",
    "right",
    "suitable",
    "proper",
    "correct",
    "good",
    "best",
    "nice",
    "kind",
    "sort",
    "type",
    "way",
    "time",
    "today",
    "later",
    "soon",
    "quickly",
    "slowly",
    "carefully",
    "gently",
    "immediately",
    "asap",
    "something",
    "anything",
    "everything",
    "thing",
    "things",
    "stuff",
    "item",
    "items",
    "object",
    "objects",
    "there",
    "these",
    "those",
    "mine",
    "yours",
    "own",
    "more",
    "less",
    "most",
    "least",
    "than",
    "such",
    "other",
    "another",
    "same",
    "else",
    "sure",
    "okay",
    "ok",
    "thanks",
    "thank",
    "hey",
    "hi",
    "hello",
    "robot",
    "please",
    "kindly",
    "could",
    "would",
    "can",
    "may",
    "able",
    "mind",
    "lot",
    "loads",
    "much",
    "many",
    "few",
    "enough",
    "because",
    "since",
    "while",
    "mean",
    "instead",
    "actually",
    "rather",
    "exactly",
    "only",
    "still",
    "already",
    "yet",
    "ever",
    "execution",
    "execute",
    "confirm",
    "confirmed",
    "proceed",
    "go",
    "ahead",
    "done",
    "fine",
    "great",
    "perfect",
    "cool",
    "alright",
    "yeah",
    "yep",
    "yup",
    "cancel",
    "stop",
    "abort",
    "never",
    "nevermind",
    "whatever",
    "either",
    "whichever",
    "choose",
    "matter",
    "doesn",
    "don",
    "won",
    "wouldn",
    "couldn",
    "isn",
    "aren",
    "myself",
    "himself",
    "herself",
    "ourselves",
    "away",
    "back",
    "down",
    "along",
    "together",
    "inside",
    "top",
    "bottom",
    "left",
    "middle",
    "front",
    "behind",
    "near",
    "next",
    "beside",
    "between",
    "shelf",
    "table",
    "cabinet",
    "desk",
    "counter",
    "cupboard",
    "sliced",
    "whole",
    "piece",
    "pieces",
    "pair",
    "set",
    "board",
    "form",
    "box",
    "package",
    "parcel",
    "package",
    "cardboard",
    "paper",
    "note",
    "friend",
    "mother",
    "father",
    "mom",
    "mum",
    "dad",
    "sister",
    "brother",
    "wife",
    "husband",
    "boss",
    "family",
    "picture",
    "wall",
    "others",
    "another",
    "brother",
    "writer",
    "waiter",
    "later",
    "frame",
    "window",
    "door",
    "floor",
    "room",
    "kitchen",
    "office",
    "home",
    "work",
    "job",
    "task",
    "help",
    "today",
    "tonight",
    "tomorrow",
    "morning",
    "evening",
    "breakfast",
    "lunch",
    "dinner",
    "meal",
    "hand",
    "fingers",
    "finger",
    "arm",
    "someone",
    "somebody",
    "anyone",
    "anybody",
    "nothing",
    "none",
    "use",
    "used",
    "using",
    "useful",
    "tidy",
    "shelves",
    "everyone",
    "like",
    "love",
    "enjoy",
    "try",
    "trying",
    "start",
    "started",
    "keep",
    "seem",
    "seems",
    "look",
    "looks",
    "looking",
    "see",
    "saw",
    "think",
    "know",
    "tell",
    "ask",
    "say",
    "said",
    "cold",
    "hot",
    "warm",
    "heavy",
    "light",
    "lightest",
    "healthy",
    "healthiest",
    "filling",
    "energy",
    "diet",
    "calorie",
    "calories",
    "kcal",
    "high",
    "low",
    "lower",
    "lowest",
    "highest",
    "fewest",
    "whiteboard",
    "juice",
    "coffee",
    "tea",
    "soup",
    "water",
    "loose",
    "spilled",
    "spilt",
    "screw",
    "screws",
    "nail",
    "nails",
    "laptop",
    "computer",
    "click",
    "point",
    "flowers",
    "flower",
    "sign",
    "write",
    "call",
    "seal",
    "cut",
    "peel",
    "open",
];

static VERB_FORMS: LazyLock<Vec<(&'static str, Lex)>> = LazyLock::new(verb_forms);

/// The phrase lexicon: phrase → meanings.
static LEXICON: LazyLock<HashMap<&'static str, Vec<Lex>>> = LazyLock::new(|| {
    let mut m: HashMap<&'static str, Vec<Lex>> = HashMap::new();
    let mut add = |k: &'static str, l: Lex| {
        let e = m.entry(k).or_default();
        if !e.contains(&l) {
            e.push(l);
        }
    };
    for (name, words) in kb::OBJECT_WORDS {
        for w in *words {
            add(w, Lex::Obj(name));
        }
    }
    for (w, g, mass) in kb::GROUP_WORDS {
        add(w, Lex::Group(*g, *mass));
    }
    for (w, l) in VERB_FORMS.iter() {
        add(w, l.clone());
    }
    for (w, n, s) in kb::NEED_WORDS {
        add(w, Lex::Need(*n, *s));
    }
    for p in PARTS {
        add(p, Lex::Part(p));
    }
    add("tip", Lex::Part("shaft"));
    add("grip", Lex::Part("handle"));
    add("handles", Lex::Part("handle"));
    for (w, u) in UNSUPPORTED {
        add(w, Lex::Unsupported(w, *u));
    }
    for w in [
        "yellow", "red", "green", "orange", "round", "long", "sharp", "heavy", "fragile", "tall",
        "flat", "metal",
    ] {
        add(w, Lex::Trait(w));
    }
    for w in [
        "big", "bigger", "biggest", "large", "larger", "largest", "huge",
    ] {
        add(w, Lex::Size(true));
    }
    for w in [
        "small",
        "smaller",
        "smallest",
        "little one",
        "tiny",
        "tiniest",
    ] {
        add(w, Lex::Size(false));
    }
    for w in [
        "low calories",
        "low calorie",
        "low in calories",
        "fewest calories",
        "least calories",
        "lowest calories",
        "lowest calorie",
        "fewer calories",
        "less calories",
        "few calories",
        "low energy",
        "diet",
        "dieting",
        "lose weight",
        "losing weight",
        "healthy",
        "healthiest",
        "light",
        "lightest",
        "slimming",
        "not too many calories",
    ] {
        add(w, Lex::Calories(true));
    }
    for w in [
        "high calories",
        "high calorie",
        "most calories",
        "more calories",
        "many calories",
        "lots of calories",
        "most energy",
        "more energy",
        "energy",
        "filling",
        "most filling",
    ] {
        add(w, Lex::Calories(false));
    }
    for w in [
        "everything",
        "all of it",
        "all of them",
        "every item",
        "every object",
        "anything and everything",
    ] {
        add(w, Lex::Generic(true));
    }
    for w in [
        "something",
        "anything",
        "thing",
        "one",
        "item",
        "object",
        "stuff",
        "things",
        "items",
        "objects",
        "thingy",
        "some thing",
        "whatever works",
    ] {
        add(w, Lex::Generic(false));
    }
    for w in ["it", "that", "this", "that one", "this one"] {
        add(w, Lex::Pron(false));
    }
    for w in ["them", "those", "these", "they", "both of them"] {
        add(w, Lex::Pron(true));
    }
    for w in [
        "all",
        "every",
        "each",
        "both",
        "all the",
        "all of the",
        "every single",
    ] {
        add(w, Lex::Quant(true));
    }
    for w in [
        "a",
        "an",
        "any",
        "some",
        "another",
        "single",
        "a single",
        "one of the",
    ] {
        add(w, Lex::Quant(false));
    }
    for w in ["the", "my", "your", "our", "his", "her", "their"] {
        add(w, Lex::Det);
    }
    for (w, p) in [
        ("into", Prep::Into),
        ("inside", Prep::Into),
        ("in to", Prep::Into),
        ("inside of", Prep::Into),
        ("in", Prep::In),
        ("within", Prep::In),
        ("on", Prep::On),
        ("onto", Prep::On),
        ("on to", Prep::On),
        ("on top of", Prep::On),
        ("upon", Prep::On),
        ("to", Prep::To),
        ("towards", Prep::To),
        ("toward", Prep::To),
        ("out of", Prep::OutOf),
        ("from", Prep::From),
        ("off", Prep::Off),
        ("off of", Prep::Off),
        ("by", Prep::By),
        ("with", Prep::With),
        ("for", Prep::For),
        ("at", Prep::At),
        ("next to", Prep::Near),
        ("beside", Prep::Near),
        ("near", Prep::Near),
        ("under", Prep::Near),
        ("behind", Prep::Near),
        ("in front of", Prep::Near),
        ("close to", Prep::Near),
        ("between", Prep::Near),
        ("among", Prep::Near),
    ] {
        add(w, Lex::Prep(p));
    }
    for w in [
        "table",
        "desk",
        "counter",
        "table top",
        "tabletop",
        "worktop",
    ] {
        add(w, Lex::Place(Place::Table));
    }
    for w in [
        "cabinet",
        "shelf",
        "shelves",
        "cupboard",
        "top shelf",
        "bottom shelf",
        "rack",
    ] {
        add(w, Lex::Place(Place::Cabinet));
    }
    for w in ["me", "us", "my hand", "my hands", "myself"] {
        add(w, Lex::Me);
    }
    for w in ["you", "robot", "u"] {
        add(w, Lex::You);
    }
    for w in ["i", "we"] {
        add(w, Lex::I);
    }
    for w in ["and", "also", "plus", "as well as", "along with"] {
        add(w, Lex::And);
    }
    for w in [
        "then",
        "and then",
        "after that",
        "afterwards",
        "next",
        "finally",
        "and after that",
        "after",
        "before that",
        "later",
    ] {
        add(w, Lex::Then);
    }
    for w in ["but", "however", "although"] {
        add(w, Lex::But);
    }
    for w in ["not", "do not", "dont", "never", "no need", "without"] {
        add(w, Lex::Neg);
    }
    for w in [
        "confirm",
        "confirmed",
        "confirm execution",
        "execute",
        "execution",
        "yes",
        "yeah",
        "yep",
        "yup",
        "ok",
        "okay",
        "sure",
        "go ahead",
        "proceed",
        "do it",
        "correct",
        "right",
        "exactly",
        "affirmative",
        "sounds good",
        "that is right",
        "fine",
        "alright",
        "perfect",
        "great",
        "please do",
        "start",
        "run it",
        "looks good",
    ] {
        add(w, Lex::Confirm);
    }
    for w in [
        "cancel",
        "stop",
        "abort",
        "never mind",
        "nevermind",
        "forget it",
        "halt",
        "no",
    ] {
        add(w, Lex::Cancel);
    }
    for w in [
        "any",
        "either",
        "whichever",
        "whatever",
        "you choose",
        "your choice",
        "any one",
        "any of them",
        "either one",
        "does not matter",
        "doesnt matter",
        "do not care",
        "surprise me",
        "up to you",
        "you decide",
    ] {
        add(w, Lex::AnyOne);
    }
    for w in [
        "i mean",
        "i meant",
        "instead",
        "actually",
        "rather",
        "sorry",
        "i said",
        "not that",
        "the other",
        "other one",
        "the other one",
    ] {
        add(w, Lex::Correction);
    }
    for w in ["away", "back", "down", "out", "up", "over", "aside"] {
        add(w, Lex::Particle(w));
    }
    for w in [
        "please",
        "kindly",
        "could",
        "would",
        "can",
        "will",
        "may",
        "might",
        "mind",
        "thanks",
        "thank",
        "thank you",
        "hey",
        "hi",
        "hello",
        "just",
        "now",
        "quickly",
        "carefully",
        "gently",
        "first",
        "real quick",
        "be so kind",
        "if you can",
        "if possible",
    ] {
        add(w, Lex::Polite);
    }
    m
});

/// Words that must never be "corrected" into an object name.
static KNOWN_WORDS: LazyLock<std::collections::HashSet<&'static str>> = LazyLock::new(|| {
    let mut s: std::collections::HashSet<&'static str> = STOP.iter().copied().collect();
    for k in LEXICON.keys() {
        if !k.contains(' ') {
            s.insert(k);
        }
    }
    s
});

/// Single words that typos are corrected to (length ≥ 4), with meanings.
static FUZZY_TARGETS: LazyLock<Vec<(&'static str, Vec<Lex>)>> = LazyLock::new(|| {
    let mut v = Vec::new();
    for (k, lex) in LEXICON.iter() {
        if k.contains(' ') || k.chars().count() < 4 {
            continue;
        }
        let long = k.chars().count() >= 6;
        let useful: Vec<Lex> = lex
            .iter()
            .filter(|l| match l {
                Lex::Obj(_) | Lex::Group(..) => true,
                Lex::Need(_, strong) => *strong && long,
                _ => false,
            })
            .cloned()
            .collect();
        if !useful.is_empty() {
            v.push((*k, useful));
        }
    }
    v.sort_by(|a, b| a.0.cmp(b.0));
    v
});

/// Lower case, apostrophes unified, contractions expanded, possessive `'s`
/// dropped, hyphens as spaces.
pub(crate) fn normalise(text: &str) -> String {
    let mut s: String = text
        .chars()
        .map(|c| match c {
            '\u{2019}' | '\u{2018}' | '`' => '\'',
            '-' | '_' | '/' => ' ',
            c => c.to_ascii_lowercase(),
        })
        .collect();
    for (from, to) in [
        ("i'm", "i am"),
        ("i'd", "i would"),
        ("i've", "i have"),
        ("i'll", "i will"),
        ("we're", "we are"),
        ("we'd", "we would"),
        ("you're", "you are"),
        ("it's", "it is"),
        ("that's", "that is"),
        ("what's", "what is"),
        ("where's", "where is"),
        ("there's", "there is"),
        ("here's", "here is"),
        ("let's", "let us"),
        ("can't", "can not"),
        ("cannot", "can not"),
        ("won't", "will not"),
        ("don't", "do not"),
        ("doesn't", "does not"),
        ("didn't", "did not"),
        ("isn't", "is not"),
        ("aren't", "are not"),
        ("wouldn't", "would not"),
        ("couldn't", "could not"),
        ("shouldn't", "should not"),
        ("wanna", "want to"),
        ("gimme", "give me"),
        ("gonna", "going to"),
    ] {
        s = s.replace(from, to);
    }
    s = s
        .replace("'s ", " ")
        .replace("s' ", "s ")
        .replace('\'', " ");
    s
}

fn singular(w: &str) -> Option<String> {
    if w.len() <= 3 {
        return None;
    }
    if let Some(stem) = w.strip_suffix("ves") {
        return Some(format!("{stem}fe"));
    }
    if let Some(stem) = w.strip_suffix("ies") {
        return Some(format!("{stem}y"));
    }
    if let Some(stem) = w.strip_suffix("es")
        && (stem.ends_with("ch")
            || stem.ends_with("sh")
            || stem.ends_with('x')
            || stem.ends_with("ss"))
    {
        return Some(stem.to_string());
    }
    w.strip_suffix('s')
        .filter(|s| !s.ends_with('s'))
        .map(str::to_string)
}

fn lookup(phrase: &str) -> Option<(Vec<Lex>, bool)> {
    if let Some(l) = LEXICON.get(phrase) {
        return Some((l.clone(), false));
    }
    // plural of the last word
    let (head, last) = match phrase.rsplit_once(' ') {
        Some((h, l)) => (Some(h), l),
        None => (None, phrase),
    };
    let sing = singular(last)?;
    let cand = match head {
        Some(h) => format!("{h} {sing}"),
        None => sing,
    };
    let l = LEXICON.get(cand.as_str())?;
    let nouns: Vec<Lex> = l
        .iter()
        .filter(|x| {
            matches!(
                x,
                Lex::Obj(_) | Lex::Group(..) | Lex::Need(..) | Lex::Part(_)
            )
        })
        .cloned()
        .collect();
    (!nouns.is_empty()).then_some((nouns, true))
}

fn fuzzy(word: &str) -> Option<Vec<Lex>> {
    let n = word.chars().count();
    if n < 5 || KNOWN_WORDS.contains(word) || word.chars().any(|c| c.is_ascii_digit()) {
        return None;
    }
    let max = if n >= 8 { 2 } else { 1 };
    let mut best: Option<(usize, &Vec<Lex>)> = None;
    let mut tie = false;
    for (k, lex) in FUZZY_TARGETS.iter() {
        if k.chars().count().abs_diff(n) > max {
            continue;
        }
        let d = strsim::damerau_levenshtein(word, k);
        if d > max {
            continue;
        }
        match best {
            Some((bd, bl)) if d == bd && bl != lex => tie = true,
            Some((bd, _)) if d >= bd => {}
            _ => {
                best = Some((d, lex));
                tie = false;
            }
        }
    }
    match best {
        Some((_, l)) if !tie => Some(l.clone()),
        _ => None,
    }
}

/// Splits a text into sentences (at `.`, `!`, `?`, `;` and new lines),
/// sentences into parts (at `:`), and tags the words.
pub(crate) fn analyse(text: &str) -> Vec<Sentence> {
    let norm = normalise(text);
    let mut sentences = Vec::new();
    let mut parts: Vec<Vec<Token>> = Vec::new();
    let mut words: Vec<String> = Vec::new();
    let flush_words = |words: &mut Vec<String>, parts: &mut Vec<Vec<Token>>| {
        let toks = tag(words);
        words.clear();
        parts.push(toks);
    };
    let mut cur = String::new();
    for c in norm.chars().chain(std::iter::once('.')) {
        if c.is_alphanumeric() {
            cur.push(c);
            continue;
        }
        if !cur.is_empty() {
            words.push(std::mem::take(&mut cur));
        }
        match c {
            '.' | '!' | '?' | ';' | '\n' => {
                flush_words(&mut words, &mut parts);
                parts.retain(|p| !p.is_empty());
                if !parts.is_empty() {
                    sentences.push(Sentence {
                        parts: std::mem::take(&mut parts),
                    });
                }
            }
            ':' => flush_words(&mut words, &mut parts),
            ',' | '(' | ')' => words.push(",".into()),
            _ => {}
        }
    }
    sentences
}

fn tag(words: &[String]) -> Vec<Token> {
    let mut out: Vec<Token> = Vec::new();
    let mut i = 0;
    while i < words.len() {
        if words[i] == "," {
            out.push(Token {
                text: ",".into(),
                lex: vec![Lex::Comma],
                plural: false,
            });
            i += 1;
            continue;
        }
        let mut matched = false;
        for len in (1..=MAX_PHRASE.min(words.len() - i)).rev() {
            if words[i..i + len].iter().any(|w| w == ",") {
                continue;
            }
            let phrase = words[i..i + len].join(" ");
            if let Some((lex, plural)) = lookup(&phrase) {
                out.push(Token {
                    text: phrase,
                    lex,
                    plural,
                });
                i += len;
                matched = true;
                break;
            }
        }
        if matched {
            continue;
        }
        let w = &words[i];
        let lex = if let Some(l) = fuzzy(w) {
            l
        } else if let Some(l) = singular(w).and_then(|s| fuzzy(&s)) {
            l
        } else if STOP.contains(&w.as_str()) {
            vec![Lex::Stop]
        } else {
            vec![Lex::Unknown]
        };
        out.push(Token {
            text: w.clone(),
            lex,
            plural: false,
        });
        i += 1;
    }
    disambiguate(&mut out);
    out
}

/// Context rules: "orange" before a noun is a colour; "that"/"this" before
/// a noun is a determiner; "one" after a determiner is a pronoun-like head;
/// "cup of coffee" is a measure, not the cup.
fn disambiguate(t: &mut [Token]) {
    for i in 0..t.len() {
        let next_is_noun = t.get(i + 1).is_some_and(|n| {
            n.is(|l| {
                matches!(
                    l,
                    Lex::Obj(_)
                        | Lex::Group(..)
                        | Lex::Generic(_)
                        | Lex::Unknown
                        | Lex::Trait(_)
                        | Lex::Need(..)
                )
            }) && !n.is(|l| matches!(l, Lex::Verb(_)))
        });
        let text = t[i].text.clone();
        if t[i].obj().is_some() && t[i].is(|l| matches!(l, Lex::Trait(_))) {
            if next_is_noun {
                t[i].lex.retain(|l| matches!(l, Lex::Trait(_)));
            } else {
                t[i].lex.retain(|l| !matches!(l, Lex::Trait(_)));
            }
        }
        if matches!(text.as_str(), "that" | "this") && next_is_noun {
            t[i].lex = vec![Lex::Det];
        }
        if matches!(text.as_str(), "these" | "those") && next_is_noun {
            t[i].lex = vec![Lex::Det];
        }
        // "cup of coffee", "glass of water", "mug of tea": a measure.
        if matches!(text.as_str(), "cup" | "glass" | "mug")
            && t.get(i + 1).is_some_and(|n| n.text == "of")
            && t.get(i + 2)
                .is_some_and(|n| n.is(|l| matches!(l, Lex::Need(..))))
        {
            t[i].lex = vec![Lex::Stop];
        }
        // "to" before a verb-like word is an infinitive marker.
        if text == "to"
            && t.get(i + 1).is_some_and(|n| {
                n.is(|l| {
                    matches!(
                        l,
                        Lex::Verb(_) | Lex::Unsupported(..) | Lex::Need(..) | Lex::Unknown
                    )
                }) && !n.is(|l| matches!(l, Lex::Obj(_) | Lex::Place(_) | Lex::Det | Lex::Quant(_)))
            })
        {
            t[i].lex = vec![Lex::InfTo];
        }
        // a part word right after "by", "at", "from" or an object stays a
        // part; the spoon's "bowl" is a part only after "spoon"/"by".
        if text == "bowl" || text == "head" {
            let prev_part_ctx = i > 0
                && (t[i - 1].text == "the" || t[i - 1].text == "its")
                && i > 1
                && matches!(t[i - 2].main(), Lex::Prep(Prep::By | Prep::At | Prep::From));
            if text == "bowl" && !prev_part_ctx {
                t[i].lex.retain(|l| !matches!(l, Lex::Part(_)));
            }
        }
    }
}
