//! A static server of one folder on 127.0.0.1, which also takes what a page posts to `/report/…`
//! (how the browser test reads the page's results back).

use crate::Result;
use std::path::{Component, Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::time::Duration;
use tiny_http::{Header, Method, Request, Response};

pub struct Server {
    pub port: u16,
    reports: Receiver<(String, Vec<u8>)>,
}

/// Serves `dir` on 127.0.0.1:`port` (0: any free port) from a thread of its own.
pub fn start(dir: &Path, port: u16) -> Result<Server> {
    let http =
        tiny_http::Server::http(("127.0.0.1", port)).map_err(|e| format!("cannot listen on 127.0.0.1:{port}: {e}"))?;
    let port = http.server_addr().to_ip().map_or(port, |a| a.port());
    let (tx, reports) = channel();
    let dir = dir.to_path_buf();
    std::thread::spawn(move || {
        for request in http.incoming_requests() {
            let _ = answer(&dir, request, &tx);
        }
    });
    Ok(Server { port, reports })
}

impl Server {
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }

    /// The next report a page posted, as (its name after `/report/`, its body), within `timeout`.
    pub fn report(&self, timeout: Duration) -> Result<(String, Vec<u8>)> {
        self.reports.recv_timeout(timeout).map_err(|e| match e {
            RecvTimeoutError::Timeout => format!("the page reported nothing within {} s", timeout.as_secs()),
            RecvTimeoutError::Disconnected => "the server stopped".into(),
        })
    }
}

fn answer(
    dir: &Path,
    mut request: Request,
    reports: &std::sync::mpsc::Sender<(String, Vec<u8>)>,
) -> std::io::Result<()> {
    let url = request.url().split(['?', '#']).next().unwrap_or("/").to_string();
    if *request.method() == Method::Post {
        let Some(name) = url.strip_prefix("/report/") else {
            return request.respond(Response::empty(404));
        };
        let mut body = Vec::new();
        request.as_reader().read_to_end(&mut body)?;
        let _ = reports.send((name.to_string(), body));
        return request.respond(Response::empty(204));
    }
    match file_of(dir, &url) {
        Some(path) => match std::fs::read(&path) {
            Ok(bytes) => {
                let kind = Header::from_bytes("Content-Type", content_type(&path)).expect("a valid header");
                request.respond(Response::from_data(bytes).with_header(kind))
            }
            Err(_) => request.respond(Response::empty(404)),
        },
        None => request.respond(Response::empty(404)),
    }
}

/// The file a URL path names inside `dir`; none that leaves it.
fn file_of(dir: &Path, url: &str) -> Option<PathBuf> {
    let relative = Path::new(url.trim_start_matches('/'));
    if relative.components().any(|c| !matches!(c, Component::Normal(_))) {
        return None;
    }
    let path = dir.join(relative);
    Some(if url.ends_with('/') || path.is_dir() { path.join("index.html") } else { path })
}

/// Browsers compile wasm as it streams in only when it comes as `application/wasm`.
fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("js") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("wasm") => "application/wasm",
        Some("png") => "image/png",
        Some("jpg") | Some("jpeg") => "image/jpeg",
        _ => "application/octet-stream",
    }
}

#[cfg(test)]
mod tests {
    use super::file_of;
    use std::path::Path;

    #[test]
    fn urls_stay_inside_the_folder() {
        let dir = Path::new("/srv/page");
        assert_eq!(file_of(dir, "/pkg/a.js"), Some(dir.join("pkg/a.js")));
        assert_eq!(file_of(dir, "/"), Some(dir.join("index.html")));
        assert_eq!(file_of(dir, "/../secret"), None);
        assert_eq!(file_of(dir, "/pkg/../../secret"), None);
    }
}
