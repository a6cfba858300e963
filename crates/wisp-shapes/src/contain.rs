//! Panics of third-party code (the triangulator, the glTF reader) that the
//! loaders turn into errors. A program's panic hook asks
//! [`panic_is_contained`] so that a contained panic prints nothing: the user
//! sees the one-line error, not a backtrace message.

use std::cell::Cell;

thread_local! {
    static DEPTH: Cell<u32> = const { Cell::new(0) };
}

/// True while this thread runs code whose panics are caught and reported as
/// a [`crate::ShapeError`].
pub fn panic_is_contained() -> bool {
    DEPTH.with(|d| d.get() > 0)
}

/// Run `f`, catching a panic.
pub(crate) fn contain<R>(f: impl FnOnce() -> R) -> std::thread::Result<R> {
    DEPTH.with(|d| d.set(d.get() + 1));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    DEPTH.with(|d| d.set(d.get() - 1));
    r
}
