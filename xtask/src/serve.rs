//! A small static file server for the demo: `web/` at `/`, the wasm binding at
//! `/pkg/`, the bundled scenarios at `/scenarios/` (with a generated `index.json`),
//! the shipped weights at `/weights/`.
//!
//! HTTP/1.1 GET and HEAD only, one thread per connection and one response per
//! connection (`Connection: close`). No pool and no keep-alive on purpose: a pool that
//! hands long-lived keep-alive connections to a fixed set of threads can leave a new
//! connection queued behind idle ones, its request never answered (the browser soak's
//! stalls under tiny_http 0.12, docs/reliability.md).

use crate::Result;
use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::{Component, Path, PathBuf};
use std::time::Duration;

/// A request head larger than this is refused (431).
const MAX_HEAD: usize = 16 * 1024;
/// How long a client may take to send its request head.
const READ_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a client may take to read a response (the weights are a few MB).
const WRITE_TIMEOUT: Duration = Duration::from_secs(60);

pub struct Server {
    listener: TcpListener,
    web: PathBuf,
    pkg: PathBuf,
    scenarios: PathBuf,
    weights: PathBuf,
}

/// A response before it is written: status, content type, body.
struct Reply {
    status: u16,
    content_type: &'static str,
    body: Vec<u8>,
}

impl Reply {
    fn text(status: u16, message: String) -> Reply {
        Reply {
            status,
            content_type: "text/plain; charset=utf-8",
            body: message.into_bytes(),
        }
    }
}

impl Server {
    /// Binds 127.0.0.1:`port` (0 = any free port).
    pub fn bind(root: &Path, port: u16) -> Result<Server> {
        let listener = TcpListener::bind(("127.0.0.1", port))
            .map_err(|e| format!("cannot listen on 127.0.0.1:{port}: {e} (try --port)"))?;
        Ok(Server {
            listener,
            web: root.join("web"),
            pkg: crate::target_dir(&root).join("web/pkg"),
            scenarios: root.join("data/demo"),
            weights: root.join("weights"),
        })
    }

    pub fn addr(&self) -> String {
        self.listener
            .local_addr()
            .map_or_else(|e| format!("(no address: {e})"), |a| a.to_string())
    }

    /// Answers every connection on a thread of its own, so one slow client (a browser
    /// that stops reading mid-response) never holds up the others.
    pub fn serve_forever(self) {
        let this = std::sync::Arc::new(self);
        for stream in this.listener.incoming() {
            let Ok(stream) = stream else { continue };
            let server = this.clone();
            std::thread::spawn(move || {
                // A client that goes away mid-exchange is its own business.
                let _ = server.answer(stream);
            });
        }
    }

    /// One request, one response, then a graceful close.
    fn answer(&self, mut stream: TcpStream) -> std::io::Result<()> {
        stream.set_read_timeout(Some(READ_TIMEOUT))?;
        stream.set_write_timeout(Some(WRITE_TIMEOUT))?;
        let (reply, send_body) = match read_head(&mut stream)? {
            Head::Request { method, target } => {
                let path = target.split(['?', '#']).next().unwrap_or("/");
                match method.as_str() {
                    "GET" => (self.respond(path), true),
                    "HEAD" => (self.respond(path), false),
                    _ => (Reply::text(405, format!("method not allowed: {method}")), true),
                }
            }
            Head::Malformed => (Reply::text(400, "bad request".into()), true),
            Head::TooLarge => (Reply::text(431, "request head too large".into()), true),
            Head::Closed => return Ok(()),
        };
        let header = format!(
            "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
            reply.status,
            reason(reply.status),
            reply.content_type,
            reply.body.len()
        );
        stream.write_all(header.as_bytes())?;
        if send_body {
            stream.write_all(&reply.body)?;
        }
        stream.flush()?;
        // Closing with unread input would reset the connection and could cut the
        // response short at the client: end our side, then read until the client closes.
        stream.shutdown(Shutdown::Write)?;
        stream.set_read_timeout(Some(Duration::from_secs(1)))?;
        let mut sink = [0u8; 1024];
        while matches!(stream.read(&mut sink), Ok(n) if n > 0) {}
        Ok(())
    }

    fn respond(&self, url: &str) -> Reply {
        let path = url.trim_start_matches('/');
        let file = if path.is_empty() {
            Some(self.web.join("index.html"))
        } else if path == "scenarios/index.json" {
            return match self.scenario_index() {
                Ok(body) => Reply {
                    status: 200,
                    content_type: "application/json",
                    body,
                },
                Err(e) => Reply::text(500, e),
            };
        } else if let Some(rest) = path.strip_prefix("pkg/") {
            safe_join(&self.pkg, rest)
        } else if let Some(rest) = path.strip_prefix("scenarios/") {
            safe_join(&self.scenarios, rest)
        } else if let Some(rest) = path.strip_prefix("weights/") {
            safe_join(&self.weights, rest)
        } else {
            safe_join(&self.web, path)
        };
        match file.and_then(|f| std::fs::read(&f).ok().map(|data| (f, data))) {
            Some((f, body)) => Reply {
                status: 200,
                content_type: content_type(&f),
                body,
            },
            None => Reply::text(404, format!("not found: {url}")),
        }
    }

    /// The bundled scenario files, sorted, as a JSON array of names.
    fn scenario_index(&self) -> std::result::Result<Vec<u8>, String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.scenarios)
            .map_err(|e| format!("{}: {e}", self.scenarios.display()))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".json"))
            .collect();
        names.sort();
        let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
        Ok(format!("[{}]", quoted.join(",")).into_bytes())
    }
}

enum Head {
    Request { method: String, target: String },
    Malformed,
    TooLarge,
    /// The client closed before sending a whole head.
    Closed,
}

