//! [`JsonLinesArm`]: an [`ArmBackend`] that drives any real robot through a
//! small JSON-lines protocol, spoken with a driver program started as a
//! child process (its stdin/stdout) or over TCP ([`Transport`]; an
//! in-process driver function, [`InMemoryDriver`], serves tests and fuzzing).
//!
//! The driver is the only robot-specific code a user writes: a loop that
//! reads one JSON request per line, moves the robot, and writes one JSON
//! reply per line. `examples/arm_driver.py` is a complete reference driver
//! (Python standard library only) that simulates the arm and logs what it
//! is sent; `docs/arm-protocol.md` is this protocol for driver authors.
//!
//! # Protocol (version 1)
//!
//! UTF-8, one JSON object per line, `\n`-terminated, at most 64 KiB per
//! line. The client (this bridge) sends **requests**; the driver answers
//! each with exactly one **reply** carrying the request's `id`.
//!
//! Every request has `id` (a positive integer, increasing), `op` and
//! `timeout_ms` (how long the client waits; the driver should give up and
//! answer `ok: false` before that). Every reply has `id` and `ok`; a failed
//! reply has `error`:
//!
//! ```json
//! {"id": 4, "ok": false, "error": {"kind": "collision", "with": "table", "message": "force spike"}}
//! ```
//!
//! where `kind` is one of the [`ArmFailure`] keys (`collision` + `with`,
//! `missed-target`, `wrong-part` + `got`, `slipped`, `nothing-held`,
//! `unreachable` + `reason`, `driver` + `reason`) and `message` is optional
//! free text. Unknown reply fields are ignored; blank lines are ignored.
//!
//! A pose is `{"position_m": [x, y, z], "quaternion_xyzw": [x, y, z, w]}`:
//! the gripper pose in the robot **base** frame (`z` up), in the grasp-frame
//! convention of [`crate::grasp`] (`z` = approach axis, `x` = closing axis,
//! origin = grasp centre).
//!
//! | `op` | request fields | reply fields (when `ok`) |
//! |---|---|---|
//! | `hello` | `protocol` (1), `client` (text), `workspace` (the client's [`Workspace`]) | `protocol` (1), `driver` (text), `workspace` (the driver's [`Workspace`]), `max_width_m` (optional) |
//! | `move` | `pose`, `speed_m_s` | `pose` (optional: the pose reached) |
//! | `open` | `width_m` (optional; absent = fully open), `wait_for_user` (bool: a handover, release when the user pulls) | `width_m` (optional) |
//! | `close` | `force_n`, `width_m` (the expected object width, a hint) | `width_m` (measured), `force_n` (optional, measured), `contact` (optional bool) |
//! | `stop` | — | — |
//!
//! A [`Workspace`] is the JSON object `{"min_m", "max_m", "table_height_m",
//! "min_height_above_table_m", "max_speed_m_s", "max_force_n"}`.
//!
//! ## Session
//!
//! 1. `hello` first. The bridge then works in the **intersection** of the
//!    two workspaces (the smaller box, the higher table and clearance, the
//!    lower speed and force); [`ArmBackend::workspace`] returns it. An empty
//!    intersection is [`Error::Safety`] ([`SafetyViolation::BadWorkspace`]).
//! 2. Each [`ArmCommand`] becomes a sequence of primitive requests, sent one
//!    at a time, each after the previous one's `ok` reply:
//!    - `Grasp`: `open` (grasp width + [`JsonLinesArmConfig::open_margin_m`]),
//!      `move` to the pre-grasp (the grasp pose backed off
//!      [`JsonLinesArmConfig::approach_offset_m`] along the approach axis),
//!      `move` to the grasp, `close` (the motion's force), `move` straight up
//!      by `lift_m`;
//!    - `Place`: `move` to the pre-place (backed off along the approach
//!      axis), `move` to the place pose, `open`, `move` back to the pre-place;
//!    - `Handover`: `move` to the handover pose, `open` with
//!      `wait_for_user: true` ([`JsonLinesArmConfig::handover_timeout`]),
//!      `move` back along the approach axis;
//!    - `Open`: `open`; `Stop`: `stop`.
//! 3. A `stop` may arrive at any time, also while another request is in
//!    flight (from [`ArmBackend::stop`] on another thread): a driver should
//!    abort the current motion, answer the aborted request with `ok: false`
//!    (`unreachable`, reason `stopped`), then answer the `stop`. Replies are
//!    matched to requests by `id`.
//! 4. The driver may end the session at any time by closing its output (a
//!    child driver also sees its stdin closed when the bridge is dropped).
//!
//! # Safety and failures
//!
//! Before anything of a command is sent, the bridge checks the command
//! with [`Workspace::check_command`] against the effective workspace, and
//! every pose of its sequence (pre-grasp, lift, retreat) with
//! [`Workspace::check_pose`]; widths above the driver's `max_width_m` are
//! refused. Feedback is checked too: a `close` that reports a force above
//! the limit (by more than 10 % + 0.5 N), a width that is not finite or
//! above the gripper's, or a `move` that reports a pose more than
//! [`JsonLinesArmConfig::position_tolerance_m`] /
//! [`JsonLinesArmConfig::rotation_tolerance_deg`] from the commanded one
//! is a protocol error.
//!
//! | what happens | error | stop sent | latched |
//! |---|---|---|---|
//! | a pose outside the workspace, speed / force / width over the limits | [`Error::Safety`] | yes | yes (default, [`JsonLinesArmConfig::latch_on_refusal`]) |
//! | place / handover with nothing held | [`Error::ArmFailed`] `nothing-held` | no (nothing moved) | no |
//! | the driver answers `ok: false` | [`Error::ArmFailed`] with the driver's [`ArmFailure`] | yes | for `collision` and `driver` |
//! | `close` senses nothing (`contact: false`, or narrower than [`JsonLinesArmConfig::empty_width_m`]) | [`Error::ArmFailed`] `missed-target` | yes | no |
//! | no reply in time | [`JsonLinesError::Timeout`] | yes | yes |
//! | the driver exits / closes the connection | [`JsonLinesError::Exited`] (exit status and the last stderr lines) | — | yes |
//! | a reply that is not JSON, has no integer `id`, or is over 64 KiB | [`JsonLinesError::Malformed`] | yes | yes |
//! | a reply whose `id` matches no request in flight | [`JsonLinesError::WrongId`] | yes | yes |
//! | valid JSON with the wrong content (fields, version, feedback over the limits) | [`JsonLinesError::Protocol`] | yes | yes |
//! | a command while latched | [`JsonLinesError::Latched`] | no | stays |
//!
//! The [`JsonLinesError`]s reach callers as [`Error::Backend`] with
//! component `jsonlines-arm`: get them back with
//! [`Error::downcast_backend`], or count them as [`ArmFailure::Driver`]
//! with [`JsonLinesError::to_arm_failure`]. After a failure the rest of
//! the command's sequence is never sent. When **latched** the bridge sends
//! nothing but `stop` (from [`ArmBackend::stop`] or [`ArmCommand::Stop`])
//! until [`JsonLinesArm::reset`], which closes the link, starts (or
//! reconnects to) the driver again and repeats the `hello`.

use crate::arm::{ArmBackend, ArmCommand, ArmFailure, ArmReport, SafetyViolation, Workspace};
use crate::error::{Error, Result};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use std::collections::{HashMap, VecDeque};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Mutex, MutexGuard, RwLock};
use std::time::{Duration, Instant};

/// The protocol version this bridge speaks.
pub const PROTOCOL_VERSION: u64 = 1;

