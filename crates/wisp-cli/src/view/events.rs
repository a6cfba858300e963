//! `GET /api/events`: the status as server-sent events (`text/event-stream`),
//! one `status` event whenever it changes, so that the page learns of a new
//! generation or an error at once instead of at its next poll. Each stream
//! holds its connection and a thread, so their number is bounded.

use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tiny_http::Request;

use super::Source;

/// Streams open at once at most (a page holds one; reloads may briefly hold two).
const MAX_STREAMS: usize = 16;

/// Least time between two events of a stream: a run of thousands of short
/// frames must not send thousands of events a second.
const THROTTLE: Duration = Duration::from_millis(50);

/// A comment this often keeps idle connections (and proxies) from timing out.
const KEEPALIVE: Duration = Duration::from_secs(15);

/// The open streams.
#[derive(Debug, Default)]
pub struct Streams {
    open: Arc<AtomicUsize>,
}

impl Streams {
    /// Answers `request` with a stream of `source`'s status on a thread of
    /// its own, until the page goes away or `stop()` says so; 503 when
    /// [`MAX_STREAMS`] are open.
    pub fn start(&self, request: Request, source: Arc<dyn Source>, stop: fn() -> bool) {
        if self.open.fetch_add(1, Ordering::SeqCst) >= MAX_STREAMS {
            self.open.fetch_sub(1, Ordering::SeqCst);
            let busy =
                tiny_http::Response::from_string("too many event streams\n").with_status_code(503);
            let _ = request.respond(busy);
            return;
        }
        let open = Arc::clone(&self.open);
        let spawned = std::thread::Builder::new()
            .name("wisp-events".into())
            .spawn(move || {
                // A write fails once the page has gone: the stream ends.
                let _ = stream(request.into_writer(), source.as_ref(), stop);
                open.fetch_sub(1, Ordering::SeqCst);
            });
        if spawned.is_err() {
            // The request went with the closure; the page falls back to polling.
            self.open.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// Writes the response head, then an event per status change.
fn stream(
    mut out: Box<dyn Write + Send>,
    source: &dyn Source,
    stop: fn() -> bool,
) -> std::io::Result<()> {
    out.write_all(
        b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
          X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\nretry: 1000\n\n",
    )?;
    out.flush()?;
    let mut seen = None;
    let mut last_write = Instant::now();
    while !stop() {
        let version = match seen {
            None => source.wait_change(u64::MAX, Duration::ZERO),
            Some(v) => source.wait_change(v, Duration::from_millis(500)),
        };
        if seen != Some(version) {
            seen = Some(version);
            writeln!(out, "event: status\ndata: {}\n", source.status())?;
            out.flush()?;
            last_write = Instant::now();
            std::thread::sleep(THROTTLE);
        } else if last_write.elapsed() >= KEEPALIVE {
            out.write_all(b": keepalive\n\n")?;
            out.flush()?;
            last_write = Instant::now();
        }
    }
    Ok(())
}
