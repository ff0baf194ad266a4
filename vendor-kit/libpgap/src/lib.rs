//! `libpgap`: a C ABI over the project's own IPC layer ([`interfaces::ipc`]), for lidar, odometry
//! and mission drivers written in C or C++ that do not want to build iceoryx2's own bindings.
//!
//! The header is `include/pgap.h` (written by hand; `tests/header.rs` checks every prototype
//! against the functions below and compiles it as C and C++). The message structs are those of
//! `interfaces/include/pgap_messages.h`; topic names, QoS and type names come from
//! [`interfaces::topics`] and [`interfaces::msg`], never from here.
//!
//! Rules of the ABI:
//! - Every function returns `PGAP_OK` (0) or a negative `PGAP_ERR_*` code, and on failure leaves
//!   a message for [`pgap_last_error_message`] (thread-local, like `errno`). No Rust type crosses
//!   the boundary: handles are opaque pointers, messages are the header's structs.
//! - Null, misaligned, foreign or closed handles and out-of-range values are rejected with a code.
//! - Threads: iceoryx2's `ipc` ports are not `Send`, so a handle (node, publisher, subscriber)
//!   belongs to the thread that created it. Every call checks this and returns
//!   `PGAP_ERR_WRONG_THREAD` from any other thread, without touching the ports. Any thread,
//!   including one the driver created with `pthread_create`, may open its own node and ports.
//! - No panic crosses the boundary: every entry runs under `catch_unwind` and reports
//!   `PGAP_ERR_INTERNAL` (with the workspace's release profile, `panic = "abort"`, a panic would
//!   abort the process instead: still never unwinding into C).
#![allow(non_camel_case_types)]

use std::cell::{Cell, RefCell};
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::ptr;
use std::rc::Rc;
use std::thread::ThreadId;

use interfaces::domain::DomainArgs;
use interfaces::ipc::Loan;
use interfaces::msg::{self, Message};
use interfaces::topics::{self, Topic};
use interfaces::{Ipc, IpcConfig, IpcError, Publisher, Subscriber, validate};
use thiserror::Error;

/// The call succeeded.
pub const PGAP_OK: c_int = 0;
/// A required pointer argument was null.
pub const PGAP_ERR_NULL_ARGUMENT: c_int = -1;
/// An argument was out of range, misaligned, not valid UTF-8, or not a live handle of its kind.
pub const PGAP_ERR_INVALID_ARGUMENT: c_int = -2;
/// The handle was created on another thread (its iceoryx2 ports cannot move between threads).
pub const PGAP_ERR_WRONG_THREAD: c_int = -3;
/// The handle is in use: a sample is already loaned, or a node still has open ports.
pub const PGAP_ERR_BUSY: c_int = -4;
/// The sample pointer is not the one loaned from this publisher (or nothing is loaned).
pub const PGAP_ERR_NOT_LOANED: c_int = -5;
/// The message would be rejected by its consumers (the same checks as `interfaces::validate`).
pub const PGAP_ERR_INVALID_MESSAGE: c_int = -6;
/// The IPC layer failed (domain, topic, port, loan, send or receive).
pub const PGAP_ERR_IPC: c_int = -7;
/// An internal error (a caught panic): a bug in libpgap, please report it.
pub const PGAP_ERR_INTERNAL: c_int = -8;

/// Message type as the C header names it.
pub type pgap_LaserScan = msg::LaserScan;
/// Message type as the C header names it.
pub type pgap_Odometry = msg::Odometry;
/// Message type as the C header names it.
pub type pgap_NavGoal = msg::NavGoal;
/// Message type as the C header names it.
pub type pgap_VelocityCommand = msg::VelocityCommand;
/// Message type as the C header names it.
pub type pgap_PlannerStatus = msg::PlannerStatus;
/// Message type as the C header names it.
pub type pgap_DriveState = msg::DriveState;

