//! Real-time support: a counting global allocator with a reserved pool, and the optional
//! process set-up (locked memory, SCHED_FIFO priority, CPU affinity).
//!
//! # Allocation accounting
//! [`RtAllocator`] counts, per thread, every allocation that reaches the system heap. A daemon
//! reads the counter around its whole cycle (receive, plan, publish) and reports the difference.
//!
//! iceoryx2 allocates the small shared state of each loaned sample (one allocation per
//! `loan`, freed on `send`); no public API avoids it. A thread that calls
//! [`use_reserved_pool`] has such small allocations served from a fixed pool of blocks that lives
//! in the binary's static memory (reserved, and locked by `mlockall`, at start-up) instead of the
//! heap: an O(1) lock-free bitmap, no system call, no heap growth. Those are counted separately
//! ([`thread_pool_allocs`]), so the report stays honest: heap allocations must be zero after
//! warm-up; pool allocations are bounded and reused.
//!
//! The pool would hide any other small allocation of the cycle (a stray `format!`), so the IPC
//! layer also counts, per thread, the samples it loans ([`thread_loans`], counted at the loan
//! itself): after warm-up a cycle's pool allocations must equal its loans, exactly.

use core::alloc::{GlobalAlloc, Layout};
use core::cell::{Cell, UnsafeCell};
use core::sync::atomic::{AtomicU64, Ordering};
use std::alloc::System;

/// Size of one pool block \[bytes\]; larger requests go to the heap.
pub const POOL_BLOCK_SIZE: usize = 256;
/// Alignment of every pool block \[bytes\].
pub const POOL_BLOCK_ALIGN: usize = 64;
const POOL_WORDS: usize = 4;
/// Number of pool blocks.
pub const POOL_BLOCKS: usize = POOL_WORDS * 64;

#[repr(C, align(64))]
struct Block(UnsafeCell<[u8; POOL_BLOCK_SIZE]>);

struct Pool {
    blocks: [Block; POOL_BLOCKS],
    used: [AtomicU64; POOL_WORDS],
}

// SAFETY: a block is handed to at most one owner at a time, guarded by the atomic bitmap.
unsafe impl Sync for Pool {}

static POOL: Pool = Pool {
    blocks: [const { Block(UnsafeCell::new([0; POOL_BLOCK_SIZE])) }; POOL_BLOCKS],
    used: [const { AtomicU64::new(0) }; POOL_WORDS],
};

impl Pool {
    fn contains(&self, ptr: *mut u8) -> bool {
        let start = self.blocks.as_ptr() as usize;
        let p = ptr as usize;
        p >= start && p < start + POOL_BLOCKS * core::mem::size_of::<Block>()
    }

    fn take(&self) -> Option<*mut u8> {
        for (w, word) in self.used.iter().enumerate() {
            let mut cur = word.load(Ordering::Relaxed);
            while cur != u64::MAX {
                let bit = (!cur).trailing_zeros() as usize;
                match word.compare_exchange_weak(cur, cur | (1 << bit), Ordering::Acquire, Ordering::Relaxed) {
                    Ok(_) => return Some(self.blocks[w * 64 + bit].0.get().cast()),
                    Err(now) => cur = now,
                }
            }
        }
        None
    }

    fn give(&self, ptr: *mut u8) {
        let index = (ptr as usize - self.blocks.as_ptr() as usize) / core::mem::size_of::<Block>();
        self.used[index / 64].fetch_and(!(1 << (index % 64)), Ordering::Release);
    }

    fn fits(layout: Layout) -> bool {
        layout.size() <= POOL_BLOCK_SIZE && layout.align() <= POOL_BLOCK_ALIGN
    }
}

struct ThreadState {
    heap_allocs: Cell<u64>,
    pool_allocs: Cell<u64>,
    loans: Cell<u64>,
    use_pool: Cell<bool>,
}

thread_local! {
    // `const` initialisation and no destructor: access never allocates and works at any time.
    static THREAD: ThreadState = const {
        ThreadState {
            heap_allocs: Cell::new(0),
            pool_allocs: Cell::new(0),
            loans: Cell::new(0),
            use_pool: Cell::new(false),
        }
    };
}

