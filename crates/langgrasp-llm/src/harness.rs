//! The evaluation harness of `spec/intent-benchmark.md`: runs any
//! [`IntentParser`] over a `.jsonl` file of cases and scores semantic
//! understanding (SU), structured output (SO), inference granularity (IG)
//! and clarification (CQ) per instruction level, as in the paper's Table 3.
//!
//! Scoring one case (the plan scored is the last plan the parser gave; a
//! missing plan, or one the plan validator rejects, scores 0 on SU, SO, IG):
//!
//! * Alignment. `strict`: an order-preserving alignment of the plan's
//!   non-`detect` steps with the expected steps, the one with the most
//!   correct fields (a dynamic program; for a plan of the expected length
//!   whose actions match it is the position-by-position alignment). `any`:
//!   the expected steps are cut into units (a `grasp` and the `place` or
//!   `handover` right after it, or a lone step) and so is the plan; each
//!   expected unit is matched to an unused plan unit whose first step has an
//!   acceptable object (the best-scoring one), then step by step inside it.
//! * `SU ∈ {0, 1}`: every expected step is aligned with a plan step of the
//!   same action, an acceptable object and (where expected) an acceptable
//!   destination, and no plan step is left unaligned. Parts do not count.
//! * `SO = correct fields / generated fields` over the plan's non-`detect`
//!   steps; the fields are `action`, `target.object`, `target.part` when not
//!   null and `destination` when present. A field is correct when it equals
//!   an acceptable value of the aligned expected step; a part where the
//!   expected step leaves the part open is correct when it is a part of
//!   the object (`objects.md`); fields of unaligned steps are wrong.
//! * `IG = expected steps whose aligned plan step names an acceptable part /
//!   expected steps that name a part`; `None` (left out of the average)
//!   for a case without expected parts.
//! * `CQ ∈ {0, 1}`: for a `clarify` case, whether the answer to the first
//!   turn was a question; otherwise, whether the answer to the last turn
//!   was not a question.
//!
//! Per level, each metric is the mean over its cases (IG over the cases
//! that have it) and `Overall = (SU + SO + IG) / 3` (`(SU + SO) / 2` for a
//! level without IG).

use langgrasp_core::catalog::{self, SceneKind};
use langgrasp_core::dialogue::{Dialogue, ParserReply, SceneContext};
use langgrasp_core::error::{Error, Result};
use langgrasp_core::intent::IntentParser;
use langgrasp_core::plan::{Action, Plan, Step};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// An instruction level of the paper's Table 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// One step, clear target.
    Simple,
    /// Implicit target, common sense needed.
    Ordinary,
    /// Several steps, targets not named one by one.
    Complex,
}

impl Level {
    /// The three levels in table order.
    pub const ALL: [Level; 3] = [Level::Simple, Level::Ordinary, Level::Complex];
    /// The lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Level::Simple => "simple",
            Level::Ordinary => "ordinary",
            Level::Complex => "complex",
        }
    }
}

/// The scene of a case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseScene {
    /// Table or cabinet.
    #[serde(default)]
    pub kind: Option<SceneKind>,
    /// Canonical object names.
    pub objects: Vec<String>,
}

impl CaseScene {
    /// The scene as a parser sees it.
    pub fn context(&self) -> SceneContext {
        SceneContext::from_objects(self.objects.iter().cloned(), self.kind)
    }
}

/// Whether the expected steps must come in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// In this order.
    Strict,
    /// Independent grasp/place pairs in any order.
    Any,
}

/// One expected step; every list holds the acceptable values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedStep {
    /// The action (never `detect`).
    pub action: Action,
    /// Acceptable objects.
    pub object: Vec<String>,
    /// Acceptable parts; absent: any part or none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<Vec<String>>,
    /// Acceptable destinations (object names or `table`, `cabinet`, `user`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub destination: Option<Vec<String>>,
}

/// What a case expects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expected {
    /// Step order rule.
    pub order: Order,
    /// The steps, `detect` left out.
    pub steps: Vec<ExpectedStep>,
    /// Whether the first turn should get a clarifying question.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub clarify: bool,
}

/// One benchmark case (one line of the `.jsonl` file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchCase {
    /// Unique id.
    pub id: String,
    /// Instruction level.
    pub level: Level,
    /// The scene.
    pub scene: CaseScene,
    /// The user's turns.
    pub dialogue: Vec<String>,
    /// The expected plan.
    pub expected: Expected,
}