/// Opaque node handle: membership of a domain.
pub type pgap_node = Node;
/// Opaque `pgap/scan` publisher.
pub type pgap_scan_publisher = PubHandle<msg::LaserScan>;
/// Opaque `pgap/odom` publisher.
pub type pgap_odom_publisher = PubHandle<msg::Odometry>;
/// Opaque `pgap/goal` publisher.
pub type pgap_goal_publisher = PubHandle<msg::NavGoal>;
/// Opaque `pgap/cmd_vel` subscriber.
pub type pgap_cmd_vel_subscriber = SubHandle<msg::VelocityCommand>;
/// Opaque `pgap/planner_status` subscriber.
pub type pgap_status_subscriber = SubHandle<msg::PlannerStatus>;
/// Opaque `pgap/drive_state` subscriber.
pub type pgap_drive_state_subscriber = SubHandle<msg::DriveState>;

/// Why a call failed.
#[derive(Debug, Error)]
pub enum FfiError {
    /// A required pointer was null.
    #[error("argument '{0}' is null")]
    Null(&'static str),
    /// An argument is unusable.
    #[error("argument '{name}': {why}")]
    Invalid {
        /// The argument.
        name: &'static str,
        /// What is wrong with it.
        why: String,
    },
    /// The handle belongs to another thread.
    #[error(
        "'{0}' was created on another thread: a handle and its iceoryx2 ports stay on the thread that created them"
    )]
    WrongThread(&'static str),
    /// The handle is in use.
    #[error("{0}")]
    Busy(&'static str),
    /// The sample is not the loaned one.
    #[error("the sample is not the one loaned from this publisher (loan it with the publisher's *_loan first)")]
    NotLoaned,
    /// The message fails the consumers' checks.
    #[error("{type_name} rejected: {why}")]
    InvalidMessage {
        /// The message type.
        type_name: &'static str,
        /// The failed check.
        why: String,
    },
    /// The IPC layer failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A panic was caught.
    #[error("internal error: {0}")]
    Internal(String),
}

impl FfiError {
    /// The `PGAP_ERR_*` code of the error.
    pub fn code(&self) -> c_int {
        match self {
            FfiError::Null(_) => PGAP_ERR_NULL_ARGUMENT,
            FfiError::Invalid { .. } => PGAP_ERR_INVALID_ARGUMENT,
            FfiError::WrongThread(_) => PGAP_ERR_WRONG_THREAD,
            FfiError::Busy(_) => PGAP_ERR_BUSY,
            FfiError::NotLoaned => PGAP_ERR_NOT_LOANED,
            FfiError::InvalidMessage { .. } => PGAP_ERR_INVALID_MESSAGE,
            FfiError::Ipc(_) => PGAP_ERR_IPC,
            FfiError::Internal(_) => PGAP_ERR_INTERNAL,
        }
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(text: &str) {
    // Interior NULs would cut the message short in C; never fail here.
    let c = CString::new(text.replace('\0', " ")).unwrap_or_default();
    let _ = LAST_ERROR.try_with(|e| {
        if let Ok(mut slot) = e.try_borrow_mut() {
            *slot = c;
        }
    });
}

/// Runs `f` as one C entry point: errors become codes and the thread's last error, a panic is
/// caught and reported.
fn entry(f: impl FnOnce() -> Result<(), FfiError>) -> c_int {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => PGAP_OK,
        Ok(Err(e)) => {
            set_last_error(&e.to_string());
            e.code()
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic".to_owned());
            set_last_error(&FfiError::Internal(what).to_string());
            PGAP_ERR_INTERNAL
        }
    }
}

/// Distinct per handle kind, so that a handle of one kind passed where another is expected, or
/// a closed handle, is recognised (best effort: a dangling pointer is still the caller's bug).
const fn magic(type_name: &str, role: u64) -> u64 {
    let b = type_name.as_bytes();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < b.len() {
        h = (h ^ b[i] as u64).wrapping_mul(0x0100_0000_01b3);
        i += 1;
    }
    h ^ role
}

const NODE_MAGIC: u64 = magic("pgap_node", 0);
const CLOSED: u64 = 0xdead_dead_dead_dead;

/// Thread ownership of a handle.
struct Owner(ThreadId);

impl Owner {
    fn here() -> Self {
        Self(std::thread::current().id())
    }

    fn check(&self, what: &'static str) -> Result<(), FfiError> {
        if self.0 == std::thread::current().id() { Ok(()) } else { Err(FfiError::WrongThread(what)) }
    }
}

/// A node: one iceoryx2 node in a domain, and the count of ports opened through it.
// `repr(C)`: the magic is the first field of every handle kind, so a handle of the wrong kind
// is recognised by reading the same offset.
#[repr(C)]
pub struct Node {
    magic: u64,
    owner: Owner,
    ipc: Ipc,
    ports: Rc<Cell<usize>>,
}

/// Keeps a node's port count up to date.
struct PortGuard(Rc<Cell<usize>>);

impl PortGuard {
    fn new(node: &Node) -> Self {
        node.ports.set(node.ports.get() + 1);
        Self(Rc::clone(&node.ports))
    }
}

impl Drop for PortGuard {
    fn drop(&mut self) {
        self.0.set(self.0.get().saturating_sub(1));
    }
}

/// A publisher handle of message type `T`, with at most one sample on loan.
#[repr(C)]
pub struct PubHandle<T: Message> {
    magic: u64,
    owner: Owner,
    loan: Option<Loan<T>>,
    publisher: Publisher<T>,
    _node: PortGuard,
}

/// A subscriber handle of message type `T`.
#[repr(C)]
pub struct SubHandle<T: Message> {
    magic: u64,
    owner: Owner,
    subscriber: Subscriber<T>,
    _node: PortGuard,
}

// The magic check reads the first field of any handle kind.
const _: () = {
    assert!(core::mem::offset_of!(Node, magic) == 0);
    assert!(core::mem::offset_of!(PubHandle<msg::LaserScan>, magic) == 0);
    assert!(core::mem::offset_of!(PubHandle<msg::NavGoal>, magic) == 0);
    assert!(core::mem::offset_of!(SubHandle<msg::VelocityCommand>, magic) == 0);
    assert!(core::mem::offset_of!(SubHandle<msg::PlannerStatus>, magic) == 0);
};

trait Handle {
    const WHAT: &'static str;
    fn owner(&self) -> &Owner;
}

impl Handle for Node {
    const WHAT: &'static str = "node";
    fn owner(&self) -> &Owner {
        &self.owner
    }
}

impl<T: Message> PubHandle<T> {
    const MAGIC: u64 = magic(T::TYPE_NAME, 1);
}

impl<T: Message> SubHandle<T> {
    const MAGIC: u64 = magic(T::TYPE_NAME, 2);
}

impl<T: Message> Handle for PubHandle<T> {
    const WHAT: &'static str = "publisher";
    fn owner(&self) -> &Owner {
        &self.owner
    }
}

impl<T: Message> Handle for SubHandle<T> {
    const WHAT: &'static str = "subscriber";
    fn owner(&self) -> &Owner {
        &self.owner
    }
}

/// Checks a handle pointer and borrows it.
///
/// # Safety
/// `p` is null or points to memory at least as large as `H` that the caller may read (a handle
/// this library returned, or a mistake the magic check catches on a best-effort basis).
unsafe fn handle<'a, H: Handle>(p: *mut H, expected_magic: u64) -> Result<&'a mut H, FfiError> {
    if p.is_null() {
        return Err(FfiError::Null(H::WHAT));
    }
    if !p.is_aligned() {
        return Err(FfiError::Invalid { name: H::WHAT, why: "misaligned handle pointer".into() });
    }
    // Every handle kind is `repr(C)` with its magic first: read it as a plain u64 before taking
    // a reference of type `H`, so that a handle of another kind is never viewed as an `H`.
    // SAFETY: non-null and aligned; the caller passes a pointer this library handed out.
    let magic = unsafe { p.cast::<u64>().read() };
    if magic != expected_magic {
        return Err(FfiError::Invalid {
            name: H::WHAT,
            why: "not a live handle of this kind (closed already, or a handle of another kind)".into(),
        });
    }
    // SAFETY: the magic says `p` is a live `H` from this library.
    let h = unsafe { &mut *p };
    h.owner().check(H::WHAT)?;
    Ok(h)
}

/// A writable, aligned out-pointer.
fn out_ptr<T>(p: *mut T, name: &'static str) -> Result<*mut T, FfiError> {
    if p.is_null() {
        Err(FfiError::Null(name))
    } else if !p.is_aligned() {
        Err(FfiError::Invalid { name, why: "misaligned pointer".into() })
    } else {
        Ok(p)
    }
}

/// A readable, aligned in-pointer.
fn in_ref<'a, T>(p: *const T, name: &'static str) -> Result<&'a T, FfiError> {
    let p = out_ptr(p.cast_mut(), name)?;
    // SAFETY: non-null and aligned; the caller passes a valid struct of the header's type.
    Ok(unsafe { &*p })
}

