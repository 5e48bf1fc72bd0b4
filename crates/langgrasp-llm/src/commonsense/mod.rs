//! [`CommonsenseParser`]: the offline, embedded intent parser. No network,
//! no key, no model file: a knowledge base over the 22 catalogue objects
//! (`spec/objects.md`) and a shallow parser of instructions.
//!
//! How a turn is understood:
//! 1. The text is normalised (lower case, contractions expanded,
//!    possessives dropped) and tagged: objects and their synonyms,
//!    plurals, typos within a small edit distance, groups ("food",
//!    "tools", "electronics"), need cues ("thirsty", "drive a nail"),
//!    attributes (colour, shape, size, calories), verbs, prepositions,
//!    politeness (ignored).
//! 2. Sentences are cut into commands at imperative verbs ("put ... and
//!    then hand me ..."); the text outside commands is context (needs). A
//!    command's noun phrases are split at "and"/commas; a destination
//!    phrase ("into the bowl") closes a group, so "the fruit in the bowl
//!    and the vegetable on the plate" gives two commands.
//! 3. Each target is resolved against the scene: a named object; a group
//!    (all members for "the food", one for "a fruit"); something that
//!    serves the needs (scores from the knowledge base, `Σ affinity`); a
//!    pronoun (the previous target). Several equally good candidates, or
//!    "that" with nothing to point at, make a clarifying question; the
//!    next turns answer it ("the yellow one", "I mean the screwdriver").
//! 4. Steps: `grasp` (the part per the conventions of
//!    `spec/intent-benchmark.md`: a tool handed over is held by its working
//!    end, a tool moved by its handle, a mug or basket by its handle, a plate
//!    by its rim, a vase by its neck), then `place` or `handover`. The plan
//!    is validated before it is returned.
//!
//! Declines: an empty instruction, an object that is not in the scene
//! (never invented), a request outside the four actions ("throw the knife
//! at the window").
//!
//! The parser is stateless: it replays the dialogue's user turns, so the
//! same dialogue always gets the same answer.
//!
//! ```
//! use langgrasp_core::{Dialogue, IntentParser, ParserReply, SceneContext};
//! use langgrasp_llm::commonsense::CommonsenseParser;
//! let scene = SceneContext::from_objects(["pen", "mug", "hammer"], None);
//! let p = CommonsenseParser::new();
//! let reply = p.parse(&scene, &Dialogue::from_user("I need to drive a nail.")).unwrap();
//! let plan = reply.plan().unwrap();
//! assert_eq!(plan.steps[0].target.object, "hammer");
//! assert_eq!(plan.steps[0].target.part.as_deref(), Some("head"));
//! ```

mod kb;
mod lexer;

use kb::{Group, Need, Purpose};
use langgrasp_core::catalog::{self, Place, SceneKind};
use langgrasp_core::dialogue::{Dialogue, ParserReply, SceneContext};
use langgrasp_core::error::{Error, Result};
use langgrasp_core::intent::IntentParser;
use langgrasp_core::plan::{Action, Destination, PLAN_VERSION, Plan, Step, Target};
use lexer::{Lex, Prep, Token, Verb};

/// The offline commonsense intent parser (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct CommonsenseParser {
    _private: (),
}

impl CommonsenseParser {
    /// A parser with the built-in knowledge base.
    pub fn new() -> Self {
        Self::default()
    }

    /// Answers one user turn after the earlier ones (all replayed).
    fn run(&self, scene: &SceneContext, dialogue: &Dialogue) -> Result<ParserReply> {
        let scene = Scene::new(scene);
        let mut state = State::default();
        let mut last = None;
        for text in dialogue.user_turns() {
            last = Some(state.turn(&scene, text));
        }
        last.ok_or_else(|| Error::invalid("dialogue", "no user turn to answer"))
    }
}

impl IntentParser for CommonsenseParser {
    fn name(&self) -> &str {
        "commonsense"
    }
    fn parse(&self, scene: &SceneContext, dialogue: &Dialogue) -> Result<ParserReply> {
        self.run(scene, dialogue)
    }
}

/// The scene as the parser sees it: the catalogue objects present, in the
/// scene's order.
struct Scene {
    objects: Vec<&'static str>,
    kind: Option<SceneKind>,
    names: Vec<String>,
}

impl Scene {
    fn new(ctx: &SceneContext) -> Self {
        let mut objects: Vec<&'static str> = Vec::new();
        for o in &ctx.objects {
            if let Some(info) = catalog::object(o.trim())
                && !objects.contains(&info.name)
            {
                objects.push(info.name);
            }
        }
        Scene {
            objects,
            kind: ctx.kind,
            names: ctx.objects.clone(),
        }
    }
    fn has(&self, o: &str) -> bool {
        self.objects.contains(&o)
    }
    fn list(&self) -> String {
        if self.objects.is_empty() {
            "nothing".into()
        } else {
            self.objects.join(", ")
        }
    }
}

/// What a command does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Act {
    Detect,
    Grasp,
    Place,
    Handover,
}

/// A resolved (or still open) command.
#[derive(Debug, Clone)]
struct Cmd {
    act: Act,
    /// The targets, in order (empty while `open`).
    objects: Vec<&'static str>,
    /// What the target was chosen from (for "the other one", "the yellow one").
    candidates: Vec<&'static str>,
    /// An unresolved target: the candidates to ask about (empty: anything).
    open: Option<Vec<&'static str>>,
    /// The destination of a place.
    dest: Option<Destination>,
    /// A place whose destination is not known yet.
    dest_open: bool,
    /// A part the user asked for.
    part: Option<&'static str>,
    /// Words that tell the instance apart.
    attrs: Vec<String>,
    /// Whether the target was inferred (group, need, pronoun) rather than named.
    flexible: bool,
    /// The needs that chose the target.
    needs: Vec<Need>,
    /// The noun used in questions ("fruit", "tool").
    noun: &'static str,
}

impl Cmd {
    fn new(act: Act) -> Self {
        Cmd {
            act,
            objects: Vec::new(),
            candidates: Vec::new(),
            open: None,
            dest: None,
            dest_open: false,
            part: None,
            attrs: Vec::new(),
            flexible: false,
            needs: Vec::new(),
            noun: "item",
        }
    }
}

/// The dialogue state while the user turns are replayed.
#[derive(Debug, Default)]
struct State {
    /// The commands of the last plan.
    last: Option<Vec<Cmd>>,
    /// Commands waiting for the answer to a question.
    pending: Option<Vec<Cmd>>,
}

/// Modifiers of a noun phrase or a turn.
#[derive(Debug, Clone, Default)]
struct Mods {
    traits: Vec<&'static str>,
    size: Option<bool>,
    low_cal: Option<bool>,
}

impl Mods {
    fn is_empty(&self) -> bool {
        self.traits.is_empty() && self.size.is_none() && self.low_cal.is_none()
    }
    fn absorb(&mut self, t: &Token) {
        for l in &t.lex {
            match l {
                Lex::Trait(w) if !self.traits.contains(w) => self.traits.push(w),
                Lex::Size(b) => self.size = Some(*b),
                Lex::Calories(b) => self.low_cal = Some(*b),
                _ => {}
            }
        }
    }
}