/// Parses a `.jsonl` text of cases (blank lines and lines starting with
/// `#` or `//` are skipped). Errors name the line.
pub fn parse_cases(text: &str) -> Result<Vec<BenchCase>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') || l.starts_with("//") {
            continue;
        }
        let c: BenchCase = serde_json::from_str(l).map_err(|e| Error::Json {
            what: format!("benchmark case on line {}", i + 1),
            reason: e.to_string(),
        })?;
        if c.dialogue.is_empty() {
            return Err(Error::invalid(
                format!("benchmark case '{}' (line {})", c.id, i + 1),
                "the dialogue has no user turn",
            ));
        }
        out.push(c);
    }
    Ok(out)
}

/// Reads a `.jsonl` file of cases.
pub fn load_cases(path: impl AsRef<Path>) -> Result<Vec<BenchCase>> {
    let p = path.as_ref();
    let text = std::fs::read_to_string(p).map_err(|source| Error::Io {
        path: p.display().to_string(),
        source,
    })?;
    parse_cases(&text)
}

/// What the parser answered to one user turn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "text", rename_all = "lowercase")]
pub enum ReplyRecord {
    /// A clarifying question.
    Question(String),
    /// A plan, as JSON.
    Plan(String),
    /// A decline message.
    Decline(String),
    /// The parser returned an error (the dialogue stops there).
    Error(String),
}

impl ReplyRecord {
    fn of(r: &ParserReply) -> Self {
        match r {
            ParserReply::Question(q) => ReplyRecord::Question(q.clone()),
            ParserReply::Plan(p) => ReplyRecord::Plan(p.to_json()),
            ParserReply::Decline(m) => ReplyRecord::Decline(m.clone()),
            other => ReplyRecord::Decline(other.to_text()),
        }
    }
    fn is_question(&self) -> bool {
        matches!(self, ReplyRecord::Question(_))
    }
}

/// Runs the dialogue of a case: the parser answers after each user turn.
/// Returns the replies and the last plan.
pub fn run_dialogue(
    parser: &dyn IntentParser,
    case: &BenchCase,
) -> (Vec<ReplyRecord>, Option<Plan>) {
    let scene = case.scene.context();
    let mut dialogue = Dialogue::new();
    let mut replies = Vec::new();
    let mut last_plan = None;
    for turn in &case.dialogue {
        dialogue.push_user(turn.clone());
        match parser.parse(&scene, &dialogue) {
            Ok(reply) => {
                replies.push(ReplyRecord::of(&reply));
                if let ParserReply::Plan(p) = &reply {
                    last_plan = Some(p.clone());
                }
                dialogue.push_reply(&reply);
            }
            Err(e) => {
                replies.push(ReplyRecord::Error(e.to_string()));
                break;
            }
        }
    }
    (replies, last_plan)
}

/// The plan-level scores of one case.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanScore {
    /// Semantic understanding, 0 or 1.
    pub su: f64,
    /// Structured output, a fraction.
    pub so: f64,
    /// Inference granularity, a fraction; `None` without expected parts.
    pub ig: Option<f64>,
    /// Why points were lost (empty for a perfect plan).
    pub why: Vec<String>,
}

fn has_expected_part(case: &BenchCase) -> bool {
    case.expected
        .steps
        .iter()
        .any(|s| s.part.as_ref().is_some_and(|p| !p.is_empty()))
}

fn describe(s: &Step) -> String {
    let mut t = format!("{} {}", s.action, s.target.object);
    if let Some(p) = &s.target.part {
        let _ = write!(t, " ({p})");
    }
    if let Some(d) = &s.destination {
        let _ = write!(t, " -> {}", d.name());
    }
    t
}

fn describe_expected(e: &ExpectedStep) -> String {
    let mut t = format!("{} {}", e.action, e.object.join("|"));
    if let Some(p) = &e.part {
        let _ = write!(t, " ({})", p.join("|"));
    }
    if let Some(d) = &e.destination {
        let _ = write!(t, " -> {}", d.join("|"));
    }
    t
}

/// Field-by-field comparison of a plan step with an expected step.
#[derive(Debug, Clone, Copy, Default)]
struct Fields {
    correct: u32,
    total: u32,
    action: bool,
    object: bool,
    destination: bool,
}