/// The longest reply line accepted, bytes.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// How many lines of the driver's stderr are kept for error messages.
const STDERR_TAIL_LINES: usize = 20;

/// How the bridge reaches the driver.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Transport {
    /// Start `program` with `args`; requests go to its stdin, replies come
    /// from its stdout; its stderr is kept (last lines) for error messages.
    Command {
        /// The program (looked up in `PATH` when it has no `/`).
        program: String,
        /// Its arguments.
        args: Vec<String>,
    },
    /// Connect to a driver listening on `addr` (`host:port`).
    Tcp {
        /// The address.
        addr: String,
    },
    /// A driver running in this process ([`InMemoryDriver`]): for tests,
    /// fuzzing and simulations. Its replies go through the same line
    /// framing, id matching, parsing and checks as a child's or a socket's.
    InMemory(InMemoryDriver),
}

/// A driver that is a function in this process (see
/// [`Transport::InMemory`]).
///
/// The bridge calls the function with `Some(line)` for each request it
/// sends (the JSON line without its `\n`); the function returns the bytes
/// the driver writes back (any number of `\n`-terminated lines, or a part
/// of one), or `None` to hang up (end of stream). Before the request's send
/// returns, those bytes are split into lines and routed exactly as the
/// reader thread of a child or TCP driver routes them. While the request is
/// still unanswered (blank lines, a partial line, a stale id ignored after
/// a fault) the function is called again with `None` ("anything more?");
/// returning `Some` of no bytes means silence, and the request then waits
/// for its timeout like one sent to a real driver that does not answer.
/// After a hang-up the link is closed ([`JsonLinesError::Exited`]); a
/// [`JsonLinesArm::reset`] starts a new session with the same function.
#[derive(Clone)]
pub struct InMemoryDriver(Arc<Mutex<DriverFn>>);

type DriverFn = Box<dyn FnMut(Option<&[u8]>) -> Option<Vec<u8>> + Send>;

impl InMemoryDriver {
    /// Wraps a driver function (see the type's docs for the contract).
    pub fn new(f: impl FnMut(Option<&[u8]>) -> Option<Vec<u8>> + Send + 'static) -> Self {
        InMemoryDriver(Arc::new(Mutex::new(Box::new(f))))
    }
}

impl std::fmt::Debug for InMemoryDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "InMemoryDriver({:p})", Arc::as_ptr(&self.0))
    }
}

/// Two drivers are equal when they are the same function (clones of one
/// [`InMemoryDriver`]).
impl PartialEq for InMemoryDriver {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl Eq for InMemoryDriver {}

impl std::fmt::Display for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Transport::Command { program, args } => {
                write!(f, "{program}")?;
                for a in args {
                    write!(f, " {a}")?;
                }
                Ok(())
            }
            Transport::Tcp { addr } => write!(f, "tcp://{addr}"),
            Transport::InMemory(_) => write!(f, "in-memory driver"),
        }
    }
}

/// Settings of a [`JsonLinesArm`].
#[derive(Debug, Clone, PartialEq)]
pub struct JsonLinesArmConfig {
    /// How to reach the driver.
    pub transport: Transport,
    /// The client's workspace and limits (sent in `hello`, intersected with
    /// the driver's).
    pub workspace: Workspace,
    /// Limit for starting / connecting and for the `hello` reply. Default 5 s.
    pub connect_timeout: Duration,
    /// `timeout_ms` of each `move`. Default 30 s.
    pub move_timeout: Duration,
    /// `timeout_ms` of `open` and `close`. Default 10 s.
    pub gripper_timeout: Duration,
    /// `timeout_ms` of the handover `open` (waits for the user). Default 60 s.
    pub handover_timeout: Duration,
    /// `timeout_ms` of `stop`. Default 2 s.
    pub stop_timeout: Duration,
    /// Extra wait beyond `timeout_ms` for the reply to arrive, so that a
    /// driver that gives up on time is heard. Default 0.5 s.
    pub reply_grace: Duration,
    /// Pre-grasp / retreat distance along the approach axis, metres. Default 0.10.
    pub approach_offset_m: f32,
    /// Opening beyond the grasp width before the approach, metres. Default 0.01.
    pub open_margin_m: f32,
    /// A `close` narrower than this holds nothing, metres. Default 0.002.
    pub empty_width_m: f32,
    /// Largest allowed distance of a reported reached pose from the
    /// commanded one, metres. Default 0.005.
    pub position_tolerance_m: f32,
    /// Largest allowed angle of a reported reached pose from the commanded
    /// one, degrees. Default 2.
    pub rotation_tolerance_deg: f32,
    /// Whether a command refused by the safety layer latches the bridge.
    /// Default `true`; use [`JsonLinesArm::check`] to filter candidates
    /// without latching.
    pub latch_on_refusal: bool,
}

impl JsonLinesArmConfig {
    /// Defaults for a transport.
    pub fn new(transport: Transport) -> Self {
        JsonLinesArmConfig {
            transport,
            workspace: Workspace::default(),
            connect_timeout: Duration::from_secs(5),
            move_timeout: Duration::from_secs(30),
            gripper_timeout: Duration::from_secs(10),
            handover_timeout: Duration::from_secs(60),
            stop_timeout: Duration::from_secs(2),
            reply_grace: Duration::from_millis(500),
            approach_offset_m: 0.10,
            open_margin_m: 0.01,
            empty_width_m: 0.002,
            position_tolerance_m: 0.005,
            rotation_tolerance_deg: 2.0,
            latch_on_refusal: true,
        }
    }
    /// Defaults for a driver started as `program args...`.
    pub fn command<S: Into<String>>(
        program: impl Into<String>,
        args: impl IntoIterator<Item = S>,
    ) -> Self {
        Self::new(Transport::Command {
            program: program.into(),
            args: args.into_iter().map(Into::into).collect(),
        })
    }
    /// Defaults for a driver listening on `addr`.
    pub fn tcp(addr: impl Into<String>) -> Self {
        Self::new(Transport::Tcp { addr: addr.into() })
    }
}

/// Failures of the link to the driver (see the module docs' table).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JsonLinesError {
    /// The driver program could not be started.
    #[error("cannot start driver '{program}': {source}")]
    Spawn {
        /// The program.
        program: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The TCP connection could not be made.
    #[error("cannot connect to driver at {addr}: {source}")]
    Connect {
        /// The address.
        addr: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Writing a request failed.
    #[error("cannot send '{op}' to the driver: {source}")]
    Send {
        /// The request's op.
        op: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// No reply within the request's timeout (plus the grace).
    #[error("driver did not answer '{op}' (id {id}) within {timeout_ms} ms")]
    Timeout {
        /// The request's op.
        op: String,
        /// The request's id.
        id: u64,
        /// The timeout.
        timeout_ms: u64,
    },
    /// The driver exited or closed the connection.
    #[error("driver closed the link during '{op}'{}{}",
        status.as_ref().map(|s| format!(" ({s})")).unwrap_or_default(),
        if stderr_tail.is_empty() { String::new() } else { format!("; stderr: {stderr_tail}") })]
    Exited {
        /// The request in flight.
        op: String,
        /// The exit status (or read error), when known.
        status: Option<String>,
        /// The last lines the driver wrote to stderr (child drivers).
        stderr_tail: String,
    },
    /// A reply that is not a JSON object with an integer `id`.
    #[error("malformed reply from the driver ({reason}): {line:?}")]
    Malformed {
        /// The line (truncated to 200 characters).
        line: String,
        /// What is wrong.
        reason: String,
    },
    /// A reply whose id matches no request in flight.
    #[error("driver replied with id {got}, expected {expected:?}")]
    WrongId {
        /// The ids in flight.
        expected: Vec<u64>,
        /// The reply's id.
        got: u64,
    },
    /// A well-formed reply with the wrong content.
    #[error("protocol error on '{op}': {reason}")]
    Protocol {
        /// The request's op.
        op: String,
        /// What is wrong.
        reason: String,
    },
    /// The bridge is latched after an earlier failure; call
    /// [`JsonLinesArm::reset`].
    #[error("the arm bridge is latched after an earlier failure ({cause}); reset it first")]
    Latched {
        /// The earlier failure.
        cause: String,
    },
}

