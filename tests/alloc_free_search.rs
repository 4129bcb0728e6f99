//! The exhaustive search allocates nothing per node: a whole solve performs a
//! small, fixed number of allocations (evaluator tables, lattice, the returned
//! plan), however many nodes it visits.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use castaway::planners::exhaustive::Exhaustive;
use castaway::planners::lattice::LatticeSettings;
use castaway::planners::{Budget, Planner};
use castaway::scenario::Scenario;
use castaway::sim::{run_mission, MissionOptions};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn exhaustive_allocations_do_not_grow_with_nodes() {
    let mut scenario = Scenario::default();
    scenario.castaways.count = 5;
    scenario.fleet.count = 3;
    let loaded = scenario
        .prepare("alloc.toml", std::path::Path::new("."))
        .unwrap();
    let solver =
        castaway::planners::SolverConfig::resolve("greedy", std::path::Path::new("solvers"))
            .unwrap();
    let out = run_mission(
        &loaded,
        &solver,
        MissionOptions {
            steps: Some(12),
            capture_every: Some(4),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(!out.problems.is_empty());
    let mut ex = Exhaustive::new(LatticeSettings::default());
    // Warm the planner's buffers once.
    ex.plan(&out.problems[0], &Budget::unlimited()).unwrap();
    for p in &out.problems {
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        let plan = ex.plan(p, &Budget::unlimited()).unwrap();
        let used = ALLOCATIONS.load(Ordering::Relaxed) - before;
        assert!(
            plan.stats.nodes > 1000,
            "too small a search to tell: {}",
            plan.stats.nodes
        );
        assert!(
            used <= 12,
            "{used} allocations for {} nodes",
            plan.stats.nodes
        );
    }
}