/// Counting global allocator with the reserved pool; install it in every daemon with
/// `#[global_allocator] static ALLOC: RtAllocator = RtAllocator;`.
#[derive(Debug, Default, Clone, Copy)]
pub struct RtAllocator;

impl RtAllocator {
    fn from_pool(layout: Layout) -> Option<*mut u8> {
        if !Pool::fits(layout) {
            return None;
        }
        let wants = THREAD.try_with(|t| t.use_pool.get()).unwrap_or(false);
        if !wants {
            return None;
        }
        let p = POOL.take()?;
        let _ = THREAD.try_with(|t| t.pool_allocs.set(t.pool_allocs.get() + 1));
        Some(p)
    }

    fn count_heap() {
        let _ = THREAD.try_with(|t| t.heap_allocs.set(t.heap_allocs.get() + 1));
    }
}

// SAFETY: every pointer returned is either from `System` or a pool block of sufficient size and
// alignment owned exclusively by the caller until `dealloc`; `dealloc` routes each pointer back
// to where it came from by address.
unsafe impl GlobalAlloc for RtAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if let Some(p) = Self::from_pool(layout) {
            return p;
        }
        Self::count_heap();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if let Some(p) = Self::from_pool(layout) {
            // SAFETY: the block holds at least `layout.size()` bytes.
            unsafe { core::ptr::write_bytes(p, 0, layout.size()) };
            return p;
        }
        Self::count_heap();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if POOL.contains(ptr) {
            POOL.give(ptr);
        } else {
            // SAFETY: not a pool block, so it came from `System` with this layout.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if POOL.contains(ptr) {
            // SAFETY: `layout.align()` is valid and `new_size` was checked by the caller.
            let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
            // SAFETY: same contract as `alloc`.
            let new = unsafe { self.alloc(new_layout) };
            if !new.is_null() {
                // SAFETY: both regions are valid for the smaller of the two sizes.
                unsafe { core::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size)) };
                POOL.give(ptr);
            }
            return new;
        }
        Self::count_heap();
        // SAFETY: `ptr` came from `System` with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Heap allocations made by the calling thread so far.
pub fn thread_heap_allocs() -> u64 {
    THREAD.try_with(|t| t.heap_allocs.get()).unwrap_or(0)
}

/// Pool allocations made by the calling thread so far.
pub fn thread_pool_allocs() -> u64 {
    THREAD.try_with(|t| t.pool_allocs.get()).unwrap_or(0)
}

/// Samples the calling thread loaned from iceoryx2 so far (through `interfaces::ipc`).
pub fn thread_loans() -> u64 {
    THREAD.try_with(|t| t.loans.get()).unwrap_or(0)
}

/// Counts one loaned sample on the calling thread; called by `interfaces::ipc` at every
/// successful loan, where iceoryx2 makes its one small allocation.
pub(crate) fn count_loan() {
    let _ = THREAD.try_with(|t| t.loans.set(t.loans.get() + 1));
}

/// Serves the calling thread's small allocations from the reserved pool from now on.
pub fn use_reserved_pool() {
    let _ = THREAD.try_with(|t| t.use_pool.set(true));
}

/// Pool blocks currently handed out (all threads).
pub fn pool_blocks_in_use() -> u32 {
    POOL.used.iter().map(|w| w.load(Ordering::Relaxed).count_ones()).sum()
}

/// Allocation counts of the calling thread over a window, e.g. one cycle.
#[derive(Debug, Clone, Copy)]
pub struct AllocWindow {
    heap: u64,
    pool: u64,
    loans: u64,
}

impl AllocWindow {
    /// Starts a window now.
    pub fn start() -> Self {
        Self { heap: thread_heap_allocs(), pool: thread_pool_allocs(), loans: thread_loans() }
    }

    /// Heap allocations of this thread since the window started.
    pub fn heap_allocs(&self) -> u64 {
        thread_heap_allocs() - self.heap
    }

    /// Pool allocations of this thread since the window started.
    pub fn pool_allocs(&self) -> u64 {
        thread_pool_allocs() - self.pool
    }

    /// Samples this thread loaned since the window started.
    pub fn loans(&self) -> u64 {
        thread_loans() - self.loans
    }
}