impl JsonLinesError {
    /// The failure as an [`ArmFailure::Driver`] (for failure counts).
    pub fn to_arm_failure(&self) -> ArmFailure {
        ArmFailure::Driver {
            reason: self.to_string(),
        }
    }
}

impl From<JsonLinesError> for Error {
    /// [`Error::Backend`] with component `jsonlines-arm`.
    fn from(e: JsonLinesError) -> Self {
        Error::backend("jsonlines-arm", e)
    }
}

/// A fault the reader thread saw (the stream is unusable from then on).
#[derive(Debug, Clone)]
enum Fault {
    Closed { read_error: Option<String> },
    Malformed { line: String, reason: String },
    WrongId { expected: Vec<u64>, got: u64 },
}

type Delivery = std::result::Result<Map<String, Value>, Fault>;

#[derive(Default)]
struct Router {
    pending: Mutex<HashMap<u64, SyncSender<Delivery>>>,
    fault: Mutex<Option<Fault>>,
    /// Set when the driver's output ended (also after an earlier fault,
    /// which stays the one reported): nothing can be answered any more.
    closed: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding one of these locks cannot leave the data
    // inconsistent (plain inserts and removes): keep going.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Router {
    fn fault_all(&self, f: Fault) {
        {
            let mut fault = lock(&self.fault);
            if fault.is_none() {
                *fault = Some(f.clone());
            }
        }
        let mut pending = lock(&self.pending);
        for (_, tx) in pending.drain() {
            let _ = tx.try_send(Err(f.clone()));
        }
    }

    fn deliver(&self, line: &[u8]) {
        let truncated = || {
            let s = String::from_utf8_lossy(line);
            s.chars().take(200).collect::<String>()
        };
        let faulted = lock(&self.fault).is_some();
        let parsed: std::result::Result<Map<String, Value>, String> =
            match serde_json::from_slice::<Value>(line) {
                Ok(Value::Object(m)) => Ok(m),
                Ok(_) => Err("not a JSON object".into()),
                Err(e) => Err(format!("not JSON: {e}")),
            };
        let (id, map) = match parsed {
            Ok(m) => match m.get("id").and_then(Value::as_u64) {
                Some(id) => (id, m),
                None => {
                    if !faulted {
                        self.fault_all(Fault::Malformed {
                            line: truncated(),
                            reason: "no integer id".into(),
                        });
                    }
                    return;
                }
            },
            Err(reason) => {
                if !faulted {
                    self.fault_all(Fault::Malformed {
                        line: truncated(),
                        reason,
                    });
                }
                return;
            }
        };
        let tx = lock(&self.pending).remove(&id);
        match tx {
            Some(tx) => {
                let _ = tx.try_send(Ok(map));
            }
            None if faulted => {} // stale reply after a fault: ignored
            None => {
                let mut expected: Vec<u64> = lock(&self.pending).keys().copied().collect();
                expected.sort_unstable();
                self.fault_all(Fault::WrongId { expected, got: id });
            }
        }
    }
}

/// Reads `\n`-terminated lines of at most `MAX_LINE_BYTES`; `Ok(None)` at
/// end of stream; an over-long line is `Err(true)` once its end is read.
fn read_line<R: BufRead>(r: &mut R, buf: &mut Vec<u8>) -> std::io::Result<Option<bool>> {
    buf.clear();
    let mut too_long = false;
    loop {
        let chunk = r.fill_buf()?;
        if chunk.is_empty() {
            return Ok(if buf.is_empty() && !too_long {
                None
            } else {
                Some(too_long)
            });
        }
        let (part, done) = match chunk.iter().position(|b| *b == b'\n') {
            Some(i) => (&chunk[..i], Some(i + 1)),
            None => (chunk, None),
        };
        if !too_long {
            if buf.len() + part.len() > MAX_LINE_BYTES {
                too_long = true;
                buf.truncate(200);
            } else {
                buf.extend_from_slice(part);
            }
        }
        let used = done.unwrap_or(chunk.len());
        r.consume(used);
        if done.is_some() {
            return Ok(Some(too_long));
        }
    }
}

fn reader_loop(stream: impl Read, router: Arc<Router>) {
    let mut r = BufReader::new(stream);
    let mut buf = Vec::new();
    while route(&router, read_line(&mut r, &mut buf), &buf) {}
}

/// Routes what one [`read_line`] call returned (the line in `buf`) to the
/// requests in flight; `false` at the end of the stream. The reader thread
/// of a child or TCP driver and the in-memory driver both route this way.
fn route(router: &Router, read: std::io::Result<Option<bool>>, buf: &[u8]) -> bool {
    match read {
        Ok(None) => {
            router.closed.store(true, Ordering::Release);
            router.fault_all(Fault::Closed { read_error: None });
            false
        }
        Err(e) => {
            router.closed.store(true, Ordering::Release);
            router.fault_all(Fault::Closed {
                read_error: Some(e.to_string()),
            });
            false
        }
        Ok(Some(true)) => {
            if lock(&router.fault).is_none() {
                router.fault_all(Fault::Malformed {
                    line: String::from_utf8_lossy(buf).into_owned(),
                    reason: format!("line longer than {MAX_LINE_BYTES} bytes"),
                });
            }
            true
        }
        Ok(Some(false)) => {
            if !buf.iter().all(|b| b.is_ascii_whitespace()) {
                router.deliver(buf);
            }
            true
        }
    }
}

/// The bridge's end of an in-memory link: calls the driver function and
/// routes its output (see [`InMemoryDriver`]).
struct InMemoryLink {
    driver: InMemoryDriver,
    router: Arc<Router>,
    /// Driver output not yet routed: the start of a line without its `\n`.
    partial: Vec<u8>,
    hung_up: bool,
}

impl InMemoryLink {
    /// Routes every complete line of `bytes` (after what is left over).
    fn feed(&mut self, bytes: &[u8]) {
        self.partial.extend_from_slice(bytes);
        let Some(end) = self.partial.iter().rposition(|b| *b == b'\n') else {
            return;
        };
        let rest = self.partial.split_off(end + 1);
        let complete = std::mem::replace(&mut self.partial, rest);
        let mut r: &[u8] = &complete;
        let mut buf = Vec::new();
        loop {
            match read_line(&mut r, &mut buf) {
                Ok(None) => return,
                read => {
                    route(&self.router, read, &buf);
                }
            }
        }
    }

    /// The end of the driver's output: the last partial line, then the end
    /// of the stream, routed like a reader thread's.
    fn hang_up(&mut self) {
        self.hung_up = true;
        let last = std::mem::take(&mut self.partial);
        let mut r: &[u8] = &last;
        let mut buf = Vec::new();
        while route(&self.router, read_line(&mut r, &mut buf), &buf) {}
    }

