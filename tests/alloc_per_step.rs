//! Proves that a control step allocates nothing on the heap, for every
//! controller kind, with and without the optional inputs (the gyro always
//! for a kind that requires it).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector3;
use skyhold_control::{Controller, ControllerKind, StepInput, preset};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only the thread stepping the controller counts: the test harness's
    /// own threads allocate when they like.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn input(k: usize, kind: ControllerKind) -> StepInput {
    let t = k as f64 * 0.01;
    let full = k.is_multiple_of(2);
    let gyro = full || kind.requires_gyro();
    StepInput {
        dt: if k.is_multiple_of(3) { 0.008 } else { 0.012 },
        attitude: Vector3::new(0.1 * t.sin(), 0.05 + 0.02 * t.cos(), 3.1 + 0.1 * t),
        gyro: gyro.then(|| Vector3::new(0.1 * t.cos(), -0.02 * t.sin(), 0.1)),
        airspeed: full.then_some(24.0),
        reference: Vector3::new(0.2, 0.1, 3.0),
        reference_rates: full.then(Vector3::zeros),
    }
}

// One test only: the counter is global, and parallel tests would pollute it.
#[test]
fn steps_allocate_nothing() {
    for kind in ControllerKind::ALL {
        let mut controller = Controller::new(&preset(kind, "default").unwrap()).unwrap();
        let inputs: Vec<StepInput> = (0..500).map(|k| input(k, kind)).collect();
        controller.step(&inputs[0]).unwrap();
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        COUNTING.with(|c| c.set(true));
        let mut last = None;
        for i in &inputs[1..] {
            last = Some(controller.step(i).unwrap());
        }
        COUNTING.with(|c| c.set(false));
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert!(last.unwrap().command.iter().all(|u| u.is_finite()));
        assert_eq!(
            after - before,
            0,
            "{kind:?} allocated {} times in 499 steps",
            after - before
        );
    }
}