/// Warm-up of each daemon's real-time loop \[cycles\], in one place: first-use initialisation in
/// iceoryx2, the allocator and the OS (page faults) happens in the first cycles, so their
/// allocations and times are not held against the cycle. The planner's value is also the rule by
/// which `sim-feeder` reads its statuses; the shim's control loop runs at a higher rate and its
/// back ends open lazily, so it waits longer, and so does the simulator's step at that rate.
pub mod warmup {
    /// planner-service's planning cycle.
    pub const PLANNER: u64 = 20;
    /// driver-shim's control cycle.
    pub const DRIVER_SHIM: u64 = 100;
    /// `sim-feeder serve`'s simulation step (100 Hz by default, like the shim's cycle).
    pub const SIM: u64 = 100;
}

/// A daemon's cycle figures: cycles run, worst cycle time, overruns, heap and pool allocations,
/// with the warm-up rule applied once here. Plain counters, updated in the cycle without
/// allocating.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleStats {
    /// Cycles excluded from the after-warm-up figures (one of [`warmup`]).
    pub warmup_cycles: u64,
    /// Cycles run since start, the last one included.
    pub cycles: u64,
    /// Longest cycle since start \[ns\].
    pub worst_ns: u64,
    /// Longest cycle after warm-up \[ns\].
    pub worst_after_warmup_ns: u64,
    /// Cycles longer than the period, and periods skipped.
    pub overruns: u64,
    /// Heap allocations in all cycles after warm-up.
    pub heap_after_warmup: u64,
    /// Most heap allocations in one cycle after warm-up.
    pub worst_cycle_heap: u64,
    /// Reserved-pool allocations in all cycles.
    pub pool_allocs: u64,
}

/// What one cycle did, for [`CycleStats::record`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleSample {
    /// Its duration \[ns\].
    pub duration_ns: u64,
    /// Whether it took longer than its period.
    pub overran: bool,
    /// Periods the timer skipped before it.
    pub skipped: u64,
    /// Heap allocations.
    pub heap: u64,
    /// Reserved-pool allocations.
    pub pool: u64,
}

impl CycleStats {
    /// Nothing counted yet, with `warmup_cycles` of warm-up.
    pub const fn new(warmup_cycles: u64) -> Self {
        Self {
            warmup_cycles,
            cycles: 0,
            worst_ns: 0,
            worst_after_warmup_ns: 0,
            overruns: 0,
            heap_after_warmup: 0,
            worst_cycle_heap: 0,
            pool_allocs: 0,
        }
    }

    /// Whether cycle number `cycle` (1 = the first) is past a warm-up of `warmup_cycles`: the
    /// one rule, for a daemon's own counters and for a reader of its reported cycle numbers.
    pub const fn is_after_warmup(cycle: u64, warmup_cycles: u64) -> bool {
        cycle > warmup_cycles
    }

    /// Counts one more cycle; true if it is past the warm-up.
    pub fn record(&mut self, c: CycleSample) -> bool {
        self.cycles += 1;
        self.worst_ns = self.worst_ns.max(c.duration_ns);
        self.overruns += u64::from(c.overran) + c.skipped;
        self.pool_allocs += c.pool;
        let after = Self::is_after_warmup(self.cycles, self.warmup_cycles);
        if after {
            self.worst_after_warmup_ns = self.worst_after_warmup_ns.max(c.duration_ns);
            self.heap_after_warmup += c.heap;
            self.worst_cycle_heap = self.worst_cycle_heap.max(c.heap);
        }
        after
    }
}

crate::config_section! {
    /// The `[realtime]` section of a daemon's configuration. Every step is optional and skipped
    /// with a warning when the process lacks the permission (see docs/DEPLOYMENT.md for granting
    /// `CAP_SYS_NICE` / `LimitRTPRIO` and `LimitMEMLOCK` without running as root).
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct RealtimeConfig {
        /// Lock all current and future memory (`mlockall`) so the cycle never page-faults.
        pub lock_memory: bool = false, any;
        /// SCHED_FIFO priority of the cycle thread, 1 to 99; 0 keeps the normal scheduler.
        pub fifo_priority: u8 = 0, closed(0, 99);
        /// CPU the cycle thread is pinned to (below the kernel's CPU_SETSIZE); unset: none.
        pub cpu: Option<usize> = None, right_open(0, libc::CPU_SETSIZE);
    }
}

