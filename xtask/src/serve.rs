//! A small static file server for the demo: `web/` at `/`, the wasm binding at
//! `/pkg/`, the bundled scenarios at `/scenarios/` (with a generated `index.json`),
//! the shipped weights at `/weights/`.

use crate::Result;
use std::path::{Component, Path, PathBuf};
use tiny_http::{Header, Response, StatusCode};

pub struct Server {
    http: tiny_http::Server,
    web: PathBuf,
    pkg: PathBuf,
    scenarios: PathBuf,
    weights: PathBuf,
}

impl Server {
    /// Binds 127.0.0.1:`port` (0 = any free port).
    pub fn bind(root: &Path, port: u16) -> Result<Server> {
        let http = tiny_http::Server::http(("127.0.0.1", port))
            .map_err(|e| format!("cannot listen on 127.0.0.1:{port}: {e} (try --port)"))?;
        Ok(Server {
            http,
            web: root.join("web"),
            pkg: root.join("target/web/pkg"),
            scenarios: root.join("data/demo"),
            weights: root.join("weights"),
        })
    }

    pub fn addr(&self) -> String {
        self.http.server_addr().to_string()
    }

    /// Answers every request on a thread of its own, so one slow client (a browser
    /// that stops reading mid-response) never holds up the others.
    pub fn serve_forever(self) {
        let this = std::sync::Arc::new(self);
        for request in this.http.incoming_requests() {
            let server = this.clone();
            std::thread::spawn(move || {
                let url = request
                    .url()
                    .split(['?', '#'])
                    .next()
                    .unwrap_or("/")
                    .to_string();
                let response = server.respond(&url);
                let _ = request.respond(response);
            });
        }
    }

    fn respond(&self, url: &str) -> Response<std::io::Cursor<Vec<u8>>> {
        let path = url.trim_start_matches('/');
        let file = if path.is_empty() {
            Some(self.web.join("index.html"))
        } else if path == "scenarios/index.json" {
            return match self.scenario_index() {
                Ok(body) => with_type(Response::from_data(body), "application/json"),
                Err(e) => Response::from_string(e).with_status_code(StatusCode(500)),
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
            Some((f, data)) => with_type(Response::from_data(data), content_type(&f)),
            None => {
                Response::from_string(format!("not found: {url}")).with_status_code(StatusCode(404))
            }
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

fn with_type<R: std::io::Read>(r: Response<R>, ty: &str) -> Response<R> {
    r.with_header(Header::from_bytes("Content-Type", ty).expect("valid header"))
        .with_header(Header::from_bytes("Cache-Control", "no-store").expect("valid header"))
}