    /// Sends request `id` (`line` without its `\n`) and routes the driver's
    /// output until the request is answered (or faulted), the driver falls
    /// silent or it hangs up.
    fn send(&mut self, line: &[u8], id: u64) -> std::io::Result<()> {
        if self.hung_up {
            return Err(std::io::ErrorKind::BrokenPipe.into());
        }
        let driver = self.driver.0.clone();
        let mut f = lock(&driver);
        let mut input = Some(line);
        loop {
            match f(input.take()) {
                None => {
                    self.hang_up();
                    return Ok(());
                }
                Some(out) if out.is_empty() => return Ok(()),
                Some(out) => self.feed(&out),
            }
            if !lock(&self.router.pending).contains_key(&id) {
                return Ok(());
            }
        }
    }
}

/// Where requests go.
enum Writer {
    /// A child's stdin or a socket.
    Stream(Box<dyn Write + Send>),
    /// An in-memory driver.
    InMemory(InMemoryLink),
}

/// What the driver said in `hello`.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverInfo {
    /// The driver's name.
    pub name: String,
    /// The driver's workspace and limits.
    pub workspace: Workspace,
    /// The widest gripper opening, when the driver reports it.
    pub max_width_m: Option<f32>,
    /// The intersection of the client's and the driver's workspace.
    pub effective_workspace: Workspace,
}

/// One connection (one driver process or TCP connection).
struct Link {
    writer: Mutex<Option<Writer>>,
    router: Arc<Router>,
    child: Option<Mutex<Child>>,
    tcp: Option<TcpStream>,
    stderr_tail: Arc<Mutex<VecDeque<String>>>,
    /// Set when the driver's stderr reached its end.
    stderr_done: Arc<AtomicBool>,
    next_id: AtomicU64,
    latched: Mutex<Option<String>>,
    info: Option<DriverInfo>,
}

/// Why a request did not succeed.
enum Failed {
    /// The link failed: latch.
    Link(JsonLinesError),
    /// The driver reported a failed action.
    Arm(ArmFailure),
}

impl From<JsonLinesError> for Failed {
    fn from(e: JsonLinesError) -> Self {
        Failed::Link(e)
    }
}