/// An optional C string (null: `None`) as UTF-8.
fn opt_str(p: *const c_char, name: &'static str) -> Result<Option<String>, FfiError> {
    if p.is_null() {
        return Ok(None);
    }
    // SAFETY: non-null; the caller passes a NUL-terminated string.
    let s = unsafe { CStr::from_ptr(p) };
    let s = s.to_str().map_err(|_| FfiError::Invalid { name, why: "not valid UTF-8".into() })?;
    Ok(Some(s.to_owned()))
}

/// The checks every consumer applies to a message of this type ([`interfaces::validate`]).
trait Checked: Message {
    fn check(&self) -> Result<(), String>;
}

impl Checked for msg::LaserScan {
    fn check(&self) -> Result<(), String> {
        validate::check_scan(self).map_err(|e| e.to_string())
    }
}

impl Checked for msg::Odometry {
    fn check(&self) -> Result<(), String> {
        validate::check_odometry(self).map_err(|e| e.to_string())
    }
}

impl Checked for msg::NavGoal {
    fn check(&self) -> Result<(), String> {
        validate::check_goal(self).map(|_| ()).map_err(|e| e.to_string())
    }
}

fn check_message<T: Checked>(m: &T) -> Result<(), FfiError> {
    m.check().map_err(|why| FfiError::InvalidMessage { type_name: T::TYPE_NAME, why })
}