impl RealtimeConfig {
    /// Applies the set-up to the calling thread (and process, for memory locking). Returns a
    /// warning for every step that could not be done; never fails.
    pub fn apply_to_current_thread(&self) -> Vec<String> {
        let mut warnings = Vec::new();
        if self.lock_memory {
            // SAFETY: plain system call without pointers.
            if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
                warnings.push(format!(
                    "mlockall failed ({}); memory stays pageable (raise LimitMEMLOCK)",
                    std::io::Error::last_os_error()
                ));
            } else {
                prefault_stack();
            }
        }
        if self.fifo_priority > 0 {
            let param = libc::sched_param { sched_priority: self.fifo_priority as i32 };
            // SAFETY: `param` is valid for the call; pthread_self is the calling thread.
            let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
            if rc != 0 {
                warnings.push(format!(
                    "SCHED_FIFO priority {} refused ({}); running with the normal scheduler \
                     (grant LimitRTPRIO or CAP_SYS_NICE)",
                    self.fifo_priority,
                    std::io::Error::from_raw_os_error(rc)
                ));
            }
        }
        if let Some(cpu) = self.cpu {
            // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET indexes it with a bounds
            // check (the range check has already refused a `cpu` beyond CPU_SETSIZE).
            let rc = unsafe {
                let mut set: libc::cpu_set_t = core::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if rc != 0 {
                warnings.push(format!(
                    "pinning to CPU {cpu} failed ({}); the thread may migrate",
                    std::io::Error::last_os_error()
                ));
            }
        }
        warnings
    }
}

/// Touches the stack the cycle will use so that its pages are resident (and locked).
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; 256 * 1024];
    // black_box keeps the writes from being optimised away.
    std::hint::black_box(&mut buf);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pool_blocks_are_reused_and_bounded() {
        let a = POOL.take().unwrap();
        let b = POOL.take().unwrap();
        assert_ne!(a, b);
        assert!(POOL.contains(a) && POOL.contains(b));
        assert_eq!(a as usize % POOL_BLOCK_ALIGN, 0);
        POOL.give(a);
        POOL.give(b);
        assert!(!POOL.contains(core::ptr::null_mut()));
    }

    #[test]
    fn out_of_range_realtime_settings_name_the_field() {
        use crate::params::range_errors;
        let c = RealtimeConfig { fifo_priority: 120, cpu: Some(100_000), ..Default::default() };
        let text: Vec<String> = range_errors(&c, "realtime").iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "realtime.fifo_priority = 120 is out of range: must be within [0, 99]",
                "realtime.cpu = 100000 is out of range: must be within [0, 1024)",
            ]
        );
        assert!(range_errors(&RealtimeConfig { fifo_priority: 99, cpu: Some(0), ..Default::default() }, "").is_empty());
        let back: RealtimeConfig = toml::from_str(&crate::params::annotated_toml(&RealtimeConfig::default())).unwrap();
        assert_eq!(back, RealtimeConfig::default());
    }

    #[test]
    fn cycle_stats_hold_allocations_and_the_worst_time_after_warm_up_only() {
        let mut st = CycleStats::new(2);
        let sample = |duration_ns, heap| CycleSample { duration_ns, heap, pool: 1, ..Default::default() };
        assert!(!st.record(sample(900, 5)));
        assert!(!st.record(CycleSample { overran: true, skipped: 2, ..sample(100, 3) }));
        assert!(st.record(sample(300, 1)));
        assert!(st.record(sample(200, 4)));
        assert_eq!((st.cycles, st.worst_ns, st.worst_after_warmup_ns, st.overruns), (4, 900, 300, 3));
        assert_eq!((st.heap_after_warmup, st.worst_cycle_heap, st.pool_allocs), (5, 4, 4));
        assert!(!CycleStats::is_after_warmup(warmup::PLANNER, warmup::PLANNER));
        assert!(CycleStats::is_after_warmup(warmup::PLANNER + 1, warmup::PLANNER));
    }
}
