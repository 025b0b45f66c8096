//! Events in the order they arrived.
//!
//! dora's `EventStream::recv` / `recv_timeout` hand out queued events round-robin across inputs
//! (its fairness scheduler), so a node that fell behind sees, say, the trigger queued last before
//! the frames queued before it. Stages whose meaning depends on order — "ground against the
//! latest robot frame when the trigger arrives", "track from the frame the target was grounded
//! on" — read through [`next_in_arrival_order`] instead, which takes events off the stream's
//! `Stream` side in the order the daemon delivered them.

use std::pin::pin;
use std::time::Duration;

use dora_node_api::{Event, EventStream};
use futures::StreamExt;
use futures::future::Either;

/// What waiting for the next event gave.
#[derive(Debug)]
pub enum Next {
    Event(Event),
    /// `timeout` passed without an event.
    TimedOut,
    /// The event stream is closed: no more events will come.
    Ended,
}

/// The next event in arrival order, waiting at most `timeout` (forever with `None`).
pub fn next_in_arrival_order(events: &mut EventStream, timeout: Option<Duration>) -> Next {
    futures::executor::block_on(async {
        let next = events.next();
        match timeout {
            None => next.await.map_or(Next::Ended, Next::Event),
            Some(limit) => {
                match futures::future::select(pin!(next), futures_timer::Delay::new(limit)).await {
                    Either::Left((Some(event), _)) => Next::Event(event),
                    Either::Left((None, _)) => Next::Ended,
                    Either::Right(_) => Next::TimedOut,
                }
            }
        }
    })
}