/// A noun phrase head.
#[derive(Debug, Clone, PartialEq)]
enum Head {
    None,
    Unknown(String),
    NeedOnly,
    Pron(bool),
    Generic(bool),
    Group(Group, bool),
    Obj(&'static str),
}

impl Head {
    fn rank(&self) -> u8 {
        match self {
            Head::None => 0,
            Head::Unknown(_) => 1,
            Head::NeedOnly => 2,
            Head::Pron(_) | Head::Generic(_) => 3,
            Head::Group(..) => 4,
            Head::Obj(_) => 5,
        }
    }
}

/// A noun phrase.
#[derive(Debug, Clone)]
struct Np {
    head: Head,
    all: Option<bool>,
    definite: bool,
    plural: bool,
    mods: Mods,
    needs: Vec<(Need, bool)>,
    part: Option<&'static str>,
    /// A part written right after the object ("the knife handle"): the
    /// part to hold when moving it, not when handing it over.
    part_adj: Option<&'static str>,
}

impl Np {
    fn new() -> Self {
        Np {
            head: Head::None,
            all: None,
            definite: false,
            plural: false,
            mods: Mods::default(),
            needs: Vec::new(),
            part: None,
            part_adj: None,
        }
    }
    fn set_head(&mut self, h: Head) {
        if h.rank() >= self.head.rank() {
            self.head = h;
        }
    }
}

/// A destination phrase.
#[derive(Debug, Clone, PartialEq)]
enum DestWord {
    Obj(&'static str),
    Place(Place),
    Unknown(String),
}

/// One chunk of a command: a noun phrase and its prepositional phrases.
#[derive(Debug, Clone)]
struct Chunk {
    np: Np,
    dests: Vec<(Prep, DestWord)>,
    to_me: bool,
    out: bool,
    particles: Vec<&'static str>,
    with_np: Option<Np>,
}

/// A command as written, before the scene is consulted.
#[derive(Debug, Clone)]
struct Draft {
    verb: Verb,
    nps: Vec<Np>,
    dest: Option<DestWord>,
    to_me: bool,
    out: bool,
    particles: Vec<&'static str>,
    with_np: Option<Np>,
    negated: bool,
}

/// Everything read from one user turn.
#[derive(Debug, Default)]
struct TurnInfo {
    drafts: Vec<Draft>,
    /// Needs outside commands (strong or weak), in order.
    context_needs: Vec<(Need, bool)>,
    context_mods: Mods,
    /// Objects named anywhere in the turn, in order.
    mentions: Vec<&'static str>,
    /// All modifiers anywhere in the turn.
    mods: Mods,
    /// The first destination phrase anywhere.
    dest: Option<DestWord>,
    unsafe_verb: Option<&'static str>,
    unsupported: Option<&'static str>,
    confirm: bool,
    cancel: bool,
    any_one: bool,
    correction: bool,
    unknown: Vec<String>,
    food_mentioned: bool,
    pronoun: bool,
    /// Only politeness, stop words and confirmations.
    contentless: bool,
}

fn is_np_start(t: &Token) -> bool {
    t.is(|l| {
        matches!(
            l,
            Lex::Det
                | Lex::Quant(_)
                | Lex::Obj(_)
                | Lex::Group(..)
                | Lex::Generic(_)
                | Lex::Pron(_)
                | Lex::Trait(_)
                | Lex::Size(_)
                | Lex::Unknown
                | Lex::Need(..)
                | Lex::Me
                | Lex::Particle(_)
                | Lex::Calories(_)
        )
    })
}

fn is_boundary(t: &Token) -> bool {
    matches!(t.main(), Lex::And | Lex::Then | Lex::Comma | Lex::But)
}

fn is_polite(t: &Token) -> bool {
    matches!(t.main(), Lex::Polite)
}

/// Whether the verb at `i` is in imperative position: at the start of a
/// clause (after politeness and "could you"), or after "you to".
fn imperative_at(toks: &[Token], i: usize) -> (bool, bool) {
    let mut j = i;
    let mut negated = false;
    let mut seen_you = false;
    let mut unknown = 0;
    while j > 0 {
        j -= 1;
        let t = &toks[j];
        match t.main() {
            Lex::Polite => continue,
            // a misspelt "please" or "hey": at most two unknown words
            Lex::Unknown if unknown < 2 && !seen_you => {
                unknown += 1;
                continue;
            }
            Lex::Neg => {
                negated = true;
                continue;
            }
            Lex::You if !seen_you => {
                seen_you = true;
                continue;
            }
            Lex::And | Lex::Then | Lex::Comma | Lex::But | Lex::Correction => {
                return (true, negated);
            }
            Lex::InfTo => {
                // "I want you to give me ...": a command to the robot.
                let mut k = j;
                while k > 0 {
                    k -= 1;
                    if is_polite(&toks[k]) {
                        continue;
                    }
                    return (matches!(toks[k].main(), Lex::You), negated);
                }
                return (false, negated);
            }
            Lex::Confirm | Lex::Cancel if !seen_you => return (true, negated),
            _ => return (false, negated),
        }
    }
    (true, negated)
}

fn verb_like(t: &Token) -> bool {
    t.is(|l| matches!(l, Lex::Verb(_) | Lex::Unsupported(..)))
}

/// Finds the command verbs of a sentence part: (index, verb, negated).
fn command_verbs(toks: &[Token], info: &mut TurnInfo) -> Vec<(usize, Verb, bool)> {
    let mut out = Vec::new();
    let mut last_status: Option<bool> = None;
    for i in 0..toks.len() {
        let t = &toks[i];
        if !verb_like(t) {
            continue;
        }
        let (mut imp, neg) = imperative_at(toks, i);
        // "peel and cut": a verb joined to a bare verb shares its status.
        if i >= 2
            && matches!(toks[i - 1].main(), Lex::And)
            && verb_like(&toks[i - 2])
            && let Some(s) = last_status
        {
            imp = s;
        }
        let next_np = toks.get(i + 1).is_some_and(is_np_start);
        if let Some(v) = t.verb() {
            let is_cmd = match v {
                Verb::Help => false,
                // "X go(es) into Y": needs a subject before it.
                Verb::Go => {
                    let start = out.last().map_or(0, |(k, _, _)| k + 1);
                    toks[start..i]
                        .iter()
                        .any(|x| x.is(|l| matches!(l, Lex::Obj(_) | Lex::Group(..) | Lex::Pron(_))))
                        && toks
                            .get(i + 1)
                            .is_some_and(|n| matches!(n.main(), Lex::Prep(_) | Lex::Particle(_)))
                }
                // "I want the apple", "my laptop needs something": the
                // noun phrase makes it a request; "want to" is a need.
                Verb::Want => next_np && !matches!(toks.get(i + 1).map(Token::main), Some(Lex::Me)),
                _ => {
                    if imp {
                        true
                    } else {
                        // "help me put the apple in the bowl"
                        i >= 2
                            && matches!(toks[i - 1].main(), Lex::Me)
                            && toks[i - 2].verb() == Some(Verb::Help)
                    }
                }
            };
            last_status = Some(is_cmd);
            if is_cmd {
                out.push((i, v, neg));
            }
            continue;
        }
        // a verb outside the four actions
        for l in &t.lex {
            if let Lex::Unsupported(w, unsafe_) = l {
                if *unsafe_ {
                    info.unsafe_verb.get_or_insert(w);
                } else if imp && next_np && !t.is(|l| matches!(l, Lex::Obj(_))) {
                    info.unsupported.get_or_insert(w);
                } else if imp
                    && next_np
                    && i == 0
                    && toks.get(1).is_some_and(|n| {
                        matches!(n.main(), Lex::Det | Lex::Pron(_) | Lex::Quant(_))
                    })
                {
                    // "hammer the nail in"
                    info.unsupported.get_or_insert(w);
                }
            }
        }
        last_status = Some(imp);
    }
    out
}

/// Parses one chunk (a noun phrase with its prepositional phrases).
fn parse_chunk(toks: &[Token]) -> Chunk {
    let mut c = Chunk {
        np: Np::new(),
        dests: Vec::new(),
        to_me: false,
        out: false,
        particles: Vec::new(),
        with_np: None,
    };
    let mut i = 0;
    let mut prev_obj = false;
    while i < toks.len() {
        let t = &toks[i];
        if let Lex::Prep(p) = t.main() {
            let p = *p;
            // "provide me with X": X is the object.
            if p == Prep::With
                && i > 0
                && matches!(toks[i - 1].main(), Lex::Me)
                && c.np.head == Head::None
            {
                i += 1;
                continue;
            }
            let mut j = i + 1;
            while j < toks.len() && !matches!(toks[j].main(), Lex::Prep(_)) {
                j += 1;
            }
            let phrase = &toks[i + 1..j];
            let mut pnp = Np::new();
            let mut place = None;
            let mut me = false;
            let mut part = None;
            for (k, x) in phrase.iter().enumerate() {
                if let Some(o) = x.obj() {
                    pnp.set_head(Head::Obj(o));
                }
                for l in &x.lex {
                    match l {
                        Lex::Place(pl) => {
                            place.get_or_insert(*pl);
                        }
                        Lex::Me => me = true,
                        Lex::Part(pt) => {
                            part.get_or_insert(*pt);
                        }
                        Lex::Group(g, m) => pnp.set_head(Head::Group(*g, *m)),
                        Lex::Unknown if pnp.head == Head::None => {
                            pnp.head = Head::Unknown(x.text.clone())
                        }
                        Lex::Pron(pl) => pnp.set_head(Head::Pron(*pl)),
                        Lex::Generic(a) => pnp.set_head(Head::Generic(*a)),
                        _ => {}
                    }
                }
                // "in water": a place, not a thirst.
                let suppressed = k == 0 && matches!(p, Prep::In | Prep::Into | Prep::With);
                for (n, s) in x.needs() {
                    if !(suppressed && n == Need::Thirst) {
                        c.np.needs.push((n, s));
                    }
                }
                if matches!(p, Prep::With | Prep::For | Prep::To | Prep::In) {
                    c.np.mods.absorb(x);
                }
            }
            match p {
                Prep::Into | Prep::In | Prep::On | Prep::To => {
                    if me && p == Prep::To {
                        c.to_me = true;
                    } else if let Head::Obj(o) = pnp.head {
                        c.dests.push((p, DestWord::Obj(o)));
                    } else if let Some(pl) = place {
                        c.dests.push((p, DestWord::Place(pl)));
                    } else if let Head::Unknown(w) = &pnp.head
                        && p != Prep::To
                    {
                        c.dests.push((p, DestWord::Unknown(w.clone())));
                    }
                }
                Prep::OutOf | Prep::From => {
                    if place == Some(Place::Cabinet) || (p == Prep::OutOf && phrase.is_empty()) {
                        c.out = true;
                    }
                    if p == Prep::OutOf && place.is_none() && !phrase.is_empty() {
                        c.out = true;
                    }
                }
                Prep::By | Prep::At => {
                    if let Some(pt) = part {
                        c.np.part = Some(pt);
                    }
                }
                Prep::For if me => c.to_me = true,
                Prep::With => {
                    if part.is_some() && matches!(pnp.head, Head::None) {
                        // "hold it with the handle"
                        c.np.part = part;
                    } else if pnp.head != Head::None {
                        c.with_np = Some(pnp);
                    }
                }
                _ => {}
            }
            i = j;
            prev_obj = false;
            continue;
        }
        let mut is_obj = false;
        if let Some(o) = t.obj() {
            c.np.set_head(Head::Obj(o));
            if t.plural {
                c.np.plural = true;
            }
            is_obj = true;
        }
        for l in &t.lex {
            match l {
                Lex::Group(g, m) => {
                    c.np.set_head(Head::Group(*g, *m));
                    if t.plural {
                        c.np.plural = true;
                    }
                }
                Lex::Generic(a) => {
                    c.np.set_head(Head::Generic(*a));
                    if *a {
                        c.np.all = Some(true);
                    }
                    if matches!(t.text.as_str(), "things" | "items" | "objects") {
                        c.np.plural = true;
                    }
                }
                Lex::Pron(pl) => c.np.set_head(Head::Pron(*pl)),
                Lex::Quant(a) => {
                    c.np.all.get_or_insert(*a);
                }
                Lex::Det => c.np.definite = true,
                Lex::Me => c.to_me = true,
                Lex::Particle(w) => {
                    if *w == "out" {
                        c.out = true;
                    }
                    c.particles.push(w);
                }
                Lex::Part(pt) if prev_obj => c.np.part_adj = Some(pt),
                Lex::Unknown if c.np.head.rank() <= 1 => {
                    c.np.head = Head::Unknown(t.text.clone());
                }
                _ => {}
            }
        }
        for (n, s) in t.needs() {
            c.np.needs.push((n, s));
            c.np.set_head(Head::NeedOnly);
        }
        c.np.mods.absorb(t);
        prev_obj = is_obj;
        i += 1;
    }
    c
}

/// Splits a command's extent into chunks and groups them by destination.
fn drafts_of(verb: Verb, negated: bool, toks: &[Token]) -> Vec<Draft> {
    let mut chunks: Vec<Chunk> = Vec::new();
    for piece in toks.split(is_boundary) {
        if piece.is_empty() {
            continue;
        }
        let c = parse_chunk(piece);
        let headless = matches!(c.np.head, Head::None | Head::NeedOnly);
        if headless && let Some(prev) = chunks.last_mut() {
            prev.np.needs.extend(c.np.needs.iter().copied());
            prev.dests.extend(c.dests);
            prev.to_me |= c.to_me;
            prev.out |= c.out;
            prev.particles.extend(c.particles);
            if prev.np.part.is_none() {
                prev.np.part = c.np.part;
            }
            continue;
        }
        chunks.push(c);
    }
    if chunks.is_empty() {
        chunks.push(parse_chunk(&[]));
    }
    let to_me = chunks.iter().any(|c| c.to_me);
    let out = chunks.iter().any(|c| c.out);
    let particles: Vec<&'static str> = chunks.iter().flat_map(|c| c.particles.clone()).collect();
    let with_np = chunks.iter().find_map(|c| c.with_np.clone());
    let pick_dest = |dests: &[(Prep, DestWord)]| -> Option<DestWord> {
        let ok = |p: Prep| match verb {
            Verb::Give | Verb::Want | Verb::Grasp | Verb::Find => {
                matches!(p, Prep::Into | Prep::To)
            }
            _ => true,
        };
        let ds: Vec<&DestWord> = dests
            .iter()
            .filter(|(p, _)| ok(*p))
            .map(|(_, d)| d)
            .collect();
        ds.iter()
            .rev()
            .find(|d| matches!(d, DestWord::Obj(_)))
            .or_else(|| ds.iter().rev().find(|d| matches!(d, DestWord::Place(_))))
            .or_else(|| ds.last())
            .map(|d| (*d).clone())
    };
    let mut drafts: Vec<Draft> = Vec::new();
    let mut group: Vec<Np> = Vec::new();
    for c in chunks {
        let dest = pick_dest(&c.dests);
        group.push(c.np);
        if dest.is_some() {
            drafts.push(Draft {
                verb,
                nps: std::mem::take(&mut group),
                dest,
                to_me,
                out,
                particles: particles.clone(),
                with_np: with_np.clone(),
                negated,
            });
        }
    }
    if !group.is_empty() {
        // "put the apple in the bowl and the banana": the same destination.
        let dest = drafts.last().and_then(|d| d.dest.clone());
        let headless = group.iter().all(|n| n.head == Head::None);
        if !headless || drafts.is_empty() {
            drafts.push(Draft {
                verb,
                nps: group,
                dest,
                to_me,
                out,
                particles,
                with_np,
                negated,
            });
        }
    }
    drafts
}

/// Reads a user turn.
fn understand(text: &str) -> TurnInfo {
    let sentences = lexer::analyse(text);
    let mut info = TurnInfo::default();
    let mut all_tokens = 0usize;
    let mut content_tokens = 0usize;
    for s in &sentences {
        // A part before a colon is a heading when a later part has commands.
        let mut per_part: Vec<Vec<(usize, Verb, bool)>> = Vec::new();
        for p in &s.parts {
            per_part.push(command_verbs(p, &mut info));
        }
        let last_with_cmds = per_part.iter().rposition(|v| !v.is_empty());
        for (pi, part) in s.parts.iter().enumerate() {
            let cmds = if last_with_cmds.is_some_and(|l| pi < l) {
                Vec::new()
            } else {
                per_part[pi].clone()
            };
            let mut inside = vec![false; part.len()];
            for (ci, (vi, verb, neg)) in cmds.iter().enumerate() {
                let end = cmds.get(ci + 1).map_or(part.len(), |n| n.0);
                let (start, stop) = if *verb == Verb::Go {
                    let begin = if ci == 0 { 0 } else { cmds[ci - 1].0 + 1 };
                    (begin, end)
                } else {
                    (vi + 1, end)
                };
                let mut body: Vec<Token> = Vec::new();
                if *verb == Verb::Go {
                    body.extend_from_slice(&part[start..*vi]);
                    body.extend_from_slice(&part[vi + 1..stop]);
                } else {
                    body.extend_from_slice(&part[start..stop]);
                }
                for flag in inside.iter_mut().take(stop).skip(start.min(*vi)) {
                    *flag = true;
                }
                info.drafts.extend(drafts_of(*verb, *neg, &body));
            }
            for (k, t) in part.iter().enumerate() {
                all_tokens += 1;
                if let Some(o) = t.obj() {
                    info.mentions.push(o);
                    if catalog::object(o).is_some_and(|i| i.category == catalog::Category::Food) {
                        info.food_mentioned = true;
                    }
                }
                for l in &t.lex {
                    match l {
                        Lex::Group(Group::Fruit | Group::Vegetable, _)
                        | Lex::Group(Group::Category(catalog::Category::Food), _) => {
                            info.food_mentioned = true
                        }
                        Lex::Confirm => info.confirm = true,
                        Lex::Cancel => info.cancel = true,
                        Lex::AnyOne => info.any_one = true,
                        Lex::Correction => info.correction = true,
                        Lex::Pron(_) => info.pronoun = true,
                        Lex::Unknown => info.unknown.push(t.text.clone()),
                        _ => {}
                    }
                }
                info.mods.absorb(t);
                if !matches!(
                    t.main(),
                    Lex::Polite | Lex::Stop | Lex::Confirm | Lex::Comma | Lex::Det | Lex::And
                ) {
                    content_tokens += 1;
                }
                if !inside[k] {
                    let after_in = k > 0
                        && matches!(
                            toks_main(part, k - 1),
                            Some(Lex::Prep(Prep::In | Prep::Into | Prep::With))
                        );
                    for (n, st) in t.needs() {
                        if !(after_in && n == Need::Thirst) {
                            info.context_needs.push((n, st));
                        }
                    }
                    info.context_mods.absorb(t);
                }
                if info.dest.is_none()
                    && let Lex::Prep(Prep::Into | Prep::In | Prep::On | Prep::To) = t.main()
                {
                    for x in part.iter().skip(k + 1) {
                        if matches!(x.main(), Lex::Prep(_)) {
                            break;
                        }
                        if let Some(o) = x.obj() {
                            info.dest = Some(DestWord::Obj(o));
                            break;
                        }
                        if let Some(Lex::Place(pl)) =
                            x.lex.iter().find(|l| matches!(l, Lex::Place(_)))
                        {
                            info.dest = Some(DestWord::Place(*pl));
                            break;
                        }
                    }
                }
            }
        }
    }
    info.contentless = all_tokens == 0 || content_tokens == 0;
    info
}

fn toks_main(t: &[Token], i: usize) -> Option<&Lex> {
    t.get(i).map(Token::main)
}

/// Need evidence: each need once, strong cues weigh 1, weak ones 0.5,
/// refining needs only with their parent.
fn need_weights(needs: &[(Need, bool)], food_mentioned: bool) -> Vec<(Need, f32)> {
    let mut out: Vec<(Need, f32)> = Vec::new();
    for (n, strong) in needs {
        let w = if *strong { 1.0 } else { 0.5 };
        match out.iter_mut().find(|(m, _)| m == n) {
            Some(e) => e.1 = e.1.max(w),
            None => out.push((*n, w)),
        }
    }
    if food_mentioned
        && out.iter().any(|(n, _)| *n == Need::Cut)
        && !out.iter().any(|(n, _)| *n == Need::CutFood)
    {
        out.push((Need::CutFood, 1.0));
    }
    let present: Vec<Need> = out.iter().map(|(n, _)| *n).collect();
    out.retain(|(n, _)| n.parent().is_none_or(|p| present.contains(&p)));
    // "I spilled my tea": the drink is what needs cleaning up; "the roses
    // need water": the water is for the flowers.
    if present.contains(&Need::Clean) {
        out.retain(|(n, _)| !matches!(n, Need::Thirst | Need::Drink | Need::HotDrink));
    }
    if present.contains(&Need::Flowers) {
        out.retain(|(n, _)| *n != Need::Thirst);
    }
    for e in out.iter_mut() {
        if e.0.parent().is_some() {
            e.1 = 1.0;
        }
    }
    out
}

fn need_score(o: &str, needs: &[(Need, f32)]) -> f32 {
    needs.iter().map(|(n, w)| n.affinity(o) * w).sum()
}

/// The outcome of choosing among candidates.
enum Pick {
    /// One best object.
    One(&'static str, Vec<&'static str>),
    /// Several equally good ones: ask.
    Tie(Vec<&'static str>),
    /// None fits.
    Nothing,
}

impl Cmd {
    /// Records a pick: the chosen object (or the tie to ask about) and the
    /// needs it was chosen for; `None` when nothing fits.
    fn take_pick(&mut self, pick: Pick, needs: &[(Need, f32)]) -> Option<()> {
        match pick {
            Pick::One(o, ranked) => {
                self.objects.push(o);
                self.candidates = ranked;
            }
            Pick::Tie(t) => {
                self.candidates = t.clone();
                self.open = Some(t);
            }
            Pick::Nothing => return None,
        }
        self.needs = needs.iter().map(|(n, _)| *n).collect();
        Some(())
    }
}

/// Picks the one object that serves the needs and fits the modifiers best.
fn pick_one(cands: &[&'static str], needs: &[(Need, f32)], mods: &Mods) -> Pick {
    let mut c: Vec<&'static str> = cands.to_vec();
    if !needs.is_empty() {
        c.retain(|o| need_score(o, needs) > 0.0);
    }
    if c.is_empty() {
        return Pick::Nothing;
    }
    for tr in &mods.traits {
        let f: Vec<_> = c.iter().copied().filter(|o| kb::has_trait(o, tr)).collect();
        let colour_word = matches!(*tr, "yellow" | "red" | "green" | "orange");
        let known = c.iter().any(|o| !kb::colours(o).is_empty());
        if !f.is_empty() {
            c = f;
        } else if !colour_word || known {
            return Pick::Nothing;
        }
    }
    let ranked_from = c.clone();
    if let Some(low) = mods.low_cal {
        let food: Vec<(&'static str, f32)> = c
            .iter()
            .filter_map(|o| kb::kcal_per_100g(o).map(|k| (*o, k)))
            .collect();
        if !food.is_empty() {
            let key = |k: f32| if low { -k } else { k };
            let best = food.iter().map(|(_, k)| key(*k)).fold(f32::MIN, f32::max);
            c = food
                .iter()
                .filter(|(_, k)| (key(*k) - best).abs() < 1e-3)
                .map(|(o, _)| *o)
                .collect();
        }
    }
    if let Some(big) = mods.size {
        let key = |o: &str| {
            if big {
                kb::volume_m3(o)
            } else {
                -kb::volume_m3(o)
            }
        };
        let best = c.iter().map(|o| key(o)).fold(f32::MIN, f32::max);
        c.retain(|o| (key(o) - best).abs() < 1e-9);
    }
    let best = c
        .iter()
        .map(|o| need_score(o, needs))
        .fold(f32::MIN, f32::max);
    let top: Vec<&'static str> = c
        .iter()
        .copied()
        .filter(|o| (need_score(o, needs) - best).abs() < 1e-4)
        .collect();
    let mut ranked = ranked_from;
    ranked.sort_by(|a, b| need_score(b, needs).total_cmp(&need_score(a, needs)));
    match top.as_slice() {
        [one] => {
            ranked.retain(|o| o != one);
            ranked.insert(0, one);
            Pick::One(one, ranked)
        }
        [] => Pick::Nothing,
        _ => Pick::Tie(top),
    }
}

/// What resolving a turn produced.
enum Outcome {
    Cmds(Vec<Cmd>),
    Reply(ParserReply),
}

fn decline(msg: impl Into<String>) -> Outcome {
    Outcome::Reply(ParserReply::Decline(msg.into()))
}

fn article_list(objs: &[&str]) -> String {
    let named: Vec<String> = objs.iter().map(|o| format!("the {o}")).collect();
    match named.len() {
        0 => String::new(),
        1 => named[0].clone(),
        n => format!("{} or {}", named[..n - 1].join(", "), named[n - 1]),
    }
}

fn dest_of(d: &DestWord, scene: &Scene) -> std::result::Result<Destination, String> {
    match d {
        DestWord::Obj(o) => {
            if !scene.has(o) {
                return Err(format!(
                    "There is no {o} in the scene, so I cannot put anything there. I can see: {}.",
                    scene.list()
                ));
            }
            if !catalog::object(o).is_some_and(|i| i.accepts_items) {
                return Err(format!(
                    "I cannot put things into the {o}: it is not a container. Containers: basket, bowl, plate, mug, cup."
                ));
            }
            Ok(Destination::object(*o))
        }
        DestWord::Place(Place::Cabinet) if scene.kind == Some(SceneKind::Table) => {
            Err("There is no cabinet in this table scene.".into())
        }
        DestWord::Place(p) => Ok(Destination::Place { place: *p }),
        DestWord::Unknown(w) => Err(format!(
            "I cannot see a {w} to put things in. I can see: {}.",
            scene.list()
        )),
    }
}

/// Resolves the commands of a new request.
fn resolve(info: &TurnInfo, scene: &Scene, referent: &[&'static str]) -> Outcome {
    if let Some(v) = info.unsafe_verb {
        return decline(format!(
            "I will not {v} anything: that could hurt someone or break things. I can only detect, grasp, place and hand over objects."
        ));
    }
    if let Some(v) = info.unsupported {
        return decline(format!(
            "I cannot {v} things: I can only detect, grasp, place and hand over objects. Tell me what to pick up, where to put it, or what to hand you."
        ));
    }
    let ctx_needs = need_weights(&info.context_needs, info.food_mentioned);
    let drafts: Vec<&Draft> = info.drafts.iter().filter(|d| !d.negated).collect();
    if drafts.is_empty() {
        return need_only(info, scene);
    }
    let mut cmds: Vec<Cmd> = Vec::new();
    let mut prev: Vec<&'static str> = referent.to_vec();
    for d in drafts {
        // the action
        let dest = match (&d.dest, d.verb) {
            (Some(w), v) if v != Verb::Find => match dest_of(w, scene) {
                Ok(x) => Some(x),
                Err(m) => return decline(m),
            },
            _ => None,
        };
        let fill_dest = if d.verb == Verb::Fill {
            d.nps.iter().find_map(|n| match n.head {
                Head::Obj(o) => Some(o),
                _ => None,
            })
        } else {
            None
        };
        let mut cmd = Cmd::new(Act::Grasp);
        let cabinet = scene.kind == Some(SceneKind::Cabinet);
        let has = |w: &str| d.particles.contains(&w);
        cmd.act = match d.verb {
            Verb::Find => Act::Detect,
            _ if dest.is_some() => Act::Place,
            Verb::Give | Verb::Want => Act::Handover,
            Verb::Get | Verb::Take | Verb::Grasp if d.to_me => Act::Handover,
            Verb::Get | Verb::Take if d.out && cabinet => Act::Place,
            Verb::Get | Verb::Take | Verb::Grasp => Act::Grasp,
            Verb::Remove => Act::Place,
            Verb::Put | Verb::Go | Verb::Fill | Verb::Help => Act::Place,
        };
        if cmd.act == Act::Place {
            match dest {
                Some(x) => cmd.dest = Some(x),
                None => {
                    if let Some(f) = fill_dest {
                        match dest_of(&DestWord::Obj(f), scene) {
                            Ok(x) => cmd.dest = Some(x),
                            Err(m) => return decline(m),
                        }
                    } else if d.out || d.verb == Verb::Remove || has("down") {
                        cmd.dest = Some(Destination::Place {
                            place: Place::Table,
                        });
                    } else if has("away")
                        || has("back")
                        || matches!(d.verb, Verb::Put) && is_tidy(info)
                    {
                        if cabinet {
                            cmd.dest = Some(Destination::Place {
                                place: Place::Cabinet,
                            });
                        } else if has("back") {
                            cmd.dest = Some(Destination::Place {
                                place: Place::Table,
                            });
                        } else if scene.has("basket") {
                            cmd.dest = Some(Destination::object("basket"));
                        } else {
                            cmd.dest_open = true;
                        }
                    } else {
                        cmd.dest_open = true;
                    }
                }
            }
        }
        let dest_obj = cmd.dest.as_ref().and_then(|x| match x {
            Destination::Object { object, .. } => catalog::object(object).map(|i| i.name),
            _ => None,
        });
        // the targets
        let nps: Vec<Np> = if d.verb == Verb::Fill {
            d.with_np.iter().cloned().collect()
        } else {
            d.nps.clone()
        };
        let mut first = true;
        for np in &nps {
            if np.head == Head::None && !first {
                continue;
            }
            first = false;
            let mut needs_all: Vec<(Need, bool)> = np.needs.clone();
            needs_all.extend(info.context_needs.iter().copied());
            let local = need_weights(&np.needs, info.food_mentioned);
            let needs = if local.is_empty() {
                ctx_needs.clone()
            } else {
                need_weights(&needs_all, info.food_mentioned)
            };
            let mut mods = np.mods.clone();
            if mods.low_cal.is_none() {
                mods.low_cal = info.context_mods.low_cal;
            }
            let pool: Vec<&'static str> = scene
                .objects
                .iter()
                .copied()
                .filter(|o| Some(*o) != dest_obj)
                .collect();
            cmd.part = cmd.part.or(np.part);
            if cmd.act != Act::Handover {
                cmd.part = cmd.part.or(np.part_adj);
            }
            cmd.attrs
                .extend(np.mods.traits.iter().map(|s| s.to_string()));
            match &np.head {
                Head::Obj(o) => {
                    if !scene.has(o) {
                        return decline(format!(
                            "There is no {o} in the scene, so I cannot do that. I can see: {}.",
                            scene.list()
                        ));
                    }
                    cmd.objects.push(o);
                    cmd.candidates.push(o);
                }
                Head::Group(g, mass) => {
                    let members: Vec<&'static str> = pool
                        .iter()
                        .copied()
                        .filter(|o| catalog::object(o).is_some_and(|i| g.contains(i)))
                        .collect();
                    cmd.noun = g.noun();
                    cmd.flexible = true;
                    let all = np.all == Some(true)
                        || np.plural
                        || (*mass && cmd.act != Act::Handover && np.all != Some(false))
                        || (*g == Group::Everything);
                    let positive: Vec<&'static str> = members
                        .iter()
                        .copied()
                        .filter(|o| need_score(o, &local) > 0.0)
                        .collect();
                    if all {
                        let mut set = if !local.is_empty() {
                            if positive.is_empty() {
                                pool.iter()
                                    .copied()
                                    .filter(|o| need_score(o, &local) > 0.0)
                                    .collect()
                            } else {
                                positive
                            }
                        } else {
                            members.clone()
                        };
                        for tr in &np.mods.traits {
                            let f: Vec<_> = set
                                .iter()
                                .copied()
                                .filter(|o| kb::has_trait(o, tr))
                                .collect();
                            if !f.is_empty() {
                                set = f;
                            }
                        }
                        if set.is_empty() {
                            return decline(format!(
                                "There is no {} in the scene. I can see: {}.",
                                g.noun(),
                                scene.list()
                            ));
                        }
                        cmd.candidates = set.clone();
                        cmd.objects.extend(set);
                    } else {
                        let any_positive = members.iter().any(|o| need_score(o, &needs) > 0.0);
                        // "a tool for cutting paper": the need decides
                        // (scissors count as a tool here although the
                        // catalogue files them under office)
                        let tool = *g == Group::Category(catalog::Category::Tool);
                        let from = if needs.is_empty() || (any_positive && !tool) {
                            &members
                        } else {
                            &pool
                        };
                        if members.is_empty() && needs.is_empty() {
                            return decline(format!(
                                "There is no {} in the scene. I can see: {}.",
                                g.noun(),
                                scene.list()
                            ));
                        }
                        match cmd.take_pick(pick_one(from, &needs, &mods), &needs) {
                            Some(()) => {}
                            None => {
                                return decline(format!(
                                    "I cannot see a {} that fits. I can see: {}.",
                                    g.noun(),
                                    scene.list()
                                ));
                            }
                        }
                    }
                }
                Head::Pron(plural) => {
                    cmd.flexible = true;
                    let prev_ok: Vec<&'static str> = prev
                        .iter()
                        .copied()
                        .filter(|o| Some(*o) != dest_obj && scene.has(o))
                        .collect();
                    if prev_ok.is_empty() {
                        cmd.open = Some(pool.clone());
                    } else if *plural {
                        cmd.objects.extend(prev_ok.iter().copied());
                        cmd.candidates = prev_ok;
                    } else if let Some(o) = prev_ok.last() {
                        cmd.objects.push(o);
                        cmd.candidates = vec![o];
                    }
                }
                Head::Generic(_) | Head::NeedOnly | Head::Unknown(_) | Head::None => {
                    if let Head::Unknown(w) = &np.head
                        && needs.is_empty()
                        && mods.is_empty()
                    {
                        return decline(format!(
                            "I cannot see a {w} here, so I cannot do that. I can see: {}.",
                            scene.list()
                        ));
                    }
                    cmd.flexible = true;
                    let all = np.all == Some(true) || (np.plural && np.head != Head::NeedOnly);
                    if all
                        && (!local.is_empty()
                            || !np.mods.is_empty()
                            || matches!(np.head, Head::Generic(true)))
                    {
                        let mut set: Vec<&'static str> = if local.is_empty() {
                            pool.clone()
                        } else {
                            pool.iter()
                                .copied()
                                .filter(|o| need_score(o, &local) > 0.0)
                                .collect()
                        };
                        for tr in &np.mods.traits {
                            set.retain(|o| kb::has_trait(o, tr));
                        }
                        if set.is_empty() {
                            return decline(format!(
                                "I cannot see anything like that here. I can see: {}.",
                                scene.list()
                            ));
                        }
                        cmd.candidates = set.clone();
                        cmd.objects.extend(set);
                    } else if needs.is_empty() && mods.is_empty() {
                        cmd.open = Some(pool.clone());
                    } else {
                        match cmd.take_pick(pick_one(&pool, &needs, &mods), &needs) {
                            Some(()) => {}
                            None => {
                                let why = needs
                                    .first()
                                    .map(|(n, _)| {
                                        format!(
                                            " for that (you {})",
                                            n.describe()
                                                .trim_start_matches("is ")
                                                .trim_start_matches("wants ")
                                                .trim_start_matches("needs ")
                                        )
                                    })
                                    .unwrap_or_default();
                                return decline(format!(
                                    "I cannot see anything{why} in this scene. I can see: {}.",
                                    scene.list()
                                ));
                            }
                        }
                    }
                }
            }
        }
        if cmd.objects.is_empty() && cmd.open.is_none() {
            cmd.open = Some(
                scene
                    .objects
                    .iter()
                    .copied()
                    .filter(|o| Some(*o) != dest_obj)
                    .collect(),
            );
        }
        // a grasp alone holds one item
        if cmd.act == Act::Grasp && cmd.objects.len() > 1 {
            cmd.open = Some(cmd.objects.clone());
            cmd.candidates = cmd.objects.clone();
            cmd.objects.clear();
        }
        cmd.objects.retain(|o| Some(*o) != dest_obj);
        if !cmd.objects.is_empty() {
            prev = cmd.objects.clone();
        }
        cmds.push(cmd);
    }
    Outcome::Cmds(cmds)
}

fn is_tidy(info: &TurnInfo) -> bool {
    info.drafts
        .iter()
        .any(|d| d.particles.contains(&"away") || d.particles.contains(&"up"))
}

/// A turn with no command: needs ("I am thirsty") or bare object names.
fn need_only(info: &TurnInfo, scene: &Scene) -> Outcome {
    let mut strong: Vec<Need> = Vec::new();
    for (n, s) in &info.context_needs {
        if *s && n.parent().is_none() && !strong.contains(n) {
            strong.push(*n);
        }
    }
    // "I spilled my tea": the drink is what needs cleaning up.
    if strong.contains(&Need::Clean) {
        strong.retain(|n| !matches!(n, Need::Thirst | Need::Drink | Need::HotDrink));
    }
    if strong.contains(&Need::Flowers) {
        strong.retain(|n| *n != Need::Thirst);
    }
    let present: Vec<&'static str> = info
        .mentions
        .iter()
        .copied()
        .filter(|o| scene.has(o))
        .collect();
    if strong.is_empty() {
        if !present.is_empty() {
            let mut cmd = Cmd::new(Act::Handover);
            cmd.objects = present.clone();
            cmd.candidates = present;
            return Outcome::Cmds(vec![cmd]);
        }
        if let Some(o) = info.mentions.first() {
            return decline(format!(
                "There is no {o} in the scene, so I cannot do that. I can see: {}.",
                scene.list()
            ));
        }
        for (n, _) in &info.context_needs {
            if n.parent().is_none() && !strong.contains(n) {
                strong.push(*n);
            }
        }
    }
    if strong.is_empty() {
        if let Some(w) = info.unknown.first() {
            return decline(format!(
                "I do not know what to do with \"{w}\". I can see: {}. I can pick things up, put them somewhere or hand them to you.",
                scene.list()
            ));
        }
        return Outcome::Reply(ParserReply::Question(format!(
            "What would you like me to do? I can see: {}.",
            scene.list()
        )));
    }
    // group needs that compete for the same objects
    let cands = |n: Need| -> Vec<&'static str> {
        scene
            .objects
            .iter()
            .copied()
            .filter(|o| n.affinity(o) > 0.0)
            .collect()
    };
    let mut groups: Vec<(Vec<Need>, Vec<&'static str>)> = Vec::new();
    for n in strong {
        let c = cands(n);
        match groups
            .iter_mut()
            .find(|(_, gc)| gc.iter().any(|o| c.contains(o)))
        {
            Some(g) => {
                g.0.push(n);
                for o in c {
                    if !g.1.contains(&o) {
                        g.1.push(o);
                    }
                }
            }
            None => groups.push((vec![n], c)),
        }
    }
    let all = need_weights(&info.context_needs, info.food_mentioned);
    let mut cmds = Vec::new();
    for (needs, gc) in groups {
        if gc.is_empty() {
            return decline(format!(
                "I cannot see anything here for that (the user {}). I can see: {}.",
                needs[0].describe(),
                scene.list()
            ));
        }
        let weights: Vec<(Need, f32)> = all
            .iter()
            .copied()
            .filter(|(n, _)| {
                needs.contains(n)
                    || n.parent().is_some_and(|p| needs.contains(&p))
                    || cands(*n).iter().any(|o| gc.contains(o))
                        && !is_strong_elsewhere(*n, &needs, info)
            })
            .collect();
        let mut cmd = Cmd::new(Act::Handover);
        cmd.flexible = true;
        cmd.needs = needs.clone();
        let named: Vec<&'static str> = present.iter().copied().filter(|o| gc.contains(o)).collect();
        if let [one] = named.as_slice() {
            cmd.objects.push(one);
            cmd.candidates = gc.clone();
            cmds.push(cmd);
            continue;
        }
        match pick_one(&scene.objects, &weights, &info.context_mods) {
            Pick::One(o, ranked) => {
                cmd.objects.push(o);
                cmd.candidates = ranked;
            }
            Pick::Tie(t) => {
                cmd.candidates = t.clone();
                cmd.open = Some(t);
            }
            Pick::Nothing => {
                return decline(format!(
                    "I cannot see anything here for that (the user {}). I can see: {}.",
                    needs[0].describe(),
                    scene.list()
                ));
            }
        }
        cmds.push(cmd);
    }
    Outcome::Cmds(cmds)
}

/// Whether a strong need belongs to another group (so it does not leak in).
fn is_strong_elsewhere(n: Need, group: &[Need], info: &TurnInfo) -> bool {
    !group.contains(&n) && info.context_needs.iter().any(|(m, s)| *m == n && *s)
}

impl State {
    fn turn(&mut self, scene: &Scene, text: &str) -> ParserReply {
        if text.trim().is_empty() {
            return ParserReply::Decline(
                "The instruction is empty. Tell me what to pick up, where to put it, or what you need.".into(),
            );
        }
        let info = understand(text);
        if info.unsafe_verb.is_some() {
            self.pending = None;
            self.last = None;
            return self.finish(resolve(&info, scene, &[]), scene);
        }
        let has_cmds = info.drafts.iter().any(|d| !d.negated);
        let strong_need = info.context_needs.iter().any(|(_, s)| *s);
        let present: Vec<&'static str> = info
            .mentions
            .iter()
            .copied()
            .filter(|o| scene.has(o))
            .collect();

        if let Some(mut cmds) = self.pending.take() {
            let new_request =
                has_cmds || (strong_need && present.is_empty() && info.mods.is_empty());
            if !new_request {
                if info.cancel && present.is_empty() && info.mods.is_empty() {
                    return ParserReply::Decline("Understood, I will not do anything.".into());
                }
                let idx = cmds
                    .iter()
                    .position(|c| c.open.is_some() || c.dest_open)
                    .unwrap_or(0);
                let c = &mut cmds[idx];
                if let Some(cands) = c.open.clone() {
                    let picks: Vec<&'static str> = {
                        let inside: Vec<_> = present
                            .iter()
                            .copied()
                            .filter(|o| cands.contains(o))
                            .collect();
                        if inside.is_empty() {
                            present.clone()
                        } else {
                            inside
                        }
                    };
                    let pool = if cands.is_empty() {
                        scene.objects.clone()
                    } else {
                        cands.clone()
                    };
                    if !picks.is_empty() {
                        c.objects = if c.act == Act::Grasp {
                            vec![picks[0]]
                        } else {
                            picks
                        };
                        c.open = None;
                    } else if !info.mods.is_empty() {
                        match pick_one(&pool, &[], &info.mods) {
                            Pick::One(o, _) => {
                                c.objects = vec![o];
                                c.open = None;
                            }
                            Pick::Tie(t) => c.open = Some(t),
                            Pick::Nothing => {}
                        }
                    } else if (info.confirm || info.any_one) && !pool.is_empty() {
                        c.objects = vec![pool[0]];
                        c.open = None;
                    } else if let Some(o) = info.mentions.first() {
                        let q = format!(
                            "I cannot see a {o} here. Which one do you mean: {}?",
                            article_list(&pool)
                        );
                        self.pending = Some(cmds);
                        return ParserReply::Question(q);
                    }
                    if c.open.is_none() {
                        let objs = c.objects.clone();
                        c.candidates = pool;
                        if let Some(d) = &c.dest
                            && objs.iter().any(|o| Destination::object(*o) == *d)
                        {
                            let msg = "I cannot put something into itself.".to_string();
                            return ParserReply::Decline(msg);
                        }
                    }
                } else if c.dest_open
                    && let Some(d) = &info.dest
                {
                    match dest_of(d, scene) {
                        Ok(x) => {
                            c.dest = Some(x);
                            c.dest_open = false;
                        }
                        Err(m) => return ParserReply::Decline(m),
                    }
                }
                return self.finish(Outcome::Cmds(cmds), scene);
            }
        }

        if let Some(last) = self.last.clone() {
            let only_confirm = !has_cmds
                && present.is_empty()
                && info.mods.is_empty()
                && !strong_need
                && info.dest.is_none();
            if only_confirm && info.cancel && !info.confirm {
                self.last = None;
                return ParserReply::Decline("Understood, I cancelled the plan.".into());
            }
            if only_confirm && (info.confirm || info.contentless) {
                return self.finish(Outcome::Cmds(last), scene);
            }
            let refine = !has_cmds
                && (!present.is_empty() || !info.mods.is_empty() || info.dest.is_some())
                && (!strong_need || !present.is_empty());
            if refine {
                let mut cmds = last;
                return self.refine(&mut cmds, &info, &present, scene);
            }
        } else if !has_cmds && info.contentless && (info.confirm || info.cancel) {
            return ParserReply::Decline(
                "There is no plan to confirm yet. Tell me what you need.".into(),
            );
        }
        let referent: Vec<&'static str> = self
            .last
            .as_ref()
            .and_then(|l| l.iter().rev().find(|c| !c.objects.is_empty()))
            .map(|c| c.objects.clone())
            .unwrap_or_default();
        let out = resolve(&info, scene, &referent);
        self.finish(out, scene)
    }

    /// "The yellow one", "I mean the screwdriver", "no, into the bowl".
    fn refine(
        &mut self,
        cmds: &mut Vec<Cmd>,
        info: &TurnInfo,
        present: &[&'static str],
        scene: &Scene,
    ) -> ParserReply {
        let targets: Vec<&'static str> = present
            .iter()
            .copied()
            .filter(|o| {
                Some(DestWord::Obj(o)) != info.dest || present.len() == 1 && info.dest.is_none()
            })
            .collect();
        let idx = cmds
            .iter()
            .position(|c| c.flexible && targets.iter().any(|o| c.candidates.contains(o)))
            .or_else(|| cmds.iter().position(|c| c.flexible))
            .or_else(|| cmds.iter().rposition(|c| c.act != Act::Detect))
            .unwrap_or(0);
        let c = &mut cmds[idx];
        let only_the_destination =
            targets.len() == 1 && Some(DestWord::Obj(targets[0])) == info.dest;
        if !targets.is_empty() && !only_the_destination {
            c.objects = if c.act == Act::Grasp {
                vec![targets[0]]
            } else {
                targets
            };
            c.open = None;
        } else if !info.mods.is_empty() {
            let pool = if c.candidates.len() > 1 || c.objects.is_empty() {
                c.candidates.clone()
            } else {
                scene.objects.clone()
            };
            let pool = if pool.is_empty() {
                scene.objects.clone()
            } else {
                pool
            };
            let mut filtered = pool.clone();
            for tr in &info.mods.traits {
                filtered.retain(|o| kb::has_trait(o, tr));
            }
            if filtered.is_empty() && c.candidates.len() <= 1 {
                filtered = scene.objects.clone();
                for tr in &info.mods.traits {
                    filtered.retain(|o| kb::has_trait(o, tr));
                }
            }
            match pick_one(
                &filtered,
                &[],
                &Mods {
                    traits: Vec::new(),
                    ..info.mods.clone()
                },
            ) {
                Pick::One(o, _) => {
                    c.objects = vec![o];
                    c.open = None;
                }
                Pick::Tie(t) => {
                    c.objects.clear();
                    c.open = Some(t);
                }
                Pick::Nothing => {
                    return ParserReply::Question(format!(
                        "I cannot tell which one you mean. I can see: {}.",
                        scene.list()
                    ));
                }
            }
            c.attrs = info.mods.traits.iter().map(|s| s.to_string()).collect();
        } else if let Some(d) = &info.dest
            && let Some(pc) = cmds.iter_mut().rev().find(|c| c.act == Act::Place)
        {
            match dest_of(d, scene) {
                Ok(x) => pc.dest = Some(x),
                Err(m) => return ParserReply::Decline(m),
            }
        }
        self.finish(Outcome::Cmds(std::mem::take(cmds)), scene)
    }

    /// Asks about the first open slot, or builds and validates the plan.
    fn finish(&mut self, out: Outcome, scene: &Scene) -> ParserReply {
        let cmds = match out {
            Outcome::Reply(r) => {
                if matches!(r, ParserReply::Decline(_)) {
                    self.pending = None;
                    self.last = None;
                }
                return r;
            }
            Outcome::Cmds(c) => c,
        };
        if let Some(c) = cmds.iter().find(|c| c.open.is_some() || c.dest_open) {
            let q = question(c, scene);
            self.pending = Some(cmds);
            return ParserReply::Question(q);
        }
        let plan = build_plan(&cmds, scene);
        match plan.validate(&scene.names, scene.kind) {
            Ok(()) => {
                self.last = Some(cmds);
                self.pending = None;
                ParserReply::Plan(plan)
            }
            Err(e) => {
                self.last = None;
                ParserReply::Decline(format!("I could not make a safe plan for that: {e}"))
            }
        }
    }
}

fn question(c: &Cmd, scene: &Scene) -> String {
    if let Some(cands) = &c.open {
        let verb = match c.act {
            Act::Handover => "hand you",
            Act::Place => "put",
            Act::Grasp => "pick up",
            Act::Detect => "look for",
        };
        let where_ = match (&c.act, &c.dest) {
            (Act::Place, Some(d)) => match d {
                Destination::Object { object, .. } => format!(" into the {object}"),
                Destination::Place { place } => format!(" on the {}", place.as_str()),
            },
            _ => String::new(),
        };
        if cands.len() >= 2 && cands.len() < scene.objects.len().max(3) {
            let lead = if c.act == Act::Grasp
                && c.candidates.len() > 1
                && c.noun == "item"
                && c.needs.is_empty()
            {
                "I can hold one item at a time. "
            } else {
                ""
            };
            return format!(
                "{lead}Which one should I {verb}{where_}: {}?",
                article_list(cands)
            );
        }
        return format!(
            "Which object should I {verb}{where_}? I can see: {}.",
            scene.list()
        );
    }
    let what = article_list(&c.objects);
    format!("Where should I put {what}? (for example into a container, or on the table)")
}

fn part_for(c: &Cmd, o: &'static str) -> Option<String> {
    let info = catalog::object(o)?;
    if let Some(p) = c.part
        && info.has_part(p)
    {
        return Some(p.to_string());
    }
    let purpose = if c.act == Act::Handover {
        Purpose::HandOver
    } else {
        Purpose::Use
    };
    kb::grasp_part(o, purpose).map(str::to_string)
}

fn describe_dest(d: &Destination) -> String {
    match d {
        Destination::Object { object, .. } => {
            let prep = if object == "plate" { "on" } else { "into" };
            format!("{prep} the {object}")
        }
        Destination::Place {
            place: Place::Table,
        } => "on the table".into(),
        Destination::Place {
            place: Place::Cabinet,
        } => "on the cabinet shelf".into(),
        Destination::Place { place: Place::User } => "to the user".into(),
    }
}

/// Turns resolved commands into plan steps.
fn build_plan(cmds: &[Cmd], scene: &Scene) -> Plan {
    let mut steps: Vec<Step> = Vec::new();
    let mut phrases: Vec<String> = Vec::new();
    let mut held: Option<&'static str> = None;
    let push = |steps: &mut Vec<Step>,
                action: Action,
                target: Target,
                destination: Option<Destination>| {
        let n = steps.len() as u32 + 1;
        steps.push(Step {
            step: n,
            action,
            target,
            destination,
        });
    };
    for c in cmds {
        for &o in &c.objects {
            let part = part_for(c, o);
            let mut target = Target {
                object: o.to_string(),
                part: part.clone(),
                attributes: None,
            };
            if !c.attrs.is_empty() {
                target.attributes = Some(c.attrs.iter().take(8).cloned().collect());
            }
            if c.act == Act::Detect {
                push(&mut steps, Action::Detect, Target::object(o), None);
                phrases.push(format!("locate the {o}"));
                continue;
            }
            if held != Some(o) {
                if let Some(h) = held.take() {
                    // the gripper holds one item: set the first one down
                    let place = if scene.kind == Some(SceneKind::Cabinet) {
                        Place::Cabinet
                    } else {
                        Place::Table
                    };
                    push(
                        &mut steps,
                        Action::Place,
                        Target::object(h),
                        Some(Destination::Place { place }),
                    );
                    phrases.push(format!("set the {h} down"));
                }
                push(&mut steps, Action::Grasp, target.clone(), None);
            }
            held = Some(o);
            let by = part.map(|p| format!(" by its {p}")).unwrap_or_default();
            match c.act {
                Act::Grasp => {
                    phrases.push(format!("pick up the {o}{by}"));
                }
                Act::Place => {
                    let d = c.dest.clone().unwrap_or(Destination::Place {
                        place: Place::Table,
                    });
                    phrases.push(format!("put the {o} {}", describe_dest(&d)));
                    push(&mut steps, Action::Place, Target::object(o), Some(d));
                    held = None;
                }
                Act::Handover => {
                    let tool_end =
                        matches!(o, "hammer" | "screwdriver" | "fruit knife" | "scissors");
                    phrases.push(if tool_end {
                        format!(
                            "hand the {o} to the user, holding it{by} so the user gets the handle"
                        )
                    } else {
                        format!("hand the {o} to the user, holding it{by}")
                    });
                    push(
                        &mut steps,
                        Action::Handover,
                        Target::object(o),
                        Some(Destination::user()),
                    );
                    held = None;
                }
                Act::Detect => {}
            }
        }
    }
    let mut needs: Vec<Need> = Vec::new();
    for c in cmds {
        for n in &c.needs {
            if !needs.contains(n) && n.parent().is_none() {
                needs.push(*n);
            }
        }
    }
    let reason = if needs.is_empty() {
        "As asked".to_string()
    } else {
        let d: Vec<&str> = needs.iter().map(|n| n.describe()).collect();
        format!("The user {}", d.join(" and "))
    };
    let mut task = format!("{reason}: {}.", phrases.join(", then "));
    if task.chars().count() > langgrasp_core::plan::MAX_TASK_CHARS {
        task = task
            .chars()
            .take(langgrasp_core::plan::MAX_TASK_CHARS - 1)
            .collect::<String>()
            + ".";
    }
    Plan {
        version: PLAN_VERSION,
        task,
        steps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kcal_is_read_from_the_catalogue() {
        assert_eq!(kb::kcal_per_100g("banana"), Some(89.0));
        assert_eq!(kb::kcal_per_100g("carrot"), Some(41.0));
        assert_eq!(kb::kcal_per_100g("mug"), None);
    }

    #[test]
    fn every_object_but_pen_and_marker_has_a_valid_part_for_both_purposes() {
        for o in catalog::OBJECTS {
            for p in [Purpose::Use, Purpose::HandOver] {
                match kb::grasp_part(o.name, p) {
                    Some(part) => assert!(o.has_part(part), "{} {part}", o.name),
                    None => assert!(matches!(o.name, "pen" | "marker"), "{}", o.name),
                }
            }
        }
    }

    #[test]
    fn a_pen_is_held_by_either_part_even_when_it_is_for_writing() {
        let scene = SceneContext::from_objects(["pen", "marker", "mug"], None);
        for said in [
            "Pick up the pen.",
            "I need to sign this form.",
            "Put the marker into the mug.",
        ] {
            let reply = CommonsenseParser::new()
                .parse(&scene, &Dialogue::from_user(said))
                .unwrap();
            let plan = reply.plan().expect(said);
            let grasp = plan
                .steps
                .iter()
                .find(|s| s.action == Action::Grasp)
                .expect(said);
            assert!(
                matches!(grasp.target.object.as_str(), "pen" | "marker"),
                "{said}"
            );
            assert_eq!(grasp.target.part, None, "{said}");
        }
        // a part the user names is kept
        let reply = CommonsenseParser::new()
            .parse(&scene, &Dialogue::from_user("Pick up the pen by its cap."))
            .unwrap();
        let plan = reply.plan().unwrap();
        assert_eq!(plan.steps[0].target.part.as_deref(), Some("cap"));
    }

    #[test]
    fn typos_and_plurals_are_understood() {
        let s = lexer::analyse("pass me the scisors and two bananas and the screwdiver");
        let objs: Vec<_> = s[0].parts[0].iter().filter_map(|t| t.obj()).collect();
        assert_eq!(objs, ["scissors", "banana", "screwdriver"]);
        // known words are never "corrected"
        let s = lexer::analyse("take the plate and place it");
        let objs: Vec<_> = s[0].parts[0].iter().filter_map(|t| t.obj()).collect();
        assert_eq!(objs, ["plate"]);
    }
}