fn set_count(p: *mut u32, n: usize) {
    if !p.is_null() && p.is_aligned() {
        // SAFETY: non-null, aligned, the caller's writable counter.
        unsafe { *p = u32::try_from(n).unwrap_or(u32::MAX) };
    }
}

// ---------------------------------------------------------------------------------------------
// Generic implementations behind the typed entry points.

unsafe fn publisher_create<T: Message>(
    node: *mut pgap_node,
    topic: &Topic<T>,
    out: *mut *mut PubHandle<T>,
) -> Result<(), FfiError> {
    let out = out_ptr(out, "out")?;
    // SAFETY: forwarded from the caller.
    let node = unsafe { handle(node, NODE_MAGIC)? };
    let publisher = node.ipc.publisher(topic)?;
    let h = Box::new(PubHandle {
        magic: PubHandle::<T>::MAGIC,
        owner: Owner::here(),
        loan: None,
        publisher,
        _node: PortGuard::new(node),
    });
    // SAFETY: `out` is non-null and aligned.
    unsafe { *out = Box::into_raw(h) };
    Ok(())
}

unsafe fn publisher_destroy<T: Message>(p: *mut PubHandle<T>) -> Result<(), FfiError> {
    // SAFETY: forwarded from the caller.
    let h = unsafe { handle(p, PubHandle::<T>::MAGIC)? };
    h.magic = CLOSED;
    // SAFETY: `p` came from `Box::into_raw` in `publisher_create` and is live (magic checked).
    drop(unsafe { Box::from_raw(p) });
    Ok(())
}

unsafe fn loan<T: Message>(p: *mut PubHandle<T>, sample: *mut *mut T) -> Result<(), FfiError> {
    let sample = out_ptr(sample, "sample")?;
    // SAFETY: forwarded from the caller.
    let h = unsafe { handle(p, PubHandle::<T>::MAGIC)? };
    if h.loan.is_some() {
        return Err(FfiError::Busy("a sample is already loaned from this publisher: publish or discard it first"));
    }
    let loan = h.loan.insert(h.publisher.loan()?);
    // SAFETY: `sample` is non-null and aligned.
    unsafe { *sample = ptr::from_mut(loan.payload_mut()) };
    Ok(())
}

