//! The HTTP server of `wisp view` and `wisp watch`: tiny_http on 127.0.0.1,
//! one request at a time (the page asks for one frame at a time, a few
//! hundred kB each), except `/api/events` streams, each on its own thread.
//!
//! Requests are matched against fixed paths and `/api/frame/<digits>` only,
//! on the raw path without decoding, so no request names a file: `..` and
//! its encodings are simply paths that do not exist (404).

use std::sync::Arc;
use std::time::Duration;

use tiny_http::{Header, Method, Request, Response};

use super::{assets, events, Source};
use crate::error::CliError;

/// A bound server, not serving yet.
pub struct Server {
    http: tiny_http::Server,
    port: u16,
}

/// One answer: status, content type and body.
struct Reply {
    status: u16,
    mime: &'static str,
    body: Vec<u8>,
    /// The generation a frame belongs to (`X-Wisp-Generation`), so that the
    /// page can drop a frame of a generation it did not ask for.
    generation: Option<u64>,
}

impl Reply {
    fn text(status: u16, message: &str) -> Self {
        Self {
            status,
            mime: "text/plain; charset=utf-8",
            body: format!("{message}\n").into_bytes(),
            generation: None,
        }
    }
    fn json(value: &serde_json::Value) -> Self {
        Self {
            status: 200,
            mime: "application/json",
            body: value.to_string().into_bytes(),
            generation: None,
        }
    }
}

impl Server {
    /// Binds 127.0.0.1:`port` (0: a free port); only loopback is ever bound.
    pub fn bind(port: u16) -> Result<Self, CliError> {
        let http = tiny_http::Server::http(("127.0.0.1", port)).map_err(|e| {
            CliError::user(format!("--port {port}: cannot listen on 127.0.0.1: {e}"))
        })?;
        let port = http
            .server_addr()
            .to_ip()
            .map(|a| a.port())
            .ok_or_else(|| CliError::internal("the server has no IP address"))?;
        Ok(Self { http, port })
    }

    /// The port bound.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Answers requests until `stop()` says so (checked every 100 ms).
    pub fn serve(&self, source: Arc<dyn Source>, stop: fn() -> bool) {
        let streams = events::Streams::default();
        while !stop() {
            match self.http.recv_timeout(Duration::from_millis(100)) {
                Ok(Some(request)) => self.answer(request, &source, &streams, stop),
                Ok(None) => {}
                // A failed accept concerns one connection, not the server.
                Err(e) => say!("wisp view: {e}"),
            }
        }
    }

    fn answer(
        &self,
        request: Request,
        source: &Arc<dyn Source>,
        streams: &events::Streams,
        stop: fn() -> bool,
    ) {
        let path = request.url().split(['?', '#']).next().unwrap_or("");
        let allowed = self.loopback_host(&request) && *request.method() == Method::Get;
        if allowed && path == "/api/events" {
            return streams.start(request, Arc::clone(source), stop);
        }
        let reply = if !self.loopback_host(&request) {
            // A page from elsewhere reaching us through a rebound DNS name.
            Reply::text(403, "only http://127.0.0.1 or http://localhost is served")
        } else if !matches!(request.method(), Method::Get | Method::Head) {
            Reply::text(405, "only GET and HEAD")
        } else {
            route(path, source.as_ref())
        };
        // Whole bodies with a Content-Length: they are in memory anyway.
        let mut response = Response::from_data(reply.body)
            .with_status_code(reply.status)
            .with_chunked_threshold(usize::MAX);
        let generation = reply.generation.map(|g| g.to_string());
        let headers = [
            ("Content-Type", reply.mime),
            ("Cache-Control", "no-store"),
            ("X-Content-Type-Options", "nosniff"),
        ];
        let frame_header = generation.as_deref().map(|g| ("X-Wisp-Generation", g));
        for (name, value) in headers.into_iter().chain(frame_header) {
            if let Ok(h) = Header::from_bytes(name, value) {
                response.add_header(h);
            }
        }
        // The page may have gone away meanwhile; nothing to do about it.
        let _ = request.respond(response);
    }

    /// Whether the request's `Host` is this server by a loopback name.
    fn loopback_host(&self, request: &Request) -> bool {
        let Some(host) = request
            .headers()
            .iter()
            .find(|h| h.field.equiv("Host"))
            .map(|h| h.value.as_str())
        else {
            return false;
        };
        let port = self.port.to_string();
        match host.rsplit_once(':') {
            Some((name, p)) => p == port && matches!(name, "127.0.0.1" | "localhost"),
            None => false,
        }
    }
}

/// The answer to GET `path`.
fn route(path: &str, source: &dyn Source) -> Reply {
    match path {
        "/api/status" => return Reply::json(&source.status()),
        "/api/cache" => return Reply::json(&source.summary()),
        // HEAD only: a GET is a stream (`events.rs`).
        "/api/events" => {
            return Reply {
                status: 200,
                mime: "text/event-stream",
                body: Vec::new(),
                generation: None,
            }
        }
        _ => {}
    }
    if let Some(n) = path.strip_prefix("/api/frame/") {
        let frame = frame_number(n).and_then(|n| source.frame(n));
        return match frame {
            Some((generation, body)) => Reply {
                status: 200,
                mime: "model/gltf-binary",
                body,
                generation: Some(generation),
            },
            None => Reply::text(404, "no such frame"),
        };
    }
    match assets::find(path) {
        Some(a) => Reply {
            status: 200,
            mime: a.mime,
            body: a.bytes.to_vec(),
            generation: None,
        },
        None => Reply::text(404, "not found"),
    }
}

/// `<n>` of `/api/frame/<n>`: decimal digits only.
fn frame_number(s: &str) -> Option<u32> {
    if s.is_empty() || s.len() > 9 || !s.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::frame_number;

    #[test]
    fn frame_numbers_are_plain_digits() {
        assert_eq!(frame_number("12"), Some(12));
        for bad in ["", "+1", "1/..", "%31", "1.0", "-1", "..", "9999999999"] {
            assert_eq!(frame_number(bad), None, "{bad}");
        }
    }
}