/// Reads up to the blank line that ends a request head; parses its request line.
fn read_head(stream: &mut impl Read) -> std::io::Result<Head> {
    let mut head = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        if head.len() > MAX_HEAD {
            return Ok(Head::TooLarge);
        }
        let n = stream.read(&mut chunk)?;
        if n == 0 {
            return Ok(Head::Closed);
        }
        head.extend_from_slice(&chunk[..n]);
    }
    let line = head.split(|&b| b == b'\r').next().unwrap_or_default();
    let Ok(line) = std::str::from_utf8(line) else { return Ok(Head::Malformed) };
    let mut parts = line.split(' ');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(method), Some(target), Some(version), None) if version.starts_with("HTTP/1.") && target.starts_with('/') => {
            Ok(Head::Request {
                method: method.to_string(),
                target: target.to_string(),
            })
        }
        _ => Ok(Head::Malformed),
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        431 => "Request Header Fields Too Large",
        _ => "Internal Server Error",
    }
}

/// `base/rest`, refusing anything that would climb out of `base`.
fn safe_join(base: &Path, rest: &str) -> Option<PathBuf> {
    let rest = Path::new(rest);
    rest.components()
        .all(|c| matches!(c, Component::Normal(_)))
        .then(|| base.join(rest))
}

fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("wasm") => "application/wasm",
        Some("json") => "application/json",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("ts") => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A served tree: `web/index.html`, twenty scenarios, a 3 MB weights file.
    fn served() -> (tempfile::TempDir, String) {
        let root = tempfile::tempdir().unwrap();
        for dir in ["web", "data/demo", "weights", "target/web/pkg"] {
            std::fs::create_dir_all(root.path().join(dir)).unwrap();
        }
        std::fs::write(root.path().join("web/index.html"), "<!doctype html>").unwrap();
        for i in 0..20 {
            std::fs::write(root.path().join(format!("data/demo/s{i:02}.json")), format!("{{\"i\":{i}}}")).unwrap();
        }
        let weights: Vec<u8> = (0..3_000_000u32).map(|i| (i % 251) as u8).collect();
        std::fs::write(root.path().join("weights/joint.safetensors"), weights).unwrap();
        let server = Server::bind(root.path(), 0).unwrap();
        let addr = server.addr();
        std::thread::spawn(move || server.serve_forever());
        (root, addr)
    }

    /// Status line, Content-Length and body of one raw exchange.
    fn exchange(addr: &str, request: &[u8]) -> (String, usize, Vec<u8>) {
        let mut stream = TcpStream::connect(addr).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        stream.write_all(request).unwrap();
        let mut response = Vec::new();
        stream.read_to_end(&mut response).unwrap();
        let end = response.windows(4).position(|w| w == b"\r\n\r\n").expect("a whole head") + 4;
        let head = String::from_utf8(response[..end].to_vec()).unwrap();
        let length: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("Content-Length: "))
            .and_then(|v| v.trim().parse().ok())
            .expect("a Content-Length");
        (head.lines().next().unwrap().to_string(), length, response[end..].to_vec())
    }

    /// Status line and body of a GET, the body as long as the head says.
    fn get(addr: &str, path: &str) -> (String, Vec<u8>) {
        let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: keep-alive\r\n\r\n");
        let (status, length, body) = exchange(addr, request.as_bytes());
        assert_eq!(body.len(), length, "{path}: {status}");
        (status, body)
    }

    #[test]
    fn sixty_parallel_requests_are_all_answered_whole() {
        let (_root, addr) = served();
        let clients: Vec<_> = (0..60)
            .map(|i| {
                let addr = addr.clone();
                std::thread::spawn(move || match i % 3 {
                    0 => get(&addr, &format!("/scenarios/s{:02}.json", i % 20)),
                    1 => get(&addr, "/weights/joint.safetensors"),
                    _ => get(&addr, "/scenarios/index.json?cache=no"),
                })
            })
            .collect();
        for (i, client) in clients.into_iter().enumerate() {
            let (status, body) = client.join().unwrap();
            assert_eq!(status, "HTTP/1.1 200 OK", "request {i}");
            match i % 3 {
                0 => assert_eq!(body, format!("{{\"i\":{}}}", i % 20).into_bytes()),
                1 => assert!(body.len() == 3_000_000 && body[1_000_000] == (1_000_000 % 251) as u8),
                _ => assert!(body.starts_with(b"[\"s00.json\",\"s01.json\"") && body.ends_with(b"\"s19.json\"]")),
            }
        }
    }

    #[test]
    fn bad_requests_get_a_status_not_a_hang() {
        let (_root, addr) = served();
        assert_eq!(get(&addr, "/").0, "HTTP/1.1 200 OK");
        assert_eq!(get(&addr, "/scenarios/missing.json").0, "HTTP/1.1 404 Not Found");
        assert_eq!(get(&addr, "/weights/../web/index.html").0, "HTTP/1.1 404 Not Found");
        assert_eq!(exchange(&addr, b"POST / HTTP/1.1\r\n\r\n").0, "HTTP/1.1 405 Method Not Allowed");
        assert_eq!(exchange(&addr, b"nonsense\r\n\r\n").0, "HTTP/1.1 400 Bad Request");
        let huge = format!("GET / HTTP/1.1\r\nX: {}\r\n\r\n", "a".repeat(40_000));
        assert_eq!(exchange(&addr, huge.as_bytes()).0, "HTTP/1.1 431 Request Header Fields Too Large");
        let (status, length, body) = exchange(&addr, b"HEAD /weights/joint.safetensors HTTP/1.1\r\n\r\n");
        assert_eq!((status.as_str(), length, body.len()), ("HTTP/1.1 200 OK", 3_000_000, 0));
    }
}