/// Takes the loan if `sample` is its payload.
fn take_loan<T: Message>(
    h: &mut PubHandle<T>,
    sample: *mut T,
    keep_if: impl FnOnce(&T) -> Result<(), FfiError>,
) -> Result<Loan<T>, FfiError> {
    if sample.is_null() {
        return Err(FfiError::Null("sample"));
    }
    let Some(loan) = h.loan.as_mut() else { return Err(FfiError::NotLoaned) };
    if !ptr::eq(ptr::from_mut(loan.payload_mut()), sample) {
        return Err(FfiError::NotLoaned);
    }
    keep_if(loan.payload_mut())?;
    h.loan.take().ok_or(FfiError::NotLoaned)
}

unsafe fn publish_loaned<T: Checked>(
    p: *mut PubHandle<T>,
    sample: *mut T,
    delivered: *mut u32,
) -> Result<(), FfiError> {
    // SAFETY: forwarded from the caller.
    let h = unsafe { handle(p, PubHandle::<T>::MAGIC)? };
    // A message that fails the checks stays on loan: the caller may fix it or discard it.
    let loan = take_loan(h, sample, |m| check_message(m))?;
    let n = h.publisher.send(loan)?;
    set_count(delivered, n);
    Ok(())
}

unsafe fn discard<T: Message>(p: *mut PubHandle<T>, sample: *mut T) -> Result<(), FfiError> {
    // SAFETY: forwarded from the caller.
    let h = unsafe { handle(p, PubHandle::<T>::MAGIC)? };
    drop(take_loan(h, sample, |_| Ok(()))?);
    Ok(())
}

unsafe fn publish_copy<T: Checked>(p: *mut PubHandle<T>, msg: *const T, delivered: *mut u32) -> Result<(), FfiError> {
    let msg = in_ref(msg, "message")?;
    // SAFETY: forwarded from the caller.
    let h = unsafe { handle(p, PubHandle::<T>::MAGIC)? };
    check_message(msg)?;
    let n = h.publisher.publish(msg)?;
    set_count(delivered, n);
    Ok(())
}

unsafe fn subscriber_create<T: Message>(
    node: *mut pgap_node,
    topic: &Topic<T>,
    out: *mut *mut SubHandle<T>,
) -> Result<(), FfiError> {
    let out = out_ptr(out, "out")?;
    // SAFETY: forwarded from the caller.
    let node = unsafe { handle(node, NODE_MAGIC)? };
    let subscriber = node.ipc.subscriber(topic)?;
    let h = Box::new(SubHandle {
        magic: SubHandle::<T>::MAGIC,
        owner: Owner::here(),
        subscriber,
        _node: PortGuard::new(node),
    });
    // SAFETY: `out` is non-null and aligned.
    unsafe { *out = Box::into_raw(h) };
    Ok(())
}

unsafe fn subscriber_destroy<T: Message>(p: *mut SubHandle<T>) -> Result<(), FfiError> {
    // SAFETY: forwarded from the caller.
    let h = unsafe { handle(p, SubHandle::<T>::MAGIC)? };
    h.magic = CLOSED;
    // SAFETY: `p` came from `Box::into_raw` in `subscriber_create` and is live (magic checked).
    drop(unsafe { Box::from_raw(p) });
    Ok(())
}

