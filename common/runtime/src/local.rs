//! The bus of one process: what stands in for iceoryx2 when the tasks of the
//! services run side by side in one thread (`kestrel sim`, `kestrel sweep`,
//! `kestrel replay`, see [`crate::task::Wired`]). Topics are the topology table's,
//! typed the same way; every subscriber has its own queue, and a send copies the
//! sample into each, so delivery is lossless and in order, as lockstep's is. Nothing
//! is shared between threads (`Rc`, `RefCell`), and once the queues have grown to
//! what a tick puts in them a send allocates nothing.

use kestrel_common::topology::{Sample, Topic};
use std::any::Any;
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

type Queue<T> = Rc<RefCell<VecDeque<T>>>;

/// Every subscriber queue of one topic.
struct Subscribers<T> {
    queues: RefCell<Vec<Queue<T>>>,
}

/// The topics of one process, by name.
#[derive(Default)]
pub struct LocalBus {
    topics: RefCell<Vec<(&'static str, Rc<dyn Any>)>>,
}

impl LocalBus {
    pub fn new() -> Self {
        Self::default()
    }

    fn subscribers<T: Sample>(&self, topic: Topic<T>) -> Rc<Subscribers<T>> {
        let mut topics = self.topics.borrow_mut();
        if let Some((_, s)) = topics.iter().find(|(name, _)| *name == topic.name) {
            // The table gives every topic one sample type, so a name is a type.
            return s.clone().downcast::<Subscribers<T>>().expect("a topic has the one sample type of its declaration");
        }
        let s = Rc::new(Subscribers::<T> { queues: RefCell::new(Vec::new()) });
        topics.push((topic.name, s.clone()));
        s
    }

    /// A publisher on `topic`: it reaches the subscribers made before and after it.
    pub fn publisher<T: Sample>(&self, topic: Topic<T>) -> LocalPub<T> {
        LocalPub { subscribers: self.subscribers(topic) }
    }

    /// A subscriber on `topic`, with a queue of its own.
    pub fn subscriber<T: Sample>(&self, topic: Topic<T>) -> LocalSub<T> {
        // A few ticks' worth from the start: a tick puts one sample in.
        let queue: Queue<T> = Rc::new(RefCell::new(VecDeque::with_capacity(8)));
        self.subscribers(topic).queues.borrow_mut().push(queue.clone());
        LocalSub { queue }
    }
}

pub struct LocalPub<T> {
    subscribers: Rc<Subscribers<T>>,
}

impl<T: Sample> LocalPub<T> {
    /// Queue a copy for every subscriber. Unlike the bus, it stamps no pub_mono_ns:
    /// one process in lockstep has only ticks (and a clock read per sample would be
    /// a good part of a tick's cost).
    pub fn send(&self, v: T) {
        for q in self.subscribers.queues.borrow().iter() {
            q.borrow_mut().push_back(v);
        }
    }
}

pub struct LocalSub<T> {
    queue: Queue<T>,
}

impl<T: Copy> LocalSub<T> {
    /// The oldest sample not yet taken.
    pub fn try_recv(&self) -> Option<T> {
        self.queue.borrow_mut().pop_front()
    }

    /// The newest sample, dropping the ones before it.
    pub fn latest(&self) -> Option<T> {
        let mut q = self.queue.borrow_mut();
        let last = q.back().copied();
        q.clear();
        last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::samples::Header;
    use kestrel_common::topology;

    #[test]
    fn every_subscriber_gets_every_sample_in_order_whenever_it_subscribed() {
        let bus = LocalBus::new();
        let early = bus.subscriber(topology::ACTUATOR);
        let publisher = bus.publisher(topology::ACTUATOR);
        let late = bus.subscriber(topology::ACTUATOR);
        let other = bus.subscriber(topology::IMU_SAMPLE);
        for k in 0..3 {
            publisher.send(kestrel_common::samples::ActuatorCommand { header: Header::at_tick(k, 2_000_000), ..Default::default() });
        }
        let seqs = |s: &LocalSub<kestrel_common::samples::ActuatorCommand>| std::iter::from_fn(|| s.try_recv()).map(|a| a.header.seq).collect::<Vec<_>>();
        assert_eq!(seqs(&early), [0, 1, 2]);
        assert_eq!(seqs(&late), [0, 1, 2]);
        assert!(other.try_recv().is_none(), "another topic's queue is its own");
        publisher.send(Default::default());
        publisher.send(kestrel_common::samples::ActuatorCommand { header: Header::at_tick(9, 2_000_000), ..Default::default() });
        assert_eq!(early.latest().map(|a| a.header.seq), Some(9));
        assert!(early.try_recv().is_none(), "latest took the older ones too");
    }
}
