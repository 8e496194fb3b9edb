//! Cancellation of long library calls: a progress callback may answer "stop".
//!
//! The long loops of the library — [`crate::prune::prune`] between constraints and
//! [`crate::explore::trace`] after every fixed-point iteration — call a progress callback. A
//! callback that returns `()` only observes; one that returns [`ControlFlow::Break`] stops the
//! call, which then returns [`Error::Cancelled`](crate::Error::Cancelled) and no partial result.
//! This is how a front end turns Ctrl-C into a clean stop (the Python package checks its
//! signals in the callback) without the library knowing about signals or threads.
//!
//! Invariant: a call stops at the first callback that answers `Break`, before any further
//! work, so the latency of a stop is one step of the loop (one constraint, one FEA solve).

use std::ops::ControlFlow;

/// What a progress callback returns: `()` (go on) or a [`ControlFlow`] (go on or stop).
pub trait Flow {
    /// `Continue(())` to go on, `Break(())` to stop the call.
    fn flow(self) -> ControlFlow<()>;
}

impl Flow for () {
    fn flow(self) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

impl Flow for ControlFlow<()> {
    fn flow(self) -> ControlFlow<()> {
        self
    }
}

/// `Ok(())` for `Continue`, [`Error::Cancelled`](crate::Error::Cancelled) for `Break`.
pub fn check(flow: ControlFlow<()>) -> crate::Result<()> {
    match flow {
        ControlFlow::Continue(()) => Ok(()),
        ControlFlow::Break(()) => Err(crate::Error::Cancelled),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_goes_on_and_break_is_the_cancelled_error() {
        assert!(check(().flow()).is_ok());
        assert!(check(ControlFlow::Continue(()).flow()).is_ok());
        let e = check(ControlFlow::Break(()).flow()).unwrap_err();
        assert!(matches!(e, crate::Error::Cancelled), "{e}");
    }
}