unsafe fn latest<T: Message>(p: *mut SubHandle<T>, out: *mut T, received: *mut u32) -> Result<(), FfiError> {
    let out = out_ptr(out, "out")?;
    let received = out_ptr(received, "received")?;
    // SAFETY: forwarded from the caller.
    let h = unsafe { handle(p, SubHandle::<T>::MAGIC)? };
    let n = h.subscriber.drain(|m| {
        // SAFETY: `out` is non-null and aligned, the caller's writable struct.
        unsafe { *out = *m };
    })?;
    // SAFETY: `received` is non-null and aligned.
    unsafe { *received = u32::try_from(n).unwrap_or(u32::MAX) };
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The C entry points (declared in include/pgap.h in the same order).

/// The message of the last failed call on this thread ("" if none failed yet). The string stays
/// valid until the next failing call on the same thread.
#[unsafe(no_mangle)]
pub extern "C" fn pgap_last_error_message() -> *const c_char {
    catch_unwind(|| LAST_ERROR.try_with(|e| e.try_borrow().map(|s| s.as_ptr()).ok()).ok().flatten())
        .ok()
        .flatten()
        .unwrap_or(c"".as_ptr())
}

/// The name of a `PGAP_*` code ("PGAP_ERR_NULL_ARGUMENT", ...), "PGAP_ERR_UNKNOWN" for others.
#[unsafe(no_mangle)]
pub extern "C" fn pgap_error_name(code: c_int) -> *const c_char {
    let name = match code {
        PGAP_OK => c"PGAP_OK",
        PGAP_ERR_NULL_ARGUMENT => c"PGAP_ERR_NULL_ARGUMENT",
        PGAP_ERR_INVALID_ARGUMENT => c"PGAP_ERR_INVALID_ARGUMENT",
        PGAP_ERR_WRONG_THREAD => c"PGAP_ERR_WRONG_THREAD",
        PGAP_ERR_BUSY => c"PGAP_ERR_BUSY",
        PGAP_ERR_NOT_LOANED => c"PGAP_ERR_NOT_LOANED",
        PGAP_ERR_INVALID_MESSAGE => c"PGAP_ERR_INVALID_MESSAGE",
        PGAP_ERR_IPC => c"PGAP_ERR_IPC",
        PGAP_ERR_INTERNAL => c"PGAP_ERR_INTERNAL",
        _ => c"PGAP_ERR_UNKNOWN",
    };
    name.as_ptr()
}

/// Nanoseconds on `CLOCK_REALTIME`: the clock of every `stamp_ns` in deployment.
#[unsafe(no_mangle)]
pub extern "C" fn pgap_now_ns() -> u64 {
    catch_unwind(interfaces::clock::wall_now_ns).unwrap_or(0)
}

/// Joins a domain as node `node_name`. `domain` and `root_path` may be null: then `PGAP_DOMAIN`
/// and `PGAP_IPC_ROOT` from the environment, else the defaults (domain "pgap", root
/// `$XDG_RUNTIME_DIR/pgap/<domain>` or `/run/pgap/<domain>`).
///
/// # Safety
/// The strings are null or NUL-terminated; `out` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_node_open(
    domain: *const c_char,
    root_path: *const c_char,
    node_name: *const c_char,
    out: *mut *mut pgap_node,
) -> c_int {
    entry(|| {
        let out = out_ptr(out, "out")?;
        let name = opt_str(node_name, "node_name")?.ok_or(FfiError::Null("node_name"))?;
        let args = DomainArgs {
            domain: opt_str(domain, "domain")?,
            ipc_root: opt_str(root_path, "root_path")?.map(PathBuf::from),
        };
        let domain = args.resolve(&IpcConfig::default())?;
        let ipc = Ipc::open(&domain, &name)?;
        let node = Box::new(Node { magic: NODE_MAGIC, owner: Owner::here(), ipc, ports: Rc::new(Cell::new(0)) });
        // SAFETY: `out` is non-null and aligned.
        unsafe { *out = Box::into_raw(node) };
        Ok(())
    })
}

/// Leaves the domain. Fails with `PGAP_ERR_BUSY` while publishers or subscribers of the node are
/// open (destroy them first).
///
/// # Safety
/// `node` is null or a handle from [`pgap_node_open`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_node_close(node: *mut pgap_node) -> c_int {
    entry(|| {
        // SAFETY: forwarded from the caller.
        let h = unsafe { handle(node, NODE_MAGIC)? };
        if h.ports.get() > 0 {
            return Err(FfiError::Busy("the node still has open publishers or subscribers: destroy them first"));
        }
        h.magic = CLOSED;
        // SAFETY: from `Box::into_raw` in `pgap_node_open`, live (magic checked).
        drop(unsafe { Box::from_raw(node) });
        Ok(())
    })
}

/// A publisher of `pgap/scan` with the project's QoS and type name.
///
/// # Safety
/// `node` is null or a live node; `out` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_scan_publisher_create(node: *mut pgap_node, out: *mut *mut pgap_scan_publisher) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publisher_create(node, &topics::SCAN, out) })
}