fn compare(p: &Step, e: &ExpectedStep) -> Fields {
    let mut f = Fields {
        total: 2,
        ..Fields::default()
    };
    f.action = p.action == e.action;
    f.object = e.object.contains(&p.target.object);
    f.correct += u32::from(f.action) + u32::from(f.object);
    if let Some(part) = &p.target.part {
        f.total += 1;
        let ok = match &e.part {
            Some(list) => list.contains(part),
            None => catalog::object(&p.target.object).is_some_and(|o| o.has_part(part)),
        };
        f.correct += u32::from(ok);
    }
    match (&p.destination, &e.destination) {
        (Some(d), Some(list)) => {
            f.total += 1;
            f.destination = list.iter().any(|x| x == d.name());
            f.correct += u32::from(f.destination);
        }
        (Some(_), None) => f.total += 1,
        (None, Some(_)) => f.destination = false,
        (None, None) => f.destination = true,
    }
    f
}

fn unit_starts(actions: &[(Action, &str)]) -> Vec<(usize, usize)> {
    // (start, len) units: a grasp and the place/handover of the same object
    // right after it, or a lone step.
    let mut units = Vec::new();
    let mut i = 0;
    while i < actions.len() {
        let (a, o) = actions[i];
        if a == Action::Grasp
            && let Some(&(b, o2)) = actions.get(i + 1)
            && matches!(b, Action::Place | Action::Handover)
            && o == o2
        {
            units.push((i, 2));
            i += 2;
        } else {
            units.push((i, 1));
            i += 1;
        }
    }
    units
}

/// Aligns plan steps with expected steps: `result[e] = Some(p)`.
fn align(steps: &[&Step], exp: &[ExpectedStep], order: Order) -> Vec<Option<usize>> {
    let (n, m) = (exp.len(), steps.len());
    let score = |e: usize, p: usize| compare(steps[p], &exp[e]).correct as i64;
    match order {
        Order::Strict => {
            // best[e][p]: most correct fields aligning exp[e..] with steps[p..]
            let mut best = vec![vec![0i64; m + 1]; n + 1];
            for e in (0..n).rev() {
                for p in (0..m).rev() {
                    let diag = best[e + 1][p + 1] + score(e, p);
                    best[e][p] = diag.max(best[e + 1][p]).max(best[e][p + 1]);
                }
            }
            let mut out = vec![None; n];
            let (mut e, mut p) = (0, 0);
            while e < n && p < m {
                let diag = best[e + 1][p + 1] + score(e, p);
                if diag >= best[e + 1][p] && diag >= best[e][p + 1] {
                    out[e] = Some(p);
                    e += 1;
                    p += 1;
                } else if best[e + 1][p] >= best[e][p + 1] {
                    e += 1;
                } else {
                    p += 1;
                }
            }
            out
        }
        Order::Any => {
            // expected pairs: a grasp followed by a place/handover whose
            // acceptable objects overlap
            let mut eu = Vec::new();
            let mut i = 0;
            while i < n {
                if exp[i].action == Action::Grasp
                    && exp.get(i + 1).is_some_and(|x| {
                        matches!(x.action, Action::Place | Action::Handover)
                            && x.object.iter().any(|o| exp[i].object.contains(o))
                    })
                {
                    eu.push((i, 2));
                    i += 2;
                } else {
                    eu.push((i, 1));
                    i += 1;
                }
            }
            let pa: Vec<(Action, &str)> = steps
                .iter()
                .map(|s| (s.action, s.target.object.as_str()))
                .collect();
            let pu = unit_starts(&pa);
            let mut used = vec![false; pu.len()];
            let mut out = vec![None; n];
            for &(es, el) in &eu {
                let mut pick: Option<(usize, i64)> = None;
                for (k, &(ps, pl)) in pu.iter().enumerate() {
                    if used[k] || !exp[es].object.contains(&steps[ps].target.object) {
                        continue;
                    }
                    let s: i64 = (0..el.min(pl)).map(|j| score(es + j, ps + j)).sum();
                    if pick.is_none_or(|(_, b)| s > b) {
                        pick = Some((k, s));
                    }
                }
                if let Some((k, _)) = pick {
                    used[k] = true;
                    let (ps, pl) = pu[k];
                    for j in 0..el.min(pl) {
                        out[es + j] = Some(ps + j);
                    }
                }
            }
            out
        }
    }
}