impl Link {
    fn open(config: &JsonLinesArmConfig) -> std::result::Result<Link, JsonLinesError> {
        let router = Arc::new(Router::default());
        let stderr_tail = Arc::new(Mutex::new(VecDeque::new()));
        let stderr_done = Arc::new(AtomicBool::new(false));
        match &config.transport {
            Transport::Command { program, args } => {
                let mut child = Command::new(program)
                    .args(args)
                    .stdin(Stdio::piped())
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped())
                    .spawn()
                    .map_err(|source| JsonLinesError::Spawn {
                        program: program.clone(),
                        source,
                    })?;
                let (stdin, stdout, stderr) =
                    match (child.stdin.take(), child.stdout.take(), child.stderr.take()) {
                        (Some(a), Some(b), Some(c)) => (a, b, c),
                        _ => {
                            let _ = child.kill();
                            let _ = child.wait();
                            return Err(JsonLinesError::Spawn {
                                program: program.clone(),
                                source: std::io::Error::other("no stdio pipes"),
                            });
                        }
                    };
                let r = router.clone();
                std::thread::spawn(move || reader_loop(stdout, r));
                let tail = stderr_tail.clone();
                let done = stderr_done.clone();
                std::thread::spawn(move || {
                    let mut r = BufReader::new(stderr);
                    let mut buf = Vec::new();
                    while let Ok(Some(_)) = read_line(&mut r, &mut buf) {
                        let mut t = lock(&tail);
                        if t.len() == STDERR_TAIL_LINES {
                            t.pop_front();
                        }
                        t.push_back(String::from_utf8_lossy(&buf).into_owned());
                    }
                    done.store(true, Ordering::Release);
                });
                Ok(Link {
                    writer: Mutex::new(Some(Writer::Stream(Box::new(stdin)))),
                    router,
                    child: Some(Mutex::new(child)),
                    tcp: None,
                    stderr_tail,
                    stderr_done,
                    next_id: AtomicU64::new(1),
                    latched: Mutex::new(None),
                    info: None,
                })
            }
            Transport::Tcp { addr } => {
                let connect_err = |source| JsonLinesError::Connect {
                    addr: addr.clone(),
                    source,
                };
                let mut last = std::io::Error::other("address resolves to nothing");
                let mut stream = None;
                for sa in addr.to_socket_addrs().map_err(connect_err)? {
                    match TcpStream::connect_timeout(&sa, config.connect_timeout) {
                        Ok(s) => {
                            stream = Some(s);
                            break;
                        }
                        Err(e) => last = e,
                    }
                }
                let stream = stream.ok_or_else(|| connect_err(last))?;
                let _ = stream.set_nodelay(true);
                let reader = stream.try_clone().map_err(connect_err)?;
                let writer = stream.try_clone().map_err(connect_err)?;
                let r = router.clone();
                std::thread::spawn(move || reader_loop(reader, r));
                Ok(Link {
                    writer: Mutex::new(Some(Writer::Stream(Box::new(writer)))),
                    router,
                    child: None,
                    tcp: Some(stream),
                    stderr_tail,
                    stderr_done,
                    next_id: AtomicU64::new(1),
                    latched: Mutex::new(None),
                    info: None,
                })
            }
            Transport::InMemory(driver) => Ok(Link {
                writer: Mutex::new(Some(Writer::InMemory(InMemoryLink {
                    driver: driver.clone(),
                    router: router.clone(),
                    partial: Vec::new(),
                    hung_up: false,
                }))),
                router,
                child: None,
                tcp: None,
                stderr_tail,
                stderr_done,
                next_id: AtomicU64::new(1),
                latched: Mutex::new(None),
                info: None,
            }),
        }
    }

    fn latched(&self) -> Option<String> {
        lock(&self.latched).clone()
    }

    fn latch(&self, cause: String) {
        let mut l = lock(&self.latched);
        if l.is_none() {
            *l = Some(cause);
        }
    }

    fn fault_error(&self, op: &str, f: Fault) -> JsonLinesError {
        match f {
            Fault::Closed { read_error } => {
                let mut status = read_error;
                if let Some(child) = &self.child {
                    // The process may still be exiting: give it a moment.
                    let deadline = Instant::now() + Duration::from_millis(500);
                    loop {
                        match lock(child).try_wait() {
                            Ok(Some(s)) => {
                                status = Some(s.to_string());
                                break;
                            }
                            Ok(None) if Instant::now() < deadline => {
                                std::thread::sleep(Duration::from_millis(10));
                            }
                            _ => break,
                        }
                    }
                    // Let the stderr reader catch up with the last lines.
                    let deadline = Instant::now() + Duration::from_millis(500);
                    while !self.stderr_done.load(Ordering::Acquire) && Instant::now() < deadline {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
                let stderr_tail = lock(&self.stderr_tail)
                    .iter()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(" | ");
                JsonLinesError::Exited {
                    op: op.into(),
                    status,
                    stderr_tail,
                }
            }
            Fault::Malformed { line, reason } => JsonLinesError::Malformed { line, reason },
            Fault::WrongId { expected, got } => JsonLinesError::WrongId { expected, got },
        }
    }

    /// Sends one request and waits for its reply. Returns the reply object
    /// when `ok` is true.
    fn request(
        &self,
        op: &str,
        mut fields: Map<String, Value>,
        timeout: Duration,
        grace: Duration,
    ) -> std::result::Result<Map<String, Value>, Failed> {
        // After a fault only `stop` may still go out (unless the link is gone).
        if let Some(f) = lock(&self.router.fault).clone()
            && (op != "stop" || self.router.closed.load(Ordering::Acquire))
        {
            return Err(self.fault_error(op, f).into());
        }
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let timeout_ms = timeout.as_millis().min(u64::MAX as u128) as u64;
        fields.insert("id".into(), json!(id));
        fields.insert("op".into(), json!(op));
        fields.insert("timeout_ms".into(), json!(timeout_ms));
        let mut line = tidy_f32(Value::Object(fields)).to_string();
        line.push('\n');
        let (tx, rx) = mpsc::sync_channel(1);
        lock(&self.router.pending).insert(id, tx);
        // The stream may have ended since the check above, after the
        // reader failed every request in flight: nothing will answer this one.
        if self.router.closed.load(Ordering::Acquire) {
            lock(&self.router.pending).remove(&id);
            let f = lock(&self.router.fault)
                .clone()
                .unwrap_or(Fault::Closed { read_error: None });
            return Err(self.fault_error(op, f).into());
        }
        let sent = {
            let mut w = lock(&self.writer);
            match w.as_mut() {
                Some(Writer::Stream(w)) => w.write_all(line.as_bytes()).and_then(|_| w.flush()),
                Some(Writer::InMemory(m)) => m.send(line.trim_end().as_bytes(), id),
                None => Err(std::io::Error::other("link closed")),
            }
        };
        if let Err(source) = sent {
            lock(&self.router.pending).remove(&id);
            // A write error usually means the driver is gone: report that
            // if the reader has already seen it.
            std::thread::sleep(Duration::from_millis(20));
            if let Some(f) = lock(&self.router.fault).clone() {
                return Err(self.fault_error(op, f).into());
            }
            return Err(JsonLinesError::Send {
                op: op.into(),
                source,
            }
            .into());
        }
        let reply = match rx.recv_timeout(timeout + grace) {
            Ok(Ok(map)) => map,
            Ok(Err(f)) => return Err(self.fault_error(op, f).into()),
            Err(RecvTimeoutError::Timeout) => {
                lock(&self.router.pending).remove(&id);
                return Err(JsonLinesError::Timeout {
                    op: op.into(),
                    id,
                    timeout_ms,
                }
                .into());
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(self
                    .fault_error(op, Fault::Closed { read_error: None })
                    .into());
            }
        };
        let protocol = |reason: String| {
            Failed::Link(JsonLinesError::Protocol {
                op: op.into(),
                reason,
            })
        };
        match reply.get("ok") {
            Some(Value::Bool(true)) => Ok(reply),
            Some(Value::Bool(false)) => {
                let mut err = match reply.get("error") {
                    Some(Value::Object(e)) => e.clone(),
                    _ => return Err(protocol("ok: false without an error object".into())),
                };
                err.remove("message");
                match serde_json::from_value::<ArmFailure>(Value::Object(err.clone())) {
                    Ok(f) => Err(Failed::Arm(f)),
                    Err(e) => Err(protocol(format!(
                        "unknown failure {}: {e}",
                        Value::Object(err)
                    ))),
                }
            }
            _ => Err(protocol("reply without a boolean 'ok'".into())),
        }
    }

    /// Sends `stop` (the only request allowed while latched) and waits for
    /// its reply.
    fn stop(&self, config: &JsonLinesArmConfig) -> std::result::Result<(), Failed> {
        self.request(
            "stop",
            Map::new(),
            config.stop_timeout,
            config.reply_grace.min(config.stop_timeout),
        )
        .map(|_| ())
    }

    /// Closes the link: stdin closed / socket shut down, child reaped
    /// (killed after 1 s).
    fn close(&self) {
        lock(&self.writer).take();
        if let Some(s) = &self.tcp {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
        if let Some(child) = &self.child {
            let mut c = lock(child);
            let deadline = Instant::now() + Duration::from_secs(1);
            loop {
                match c.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                    _ => {
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.close();
    }
}

/// Writes every float of an outgoing message (all of them `f32`s widened
/// to `f64`) as its shortest `f32` decimal: `0.15`, not `0.15000000596046448`.
fn tidy_f32(v: Value) -> Value {
    match v {
        Value::Number(n) if n.is_f64() => n
            .as_f64()
            .and_then(|x| (x as f32).to_string().parse::<f64>().ok())
            .and_then(serde_json::Number::from_f64)
            .map_or(Value::Number(n), Value::Number),
        Value::Array(a) => Value::Array(a.into_iter().map(tidy_f32).collect()),
        Value::Object(m) => Value::Object(m.into_iter().map(|(k, v)| (k, tidy_f32(v))).collect()),
        other => other,
    }
}

/// The smallest workspace allowed by both.
fn intersect(a: &Workspace, b: &Workspace) -> Workspace {
    Workspace {
        min_m: std::array::from_fn(|i| a.min_m[i].max(b.min_m[i])),
        max_m: std::array::from_fn(|i| a.max_m[i].min(b.max_m[i])),
        table_height_m: a.table_height_m.max(b.table_height_m),
        min_height_above_table_m: a.min_height_above_table_m.max(b.min_height_above_table_m),
        max_speed_m_s: a.max_speed_m_s.min(b.max_speed_m_s),
        max_force_n: a.max_force_n.min(b.max_force_n),
    }
}

/// A pose on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct WirePose {
    position_m: [f32; 3],
    quaternion_xyzw: [f32; 4],
}

impl From<&Isometry3<f32>> for WirePose {
    fn from(p: &Isometry3<f32>) -> Self {
        let t = p.translation.vector;
        let q = p.rotation.coords;
        WirePose {
            position_m: [t.x, t.y, t.z],
            quaternion_xyzw: [q.x, q.y, q.z, q.w],
        }
    }
}

impl WirePose {
    fn to_isometry(self) -> Option<Isometry3<f32>> {
        let [x, y, z, w] = self.quaternion_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        let finite = self
            .position_m
            .iter()
            .chain(&self.quaternion_xyzw)
            .all(|v| v.is_finite());
        if !finite || (n - 1.0).abs() > 0.01 {
            return None;
        }
        let [px, py, pz] = self.position_m;
        Some(Isometry3::from_parts(
            Translation3::new(px, py, pz),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

/// One primitive request of a command's sequence.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Move {
        what: &'static str,
        pose: Isometry3<f32>,
        speed_m_s: f32,
    },
    Open {
        width_m: Option<f32>,
        wait_for_user: bool,
    },
    Close {
        force_n: f32,
        width_m: f32,
    },
    Stop,
}

#[derive(Debug, Default)]
struct State {
    holding: Option<String>,
}

/// The JSON-lines bridge to a robot driver (see the module docs for the
/// protocol, the command sequences and the failure handling).
pub struct JsonLinesArm {
    config: JsonLinesArmConfig,
    link: RwLock<Option<Arc<Link>>>,
    state: Mutex<State>,
}

impl std::fmt::Debug for JsonLinesArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JsonLinesArm")
            .field("transport", &self.config.transport.to_string())
            .field("driver", &self.driver_info().map(|i| i.name))
            .field("latched", &self.latched())
            .finish()
    }
}

impl JsonLinesArm {
    /// Starts (or connects to) the driver and runs the `hello` handshake.
    pub fn connect(config: JsonLinesArmConfig) -> Result<Self> {
        let link = Self::handshake(&config)?;
        Ok(JsonLinesArm {
            config,
            link: RwLock::new(Some(Arc::new(link))),
            state: Mutex::new(State::default()),
        })
    }

    fn handshake(config: &JsonLinesArmConfig) -> Result<Link> {
        config.workspace.validate()?;
        let mut link = Link::open(config)?;
        let mut fields = Map::new();
        fields.insert("protocol".into(), json!(PROTOCOL_VERSION));
        fields.insert(
            "client".into(),
            json!(concat!("langgrasp-core ", env!("CARGO_PKG_VERSION"))),
        );
        fields.insert(
            "workspace".into(),
            serde_json::to_value(config.workspace).unwrap_or(Value::Null),
        );
        let protocol = |reason: String| JsonLinesError::Protocol {
            op: "hello".into(),
            reason,
        };
        let reply = match link.request("hello", fields, config.connect_timeout, Duration::ZERO) {
            Ok(r) => r,
            Err(Failed::Link(e)) => return Err(e.into()),
            Err(Failed::Arm(f)) => return Err(protocol(format!("hello refused: {f}")).into()),
        };
        match reply.get("protocol").and_then(Value::as_u64) {
            Some(PROTOCOL_VERSION) => {}
            other => {
                return Err(protocol(format!(
                    "driver speaks protocol {other:?}, this client {PROTOCOL_VERSION}"
                ))
                .into());
            }
        }
        let name = reply
            .get("driver")
            .and_then(Value::as_str)
            .unwrap_or("unnamed")
            .to_string();
        let ws: Workspace = reply
            .get("workspace")
            .cloned()
            .ok_or_else(|| protocol("no workspace in the hello reply".into()))
            .and_then(|v| {
                serde_json::from_value(v).map_err(|e| protocol(format!("workspace: {e}")))
            })?;
        ws.validate()
            .map_err(|e| protocol(format!("driver workspace: {e}")))?;
        let max_width_m = match reply.get("max_width_m") {
            None | Some(Value::Null) => None,
            Some(v) => match v.as_f64() {
                Some(w) if w.is_finite() && w > 0.0 => Some(w as f32),
                _ => {
                    return Err(
                        protocol(format!("max_width_m {v} is not a positive number")).into(),
                    );
                }
            },
        };
        let effective = intersect(&config.workspace, &ws);
        effective
            .validate()
            .map_err(|e| SafetyViolation::BadWorkspace {
                reason: format!("the client's and the driver's workspaces do not overlap: {e}"),
            })?;
        link.info = Some(DriverInfo {
            name,
            workspace: ws,
            max_width_m,
            effective_workspace: effective,
        });
        Ok(link)
    }

    fn current(&self) -> Option<Arc<Link>> {
        self.link.read().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// What the driver said in `hello` (`None` after a failed reset).
    pub fn driver_info(&self) -> Option<DriverInfo> {
        self.current().and_then(|l| l.info.clone())
    }

    /// The cause, when the bridge is latched (see the module docs).
    pub fn latched(&self) -> Option<String> {
        match self.current() {
            Some(l) => l.latched(),
            None => Some("not connected (a reset failed)".into()),
        }
    }

    /// The settings.
    pub fn config(&self) -> &JsonLinesArmConfig {
        &self.config
    }

    /// Closes the link, starts (or reconnects to) the driver again and runs
    /// `hello`. The held item is forgotten. On failure the bridge stays
    /// unusable (latched) until a reset succeeds.
    pub fn reset(&self) -> Result<()> {
        let mut state = lock(&self.state);
        state.holding = None;
        {
            let mut link = self.link.write().unwrap_or_else(|p| p.into_inner());
            if let Some(old) = link.take() {
                old.close();
            }
        }
        let new = Self::handshake(&self.config)?;
        *self.link.write().unwrap_or_else(|p| p.into_inner()) = Some(Arc::new(new));
        Ok(())
    }

    /// Checks a command without sending anything: the workspace check, the
    /// poses of its sequence and the gripper width.
    pub fn check(&self, command: &ArmCommand) -> std::result::Result<(), SafetyViolation> {
        let info = self.driver_info();
        let ws = self.workspace();
        self.plan(command, &ws, info.as_ref().and_then(|i| i.max_width_m))
            .map(|_| ())
    }

    /// The primitive sequence of a command, every pose checked.
    fn plan(
        &self,
        command: &ArmCommand,
        ws: &Workspace,
        max_width_m: Option<f32>,
    ) -> std::result::Result<Vec<Step>, SafetyViolation> {
        ws.check_command(command)?;
        let c = &self.config;
        let offset = c.approach_offset_m;
        if !(offset.is_finite() && offset >= 0.0) {
            return Err(SafetyViolation::NonFinite {
                what: "approach offset".into(),
            });
        }
        let back_off = |pose: &Isometry3<f32>| {
            let approach = pose.rotation * Vector3::z();
            Isometry3::from_parts(
                (pose.translation.vector - approach * offset).into(),
                pose.rotation,
            )
        };
        let check_width = |w: f32| match max_width_m {
            Some(max) if w > max => Err(SafetyViolation::Width { width_m: w }),
            _ => Ok(()),
        };
        let steps = match command {
            ArmCommand::Grasp {
                grasp,
                lift_m,
                motion,
            } => {
                check_width(grasp.width_m)?;
                let open = grasp.width_m + c.open_margin_m.max(0.0);
                let open = max_width_m.map_or(open, |m| open.min(m));
                let pre = back_off(&grasp.pose);
                ws.check_pose("pre-grasp", &pre, grasp.depth_m)?;
                let lifted = Isometry3::from_parts(
                    (grasp.pose.translation.vector + Vector3::z() * *lift_m).into(),
                    grasp.pose.rotation,
                );
                vec![
                    Step::Open {
                        width_m: Some(open),
                        wait_for_user: false,
                    },
                    Step::Move {
                        what: "pre-grasp",
                        pose: pre,
                        speed_m_s: motion.speed_m_s,
                    },
                    Step::Move {
                        what: "grasp",
                        pose: grasp.pose,
                        speed_m_s: motion.speed_m_s,
                    },
                    Step::Close {
                        force_n: motion.force_n,
                        width_m: grasp.width_m,
                    },
                    Step::Move {
                        what: "lift",
                        pose: lifted,
                        speed_m_s: motion.speed_m_s,
                    },
                ]
            }
            ArmCommand::Place {
                pose,
                depth_m,
                motion,
            } => {
                let pre = back_off(pose);
                ws.check_pose("pre-place", &pre, *depth_m)?;
                vec![
                    Step::Move {
                        what: "pre-place",
                        pose: pre,
                        speed_m_s: motion.speed_m_s,
                    },
                    Step::Move {
                        what: "place",
                        pose: *pose,
                        speed_m_s: motion.speed_m_s,
                    },
                    Step::Open {
                        width_m: None,
                        wait_for_user: false,
                    },
                    Step::Move {
                        what: "retreat",
                        pose: pre,
                        speed_m_s: motion.speed_m_s,
                    },
                ]
            }
            ArmCommand::Handover {
                pose,
                depth_m,
                motion,
                ..
            } => {
                let retreat = back_off(pose);
                ws.check_pose("handover retreat", &retreat, *depth_m)?;
                vec![
                    Step::Move {
                        what: "handover",
                        pose: *pose,
                        speed_m_s: motion.speed_m_s,
                    },
                    Step::Open {
                        width_m: None,
                        wait_for_user: true,
                    },
                    Step::Move {
                        what: "retreat",
                        pose: retreat,
                        speed_m_s: motion.speed_m_s,
                    },
                ]
            }
            ArmCommand::Open => vec![Step::Open {
                width_m: None,
                wait_for_user: false,
            }],
            ArmCommand::Stop => vec![Step::Stop],
        };
        Ok(steps)
    }

    /// Runs one primitive; returns the measured width for gripper steps.
    fn run_step(
        &self,
        link: &Link,
        step: &Step,
        ws: &Workspace,
        max_width_m: Option<f32>,
    ) -> std::result::Result<Option<(f32, Option<f32>)>, Failed> {
        let c = &self.config;
        let protocol = |op: &str, reason: String| {
            Failed::Link(JsonLinesError::Protocol {
                op: op.into(),
                reason,
            })
        };
        let width_ok = |w: f64| {
            w.is_finite() && w >= 0.0 && max_width_m.is_none_or(|m| w <= f64::from(m) + 0.001)
        };
        match step {
            Step::Move {
                what,
                pose,
                speed_m_s,
            } => {
                let mut f = Map::new();
                f.insert("pose".into(), json!(WirePose::from(pose)));
                f.insert("speed_m_s".into(), json!(speed_m_s));
                let reply = link.request("move", f, c.move_timeout, c.reply_grace)?;
                if let Some(v) = reply.get("pose").filter(|v| !v.is_null()) {
                    let reached = serde_json::from_value::<WirePose>(v.clone())
                        .ok()
                        .and_then(WirePose::to_isometry)
                        .ok_or_else(|| protocol("move", format!("reached pose {v} is invalid")))?;
                    let dt = (reached.translation.vector - pose.translation.vector).norm();
                    let dr = reached.rotation.angle_to(&pose.rotation).to_degrees();
                    if !(dt <= c.position_tolerance_m && dr <= c.rotation_tolerance_deg) {
                        return Err(protocol(
                            "move",
                            format!(
                                "{what}: the driver reports a pose {:.1} mm / {dr:.2}° from the one commanded",
                                dt * 1000.0
                            ),
                        ));
                    }
                }
                Ok(None)
            }
            Step::Open {
                width_m,
                wait_for_user,
            } => {
                let mut f = Map::new();
                if let Some(w) = width_m {
                    f.insert("width_m".into(), json!(w));
                }
                f.insert("wait_for_user".into(), json!(wait_for_user));
                let timeout = if *wait_for_user {
                    c.handover_timeout
                } else {
                    c.gripper_timeout
                };
                let reply = link.request("open", f, timeout, c.reply_grace)?;
                match reply.get("width_m").filter(|v| !v.is_null()) {
                    None => Ok(None),
                    Some(v) => match v.as_f64() {
                        Some(w) if width_ok(w) => Ok(Some((w as f32, None))),
                        _ => Err(protocol("open", format!("reported width {v} is invalid"))),
                    },
                }
            }
            Step::Close { force_n, width_m } => {
                let mut f = Map::new();
                f.insert("force_n".into(), json!(force_n));
                f.insert("width_m".into(), json!(width_m));
                let reply = link.request("close", f, c.gripper_timeout, c.reply_grace)?;
                let w = match reply.get("width_m").and_then(Value::as_f64) {
                    Some(w) if width_ok(w) => w as f32,
                    _ => {
                        return Err(protocol(
                            "close",
                            format!("width_m {:?} is missing or invalid", reply.get("width_m")),
                        ));
                    }
                };
                let force = match reply.get("force_n").filter(|v| !v.is_null()) {
                    None => None,
                    Some(v) => match v.as_f64() {
                        Some(f) if f.is_finite() && f >= 0.0 => Some(f as f32),
                        _ => return Err(protocol("close", format!("force_n {v} is invalid"))),
                    },
                };
                if let Some(f) = force
                    && f > ws.max_force_n * 1.1 + 0.5
                {
                    return Err(protocol(
                        "close",
                        format!(
                            "the driver reports {f:.1} N, over the {:.1} N limit",
                            ws.max_force_n
                        ),
                    ));
                }
                let contact = match reply.get("contact") {
                    None | Some(Value::Null) => None,
                    Some(Value::Bool(b)) => Some(*b),
                    Some(v) => return Err(protocol("close", format!("contact {v} is not a bool"))),
                };
                if contact == Some(false) || w < c.empty_width_m {
                    return Err(Failed::Arm(ArmFailure::MissedTarget));
                }
                Ok(Some((w, force)))
            }
            Step::Stop => link.stop(c).map(|_| None),
        }
    }

    /// After a failure: tell the arm to stop (unless the link is gone),
    /// ignoring the result.
    fn stop_after_failure(&self, link: &Link) {
        if link.router.closed.load(Ordering::Acquire) {
            return;
        }
        let _ = link.stop(&self.config);
    }
}

impl ArmBackend for JsonLinesArm {
    fn name(&self) -> &str {
        "jsonlines"
    }

    /// The effective workspace: the intersection of the client's and the
    /// driver's (the client's alone while not connected).
    fn workspace(&self) -> Workspace {
        self.driver_info()
            .map_or(self.config.workspace, |i| i.effective_workspace)
    }

    fn execute(&self, command: &ArmCommand) -> Result<ArmReport> {
        let mut state = lock(&self.state);
        let Some(link) = self.current() else {
            return Err(JsonLinesError::Latched {
                cause: "not connected (a reset failed)".into(),
            }
            .into());
        };
        let is_stop = matches!(command, ArmCommand::Stop);
        if let Some(cause) = link.latched()
            && !is_stop
        {
            return Err(JsonLinesError::Latched { cause }.into());
        }
        let (ws, max_width_m) = match &link.info {
            Some(i) => (i.effective_workspace, i.max_width_m),
            None => (self.config.workspace, None),
        };
        let steps = match self.plan(command, &ws, max_width_m) {
            Ok(s) => s,
            Err(v) => {
                self.stop_after_failure(&link);
                if self.config.latch_on_refusal {
                    link.latch(format!("refused {}: {v}", command.name()));
                }
                return Err(Error::Safety(v));
            }
        };
        if matches!(
            command,
            ArmCommand::Place { .. } | ArmCommand::Handover { .. }
        ) && state.holding.is_none()
        {
            return Err(Error::ArmFailed {
                action: command.name().into(),
                failure: ArmFailure::NothingHeld,
            });
        }
        let mut width = None;
        let mut force = None;
        for step in &steps {
            match self.run_step(&link, step, &ws, max_width_m) {
                Ok(Some((w, f))) => {
                    width = Some(w);
                    force = f.or(force);
                }
                Ok(None) => {}
                Err(Failed::Link(e)) => {
                    link.latch(format!("{}: {e}", command.name()));
                    if !is_stop {
                        self.stop_after_failure(&link);
                    }
                    return Err(e.into());
                }
                Err(Failed::Arm(f)) => {
                    if matches!(f, ArmFailure::Collision { .. } | ArmFailure::Driver { .. }) {
                        link.latch(format!("{}: {f}", command.name()));
                    }
                    if !is_stop {
                        self.stop_after_failure(&link);
                    }
                    if matches!(step, Step::Close { .. } | Step::Open { .. }) {
                        // The fingers moved: whatever was held is not any more.
                        state.holding = None;
                    }
                    return Err(Error::ArmFailed {
                        action: command.name().into(),
                        failure: f,
                    });
                }
            }
        }
        let message = match command {
            ArmCommand::Grasp { grasp, .. } => {
                state.holding = Some(
                    grasp
                        .target
                        .as_ref()
                        .map(|t| t.object.clone())
                        .unwrap_or_default(),
                );
                format!(
                    "grasped: closed at {} mm{}",
                    width.map_or("?".into(), |w| format!("{:.1}", w * 1000.0)),
                    force.map_or(String::new(), |f| format!(", {f:.1} N"))
                )
            }
            ArmCommand::Place { .. } | ArmCommand::Handover { .. } | ArmCommand::Open => {
                state.holding = None;
                format!("{} done", command.name())
            }
            _ => format!("{} done", command.name()),
        };
        Ok(ArmReport {
            holding: state.holding.clone(),
            gripper_width_m: width,
            message,
        })
    }

    /// Sends `stop` now, also while another thread waits in
    /// [`ArmBackend::execute`] and also when latched. A stop that fails
    /// latches the bridge.
    fn stop(&self) -> Result<()> {
        let Some(link) = self.current() else {
            return Err(JsonLinesError::Latched {
                cause: "not connected (a reset failed)".into(),
            }
            .into());
        };
        match link.stop(&self.config) {
            Ok(()) => Ok(()),
            Err(Failed::Link(e)) => {
                link.latch(format!("stop: {e}"));
                Err(e.into())
            }
            Err(Failed::Arm(f)) => {
                link.latch(format!("stop: {f}"));
                Err(Error::ArmFailed {
                    action: "stop".into(),
                    failure: f,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_reader_limits_and_splits() {
        let mut data: Vec<u8> = b"{\"id\":1}\n\n".to_vec();
        data.extend(std::iter::repeat_n(b'x', MAX_LINE_BYTES + 10));
        data.extend(b"\n{\"id\":2}");
        let mut r = BufReader::with_capacity(7, &data[..]);
        let mut buf = Vec::new();
        assert_eq!(read_line(&mut r, &mut buf).unwrap(), Some(false));
        assert_eq!(buf, b"{\"id\":1}");
        assert_eq!(read_line(&mut r, &mut buf).unwrap(), Some(false));
        assert!(buf.is_empty());
        assert_eq!(read_line(&mut r, &mut buf).unwrap(), Some(true));
        assert_eq!(read_line(&mut r, &mut buf).unwrap(), Some(false));
        assert_eq!(buf, b"{\"id\":2}");
        assert_eq!(read_line(&mut r, &mut buf).unwrap(), None);
    }

    /// A scripted in-memory driver: answers each request with the next
    /// script line (`@ID` = the request's id), hangs up when it runs out.
    fn scripted(lines: &[&str]) -> (InMemoryDriver, Arc<Mutex<Vec<Value>>>) {
        let sent = Arc::new(Mutex::new(Vec::new()));
        let log = sent.clone();
        let mut script: VecDeque<String> = lines.iter().map(|l| l.to_string()).collect();
        let mut last = 0;
        let driver = InMemoryDriver::new(move |req| {
            if let Some(req) = req {
                let v: Value = serde_json::from_slice(req).unwrap();
                last = v["id"].as_u64().unwrap();
                lock(&log).push(v);
            }
            script
                .pop_front()
                .map(|l| l.replace("@ID", &last.to_string()).into_bytes())
        });
        (driver, sent)
    }

    const HELLO: &str = r#"{"id":@ID,"ok":true,"protocol":1,"driver":"mem","workspace":{"min_m":[-0.8,-0.8,0.0],"max_m":[0.8,0.8,1.2],"table_height_m":0.0,"min_height_above_table_m":0.005,"max_speed_m_s":0.25,"max_force_n":40.0}}"#;

    #[test]
    fn in_memory_driver_routes_like_a_stream() {
        // Blank lines and a reply split over two writes are fine; the reply
        // to `open` is matched by id.
        // The hello reply comes in two pieces: the line, then its end.
        let (d, sent) = scripted(&[HELLO, "\n", "\n", "{\"id\":@ID,", "\"ok\":true}\n"]);
        let arm = JsonLinesArm::connect(JsonLinesArmConfig::new(Transport::InMemory(d))).unwrap();
        assert_eq!(arm.driver_info().unwrap().name, "mem");
        arm.execute(&ArmCommand::Open).unwrap();
        let ops: Vec<_> = lock(&sent).iter().map(|v| v["op"].clone()).collect();
        assert_eq!(ops, [json!("hello"), json!("open")]);
        // The script has run out: the driver hangs up.
        let e = arm.execute(&ArmCommand::Open).unwrap_err();
        assert!(
            matches!(
                e.downcast_backend::<JsonLinesError>(),
                Some(JsonLinesError::Exited { .. })
            ),
            "{e}"
        );
        assert!(arm.latched().is_some());

        // A wrong id is refused, and the stop that follows is answered.
        let hello = format!("{HELLO}\n");
        let (d, sent) = scripted(&[
            &hello,
            "{\"id\":99,\"ok\":true}\n",
            "{\"id\":@ID,\"ok\":true}\n",
        ]);
        let arm = JsonLinesArm::connect(JsonLinesArmConfig::new(Transport::InMemory(d))).unwrap();
        let e = arm.execute(&ArmCommand::Open).unwrap_err();
        assert!(
            matches!(
                e.downcast_backend::<JsonLinesError>(),
                Some(JsonLinesError::WrongId { got: 99, .. })
            ),
            "{e}"
        );
        let ops: Vec<_> = lock(&sent).iter().map(|v| v["op"].clone()).collect();
        assert_eq!(ops, [json!("hello"), json!("open"), json!("stop")]);

        // A wrong id, then the driver hangs up when told to stop: from then
        // on nothing is sent, not even a stop, and the first fault is the
        // one reported.
        let (d, sent) = scripted(&[&hello, "{\"id\":99,\"ok\":true}\n"]);
        let arm = JsonLinesArm::connect(JsonLinesArmConfig::new(Transport::InMemory(d))).unwrap();
        assert!(arm.execute(&ArmCommand::Open).is_err());
        assert_eq!(lock(&sent).len(), 3, "hello, open, stop");
        let e = arm.stop().unwrap_err();
        assert!(
            matches!(
                e.downcast_backend::<JsonLinesError>(),
                Some(JsonLinesError::WrongId { got: 99, .. })
            ),
            "{e}"
        );
        assert_eq!(lock(&sent).len(), 3, "nothing sent after the hang-up");
        // Nor tried: a stop into the dead link used to be written anyway,
        // then wait 20 ms after the failed write (or the stop timeout).
        let t0 = Instant::now();
        for _ in 0..50 {
            assert!(arm.stop().is_err());
        }
        assert!(
            t0.elapsed() < Duration::from_millis(500),
            "{:?}",
            t0.elapsed()
        );
    }

    #[test]
    fn outgoing_floats_are_short() {
        let v = tidy_f32(json!({"a": [0.15f32, 1e-3f32], "b": {"c": 0.1f32}, "id": 7}));
        assert_eq!(v.to_string(), r#"{"a":[0.15,0.001],"b":{"c":0.1},"id":7}"#);
    }

    #[test]
    fn workspaces_intersect_conservatively() {
        let a = Workspace::default();
        let b = Workspace {
            min_m: [-0.5, -0.9, 0.1],
            max_m: [0.6, 0.9, 2.0],
            table_height_m: 0.02,
            min_height_above_table_m: 0.0,
            max_speed_m_s: 0.5,
            max_force_n: 30.0,
        };
        let i = intersect(&a, &b);
        assert_eq!(i.min_m, [-0.5, -0.8, 0.1]);
        assert_eq!(i.max_m, [0.6, 0.8, 1.2]);
        assert_eq!(i.table_height_m, 0.02);
        assert_eq!(i.min_height_above_table_m, a.min_height_above_table_m);
        assert_eq!((i.max_speed_m_s, i.max_force_n), (0.25, 30.0));
    }

    #[test]
    fn failure_kinds_parse_with_a_message() {
        for (text, want) in [
            (
                r#"{"kind":"collision","with":"table"}"#,
                ArmFailure::Collision {
                    with: "table".into(),
                },
            ),
            (r#"{"kind":"missed-target"}"#, ArmFailure::MissedTarget),
            (
                r#"{"kind":"unreachable","reason":"ik"}"#,
                ArmFailure::Unreachable {
                    reason: "ik".into(),
                },
            ),
        ] {
            let v: Value = serde_json::from_str(text).unwrap();
            assert_eq!(serde_json::from_value::<ArmFailure>(v).unwrap(), want);
        }
    }
}