/// Destroys a scan publisher (a loaned sample is returned unsent).
///
/// # Safety
/// `publisher` is null or a live scan publisher.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_scan_publisher_destroy(publisher: *mut pgap_scan_publisher) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publisher_destroy(publisher) })
}

/// Loans a scan in shared memory, zero-initialised (`beam_count` 0); fill it and publish it with
/// [`pgap_scan_publish`] or return it with [`pgap_scan_discard`]. One loan at a time.
///
/// # Safety
/// `publisher` is null or a live scan publisher; `sample` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_scan_loan(
    publisher: *mut pgap_scan_publisher,
    sample: *mut *mut pgap_LaserScan,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { loan(publisher, sample) })
}

/// Publishes the loaned scan after the planner's header checks (`beam_count` 1..=PGAP_MAX_BEAMS,
/// positive increment, at most a full turn, range limits, finite mount pose). A scan that fails
/// them is not sent and stays on loan (`PGAP_ERR_INVALID_MESSAGE`). `delivered` (may be null)
/// receives the number of subscribers reached.
///
/// # Safety
/// `publisher` is null or a live scan publisher; `sample` is its loaned sample; `delivered` is
/// null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_scan_publish(
    publisher: *mut pgap_scan_publisher,
    sample: *mut pgap_LaserScan,
    delivered: *mut u32,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publish_loaned(publisher, sample, delivered) })
}

/// Returns the loaned scan unsent.
///
/// # Safety
/// `publisher` is null or a live scan publisher.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_scan_discard(publisher: *mut pgap_scan_publisher, sample: *mut pgap_LaserScan) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { discard(publisher, sample) })
}

/// A publisher of `pgap/odom` with the project's QoS and type name.
///
/// # Safety
/// `node` is null or a live node; `out` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_odom_publisher_create(node: *mut pgap_node, out: *mut *mut pgap_odom_publisher) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publisher_create(node, &topics::ODOM, out) })
}

/// Destroys an odometry publisher.
///
/// # Safety
/// `publisher` is null or a live odometry publisher.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_odom_publisher_destroy(publisher: *mut pgap_odom_publisher) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publisher_destroy(publisher) })
}

/// Loans an odometry message in shared memory (zeroed); see [`pgap_scan_loan`].
///
/// # Safety
/// `publisher` is null or a live odometry publisher; `sample` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_odom_loan(publisher: *mut pgap_odom_publisher, sample: *mut *mut pgap_Odometry) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { loan(publisher, sample) })
}

/// Publishes the loaned odometry message (finite pose and twist, else it stays on loan).
///
/// # Safety
/// As [`pgap_scan_publish`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_odom_publish(
    publisher: *mut pgap_odom_publisher,
    sample: *mut pgap_Odometry,
    delivered: *mut u32,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publish_loaned(publisher, sample, delivered) })
}

/// Returns the loaned odometry message unsent.
///
/// # Safety
/// `publisher` is null or a live odometry publisher.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_odom_discard(publisher: *mut pgap_odom_publisher, sample: *mut pgap_Odometry) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { discard(publisher, sample) })
}

/// Publishes a copy of `odom` (a small message: no loan needed).
///
/// # Safety
/// `publisher` is null or a live odometry publisher; `odom` is null or readable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_odom_publish_copy(
    publisher: *mut pgap_odom_publisher,
    odom: *const pgap_Odometry,
    delivered: *mut u32,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publish_copy(publisher, odom, delivered) })
}

/// A publisher of `pgap/goal`.
///
/// # Safety
/// `node` is null or a live node; `out` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_goal_publisher_create(node: *mut pgap_node, out: *mut *mut pgap_goal_publisher) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publisher_create(node, &topics::GOAL, out) })
}

/// Destroys a goal publisher.
///
/// # Safety
/// `publisher` is null or a live goal publisher.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_goal_publisher_destroy(publisher: *mut pgap_goal_publisher) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publisher_destroy(publisher) })
}

/// Sends a goal or a cancellation after the planner's checks (known command, non-zero id for
/// PGAP_GOAL_NAVIGATE, finite position, tolerance, a known `frame`).
///
/// # Safety
/// `publisher` is null or a live goal publisher; `goal` is null or readable; `delivered` is null
/// or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_goal_send(
    publisher: *mut pgap_goal_publisher,
    goal: *const pgap_NavGoal,
    delivered: *mut u32,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { publish_copy(publisher, goal, delivered) })
}