/// Scores a plan (already known to be the last one the parser gave)
/// against a case. `None` scores 0.
pub fn score_plan(case: &BenchCase, plan: Option<&Plan>) -> PlanScore {
    let ig_zero = has_expected_part(case).then_some(0.0);
    let Some(plan) = plan else {
        return PlanScore {
            su: 0.0,
            so: 0.0,
            ig: ig_zero,
            why: vec!["no plan".into()],
        };
    };
    if let Err(e) = plan.validate(&case.scene.objects, case.scene.kind) {
        return PlanScore {
            su: 0.0,
            so: 0.0,
            ig: ig_zero,
            why: vec![format!("plan rejected by the validator: {e}")],
        };
    }
    let steps: Vec<&Step> = plan.action_steps().collect();
    let exp = &case.expected.steps;
    let al = align(&steps, exp, case.expected.order);
    let mut why = Vec::new();
    let mut aligned_plan = vec![None; steps.len()];
    for (e, p) in al.iter().enumerate() {
        if let Some(p) = p {
            aligned_plan[*p] = Some(e);
        }
    }
    // SU
    let mut su = true;
    for (e, p) in al.iter().enumerate() {
        match p {
            None => {
                su = false;
                why.push(format!(
                    "expected step {} ({}) is missing",
                    e + 1,
                    describe_expected(&exp[e])
                ));
            }
            Some(p) => {
                let f = compare(steps[*p], &exp[e]);
                if !f.action || !f.object || !f.destination {
                    su = false;
                    why.push(format!(
                        "plan step {} is `{}`, expected `{}`",
                        p + 1,
                        describe(steps[*p]),
                        describe_expected(&exp[e])
                    ));
                }
            }
        }
    }
    for (p, e) in aligned_plan.iter().enumerate() {
        if e.is_none() {
            su = false;
            why.push(format!(
                "extra plan step {} (`{}`)",
                p + 1,
                describe(steps[p])
            ));
        }
    }
    // SO
    let (mut correct, mut total) = (0u32, 0u32);
    for (p, e) in aligned_plan.iter().enumerate() {
        match e {
            Some(e) => {
                let f = compare(steps[p], &exp[*e]);
                correct += f.correct;
                total += f.total;
            }
            None => {
                let s = steps[p];
                total +=
                    2 + u32::from(s.target.part.is_some()) + u32::from(s.destination.is_some());
            }
        }
    }
    let so = if total == 0 {
        0.0
    } else {
        f64::from(correct) / f64::from(total)
    };
    // IG
    let mut ig_n = 0u32;
    let mut ig_ok = 0u32;
    for (e, es) in exp.iter().enumerate() {
        let Some(parts) = es.part.as_ref().filter(|p| !p.is_empty()) else {
            continue;
        };
        ig_n += 1;
        let got = al[e].and_then(|p| steps[p].target.part.clone());
        match got {
            Some(g) if parts.contains(&g) => ig_ok += 1,
            other => why.push(format!(
                "expected step {} ({}): part {}, expected one of [{}]",
                e + 1,
                describe_expected(es),
                other.map_or("missing".to_string(), |g| format!("'{g}'")),
                parts.join(", ")
            )),
        }
    }
    let ig = (ig_n > 0).then(|| f64::from(ig_ok) / f64::from(ig_n));
    PlanScore {
        su: if su { 1.0 } else { 0.0 },
        so,
        ig,
        why,
    }
}

/// Scores a plan given as JSON text (as an LLM wrote it): text that is not
/// a plan scores 0.
pub fn score_plan_text(case: &BenchCase, text: &str) -> PlanScore {
    match Plan::from_json(text) {
        Ok(p) => score_plan(case, Some(&p)),
        Err(e) => PlanScore {
            su: 0.0,
            so: 0.0,
            ig: has_expected_part(case).then_some(0.0),
            why: vec![format!("not a plan: {e}")],
        },
    }
}

/// CQ for a case from the parser's replies.
pub fn score_cq(case: &BenchCase, replies: &[ReplyRecord]) -> f64 {
    let ok = if case.expected.clarify {
        replies.first().is_some_and(ReplyRecord::is_question)
    } else {
        // the answer to the last turn (a dialogue cut short by an error
        // never got one, which is not a question)
        replies.len() < case.dialogue.len() || !replies.last().is_some_and(ReplyRecord::is_question)
    };
    if ok { 1.0 } else { 0.0 }
}

