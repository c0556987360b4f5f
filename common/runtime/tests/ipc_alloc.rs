//! Which IPC operations allocate (the service loops call them every cycle).

use kestrel_runtime::alloc_count::{allocations, CountingAllocator};
use kestrel_common::config::Mode;
use kestrel_common::samples::{RigState, ServiceKind};
use kestrel_common::topology::{self, Producer, Topic, TopicClass};
use kestrel_runtime::ipc::{Bus, Depth};
use std::time::Duration;

#[global_allocator]
static A: CountingAllocator = CountingAllocator;

fn count<R>(f: impl FnOnce() -> R) -> (u64, R) {
    let a = allocations();
    let r = f();
    (allocations() - a, r)
}

#[test]
fn send_receive_notify_wait_allocate_nothing() {
    let inst = format!("alloc{}", std::process::id());
    let bus = Bus::open(&inst, "t", Mode::Lockstep).unwrap();
    let p = bus.publisher(topology::RIG_STATE).unwrap();
    let s = bus.subscriber(topology::RIG_STATE, Depth::Consumer).unwrap();
    let inbox = bus.inbox_listener(ServiceKind::Rig).unwrap();
    for _ in 0..100 {
        p.send(RigState::default()).unwrap();
        inbox.wait(Duration::from_millis(10)).unwrap();
        s.try_recv().unwrap();
    }
    // A topic that wakes no one: a send without a notify.
    const QUIET: Topic<RigState> = Topic::new("x/quiet", Producer::Service(ServiceKind::Plant), &[], TopicClass::Data, false);
    let p2 = bus.publisher(QUIET).unwrap();
    let _s2 = bus.subscriber(QUIET, Depth::Consumer).unwrap();
    for _ in 0..10 { p2.send(RigState::default()).unwrap(); _s2.try_recv().unwrap(); }
    let (a_quiet, _) = count(|| p2.send(RigState::default()).unwrap());
    println!("send without notify: {a_quiet}");
    let (a_send, _) = count(|| p.send(RigState::default()).unwrap());
    let (a_wait, _) = count(|| inbox.wait(Duration::from_millis(10)).unwrap());
    let (a_recv, _) = count(|| s.try_recv().unwrap());
    let (a_idle, _) = count(|| inbox.wait(Duration::from_millis(1)).unwrap());
    let (a_empty, _) = count(|| s.try_recv().unwrap());
    println!("allocations: send {a_send}, wait {a_wait}, recv {a_recv}, timed-out wait {a_idle}, empty recv {a_empty}");
    drop((p, s, inbox, bus));
    for f in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if f.file_name().to_string_lossy().starts_with(&kestrel_runtime::ipc::prefix_of(&inst)) {
            let _ = std::fs::remove_file(f.path());
        }
    }
    // iceoryx2 0.10 allocates one Arc per loan (see ipc::loans); nothing else may.
    assert_eq!((a_send, a_wait, a_recv, a_idle, a_empty), (1, 0, 0, 0, 0));
}