/// A subscriber of `pgap/cmd_vel`.
///
/// # Safety
/// `node` is null or a live node; `out` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_cmd_vel_subscriber_create(
    node: *mut pgap_node,
    out: *mut *mut pgap_cmd_vel_subscriber,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { subscriber_create(node, &topics::CMD_VEL, out) })
}

/// Destroys a `pgap/cmd_vel` subscriber.
///
/// # Safety
/// `subscriber` is null or a live cmd_vel subscriber.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_cmd_vel_subscriber_destroy(subscriber: *mut pgap_cmd_vel_subscriber) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { subscriber_destroy(subscriber) })
}

/// Takes every buffered command, copies the newest into `out` and stores their number in
/// `received` (0: nothing new, `out` untouched). Never blocks.
///
/// # Safety
/// `subscriber` is null or a live cmd_vel subscriber; `out` and `received` are null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_cmd_vel_latest(
    subscriber: *mut pgap_cmd_vel_subscriber,
    out: *mut pgap_VelocityCommand,
    received: *mut u32,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { latest(subscriber, out, received) })
}

/// A subscriber of `pgap/planner_status`.
///
/// # Safety
/// `node` is null or a live node; `out` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_status_subscriber_create(
    node: *mut pgap_node,
    out: *mut *mut pgap_status_subscriber,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { subscriber_create(node, &topics::PLANNER_STATUS, out) })
}

/// Destroys a `pgap/planner_status` subscriber.
///
/// # Safety
/// `subscriber` is null or a live status subscriber.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_status_subscriber_destroy(subscriber: *mut pgap_status_subscriber) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { subscriber_destroy(subscriber) })
}

/// As [`pgap_cmd_vel_latest`], for the planner's status.
///
/// # Safety
/// `subscriber` is null or a live status subscriber; `out` and `received` are null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_status_latest(
    subscriber: *mut pgap_status_subscriber,
    out: *mut pgap_PlannerStatus,
    received: *mut u32,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { latest(subscriber, out, received) })
}

/// A subscriber of `pgap/drive_state`.
///
/// # Safety
/// `node` is null or a live node; `out` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_drive_state_subscriber_create(
    node: *mut pgap_node,
    out: *mut *mut pgap_drive_state_subscriber,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { subscriber_create(node, &topics::DRIVE_STATE, out) })
}

/// Destroys a `pgap/drive_state` subscriber.
///
/// # Safety
/// `subscriber` is null or a live drive-state subscriber.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_drive_state_subscriber_destroy(subscriber: *mut pgap_drive_state_subscriber) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { subscriber_destroy(subscriber) })
}

/// As [`pgap_cmd_vel_latest`], for the driver shim's state.
///
/// # Safety
/// `subscriber` is null or a live drive-state subscriber; `out` and `received` are null or
/// writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgap_drive_state_latest(
    subscriber: *mut pgap_drive_state_subscriber,
    out: *mut pgap_DriveState,
    received: *mut u32,
) -> c_int {
    // SAFETY: forwarded.
    entry(|| unsafe { latest(subscriber, out, received) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_inside_an_entry_becomes_an_error_code_and_a_message() {
        let rc = entry(|| panic!("boom at {}", 42));
        assert_eq!(rc, PGAP_ERR_INTERNAL);
        // SAFETY: the library returns a valid NUL-terminated string.
        let msg = unsafe { CStr::from_ptr(pgap_last_error_message()) }.to_str().unwrap().to_owned();
        assert_eq!(msg, "internal error: boom at 42");
        // A message with an interior NUL is kept whole, not cut or refused.
        let rc = entry(|| Err(FfiError::Busy("a\0b")));
        assert_eq!(rc, PGAP_ERR_BUSY);
        // SAFETY: as above.
        let msg = unsafe { CStr::from_ptr(pgap_last_error_message()) }.to_str().unwrap().to_owned();
        assert_eq!(msg, "a b");
        assert_eq!(entry(|| Ok(())), PGAP_OK);
    }
}