/// The result of one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// Case id.
    pub id: String,
    /// Level.
    pub level: Level,
    /// Whether the case expects a clarifying question.
    pub clarify: bool,
    /// Semantic understanding.
    pub su: f64,
    /// Structured output.
    pub so: f64,
    /// Inference granularity (`null` without expected parts).
    pub ig: Option<f64>,
    /// Clarification.
    pub cq: f64,
    /// The scored plan.
    pub plan: Option<Plan>,
    /// Why points were lost; `null` for a perfect case.
    pub why: Option<String>,
    /// Every reply, in order.
    pub replies: Vec<ReplyRecord>,
}

/// Runs and scores one case.
pub fn evaluate_case(parser: &dyn IntentParser, case: &BenchCase) -> CaseResult {
    let (replies, plan) = run_dialogue(parser, case);
    let s = score_plan(case, plan.as_ref());
    let cq = score_cq(case, &replies);
    let mut why = s.why;
    if cq < 1.0 {
        why.push(if case.expected.clarify {
            "the first turn should have been answered with a question".into()
        } else {
            "asked a question after the last turn".into()
        });
    }
    if let Some(ReplyRecord::Error(e)) = replies.last() {
        why.push(format!("parser error: {e}"));
    }
    CaseResult {
        id: case.id.clone(),
        level: case.level,
        clarify: case.expected.clarify,
        su: s.su,
        so: s.so,
        ig: s.ig,
        cq,
        plan,
        why: (!why.is_empty()).then(|| why.join("; ")),
        replies,
    }
}

/// The averages of one level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelSummary {
    /// Number of cases.
    pub cases: usize,
    /// Mean SU.
    pub su: f64,
    /// Mean SO.
    pub so: f64,
    /// Mean IG over the cases with expected parts (`null` if none).
    pub ig: Option<f64>,
    /// `(SU + SO + IG) / 3`, or `(SU + SO) / 2` without IG.
    pub overall: f64,
    /// Mean CQ over all cases of the level.
    pub cq: f64,
    /// Mean CQ over the level's clarify cases (`null` if none).
    pub cq_clarify: Option<f64>,
    /// Mean CQ over the level's other cases (`null` if none).
    pub cq_other: Option<f64>,
}

fn mean(v: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (s, n) = v
        .into_iter()
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

impl LevelSummary {
    /// Averages the results (all of one level).
    pub fn of(results: &[&CaseResult]) -> Self {
        let su = mean(results.iter().map(|r| r.su)).unwrap_or(0.0);
        let so = mean(results.iter().map(|r| r.so)).unwrap_or(0.0);
        let ig = mean(results.iter().filter_map(|r| r.ig));
        let overall = match ig {
            Some(ig) => (su + so + ig) / 3.0,
            None => (su + so) / 2.0,
        };
        LevelSummary {
            cases: results.len(),
            su,
            so,
            ig,
            overall,
            cq: mean(results.iter().map(|r| r.cq)).unwrap_or(0.0),
            cq_clarify: mean(results.iter().filter(|r| r.clarify).map(|r| r.cq)),
            cq_other: mean(results.iter().filter(|r| !r.clarify).map(|r| r.cq)),
        }
    }
}

/// The paper's Table 3 (method, level, SU, SO, IG, Overall), in percent.
pub const PAPER_TABLE3: [(&str, Level, u32, u32, u32, u32); 6] = [
    ("prompting GPT-4o (paper)", Level::Simple, 100, 50, 40, 63),
    ("prompting GPT-4o (paper)", Level::Ordinary, 90, 20, 30, 47),
    ("prompting GPT-4o (paper)", Level::Complex, 85, 0, 25, 37),
    ("fine-tuned GPT-4o (paper)", Level::Simple, 100, 100, 80, 93),
    (
        "fine-tuned GPT-4o (paper)",
        Level::Ordinary,
        100,
        100,
        75,
        92,
    ),
    ("fine-tuned GPT-4o (paper)", Level::Complex, 95, 90, 60, 80),
];

/// A whole evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The parser's name.
    pub parser: String,
    /// Per level, in table order (levels without cases are left out).
    pub levels: Vec<(Level, LevelSummary)>,
    /// Every case, in file order.
    pub cases: Vec<CaseResult>,
}

