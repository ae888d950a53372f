//! kestrel's own iceoryx2 service type for wake-ups: [`Fast`] is iceoryx2's `ipc::Service`
//! with one associated type changed, its event mechanism.
//!
//! `ipc::Service` signals a listener with a unix datagram (plus a counting bit set in shared
//! memory), so that the listener is a file descriptor a WaitSet can poll; waking a sleeping
//! process that way took 13–27 µs p50 here. [`Fast`] uses iceoryx2-cal's
//! `SemaphoreShmCountingBitSet` instead: the bit set plus a process-shared semaphore (a
//! futex) in shared memory, 3.8–5.8 µs p50 for the same hop (`/work/shared/IOX2-NOTES.md`).
//! What it costs: a semaphore listener has no file descriptor, so it cannot join a WaitSet
//! (the receive loop sleeps on one listener with a timeout, [`crate::receive`]), and
//! processes that only know `ipc::Service` (the PyPI Python and C++ bindings) cannot open
//! its services, so every publisher also notifies an `ipc::Service` event service
//! (`kestrel_types::wake_service_name`).
//!
//! Only event services are opened with this type; the publish-subscribe services stay
//! `ipc::Service`, so every client reads the same samples.
//!
//! Both types keep their nodes in the same place, and a node cleans up a dead one with its
//! own type's event mechanism. So a [`Fast`] node carries [`NODE_SUFFIX`] in its name and
//! `remove_dead_nodes` removes dead ones of that name with this type, before the
//! `ipc::Service` node's creation removes the rest with its own; kestrel's nodes do not
//! clean up when dropped, the `Bus` does, in the same order. What is left: a cleaner of
//! another type at the same moment (a Python client or `iox2` creating its node right after
//! a kestrel process died, or two clean-ups racing) removes a dead fast node with unix-datagram
//! events, which leaves its listeners' semaphores (one small file each in /dev/shm) and sends
//! no dead-notifier event.

use core::fmt::Debug;

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    arc_sync_policy, bag, dynamic_storage, event, hash, monitoring, reactor, resizable_shared_memory, serialize,
    shared_memory, static_storage, zero_copy_connection,
};

/// `ipc::Service` with semaphore events in shared memory (iceoryx2 0.10's
/// `iceoryx2/src/service/ipc.rs`, every type but `Event` copied as it is).
#[derive(Debug, Clone)]
pub struct Fast {}

impl iceoryx2::service::Service for Fast {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    /// The one difference from `ipc::Service`.
    type Event = event::SemaphoreShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<Fast> for Fast {}

/// Ends the name of every [`Fast`] node: `kestrel-estimator` has `kestrel-estimator.wake`.
pub const NODE_SUFFIX: &str = ".wake";

/// Removes the remains of dead [`Fast`] nodes (the semaphores of their listeners, their
/// ports in the event services) with this type; returns (removed, failed). A dead node of
/// the other type, or one whose details cannot be read, is left to the `ipc::Service`
/// node's creation.
pub(crate) fn remove_dead_nodes(config: &Config) -> (u64, u64) {
    let mut dead = Vec::new();
    // A node that cannot be listed is simply not cleaned up here.
    let _ = Node::<Fast>::list(config, |state| {
        if let NodeState::Dead(view) = state
            && view.details().as_ref().is_some_and(|d| d.name().as_str().ends_with(NODE_SUFFIX))
        {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let (mut removed, mut failed) = (0, 0);
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => removed += 1,
            Err(_) => failed += 1,
        }
    }
    (removed, failed)
}