impl Report {
    /// Builds the report from case results.
    pub fn from_results(parser: impl Into<String>, cases: Vec<CaseResult>) -> Self {
        let levels = Level::ALL
            .iter()
            .filter_map(|l| {
                let rs: Vec<&CaseResult> = cases.iter().filter(|c| c.level == *l).collect();
                (!rs.is_empty()).then(|| (*l, LevelSummary::of(&rs)))
            })
            .collect();
        Report {
            parser: parser.into(),
            levels,
            cases,
        }
    }

    /// The summary of one level.
    pub fn level(&self, l: Level) -> Option<&LevelSummary> {
        self.levels.iter().find(|(x, _)| *x == l).map(|(_, s)| s)
    }

    /// Mean CQ over all clarify cases and over all other cases.
    pub fn cq_split(&self) -> (Option<f64>, Option<f64>) {
        (
            mean(self.cases.iter().filter(|c| c.clarify).map(|c| c.cq)),
            mean(self.cases.iter().filter(|c| !c.clarify).map(|c| c.cq)),
        )
    }

    /// The JSON of `langgrasp eval intent --json`: `{"parser", "levels":
    /// {"simple": {"cases", "su", "so", "ig", "overall", "cq", ...}, ...},
    /// "cq": {"clarify", "other"}, "cases": [{"id", "su", "so", "ig", "cq",
    /// "plan", "why", ...}]}`, fractions in 0..1.
    pub fn to_json(&self) -> serde_json::Value {
        let mut levels = serde_json::Map::new();
        for (l, s) in &self.levels {
            levels.insert(
                l.as_str().into(),
                serde_json::to_value(s).unwrap_or(serde_json::Value::Null),
            );
        }
        let (c, o) = self.cq_split();
        serde_json::json!({
            "parser": self.parser,
            "levels": levels,
            "cq": {"clarify": c, "other": o},
            "cases": serde_json::to_value(&self.cases).unwrap_or(serde_json::Value::Null),
        })
    }

    /// Writes [`Report::to_json`] to a file (pretty-printed).
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<()> {
        let p = path.as_ref();
        let text = serde_json::to_string_pretty(&self.to_json()).map_err(|e| Error::Json {
            what: "report".into(),
            reason: e.to_string(),
        })?;
        std::fs::write(p, text + "\n").map_err(|source| Error::Io {
            path: p.display().to_string(),
            source,
        })
    }

    /// The paper's Table 3 layout, the paper's rows first and this
    /// parser's rows beside them, then CQ and the misses.
    pub fn table(&self) -> String {
        let pct = |x: f64| format!("{:.0}%", x * 100.0);
        let mut s = String::new();
        let _ = writeln!(
            s,
            "| method | level | cases | SU | SO | IG | Overall | CQ |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        for l in Level::ALL {
            for (m, pl, su, so, ig, ov) in PAPER_TABLE3 {
                if pl == l {
                    let _ = writeln!(
                        s,
                        "| {m} | {} | - | {su}% | {so}% | {ig}% | {ov}% | - |",
                        l.as_str()
                    );
                }
            }
            if let Some(r) = self.level(l) {
                let _ = writeln!(
                    s,
                    "| {} (ours) | {} | {} | {} | {} | {} | {} | {} |",
                    self.parser,
                    l.as_str(),
                    r.cases,
                    pct(r.su),
                    pct(r.so),
                    r.ig.map_or("-".into(), pct),
                    pct(r.overall),
                    pct(r.cq)
                );
            }
        }
        let (c, o) = self.cq_split();
        let _ = writeln!(
            s,
            "\nCQ: clarify cases {}, other cases {}",
            c.map_or("-".into(), pct),
            o.map_or("-".into(), pct)
        );
        let misses: Vec<&CaseResult> = self.cases.iter().filter(|c| c.why.is_some()).collect();
        if !misses.is_empty() {
            let _ = writeln!(s, "\nMisses:");
            for m in misses {
                let _ = writeln!(s, "- {}: {}", m.id, m.why.as_deref().unwrap_or(""));
            }
        }
        s
    }
}

/// Runs and scores every case.
pub fn evaluate(parser: &dyn IntentParser, cases: &[BenchCase]) -> Report {
    let results = cases.iter().map(|c| evaluate_case(parser, c)).collect();
    Report::from_results(parser.name(), results)
}
