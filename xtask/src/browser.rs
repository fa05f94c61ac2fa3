//! Headless Chromium on a page of the [`crate::server`]: the flags that give it WebGPU on these
//! machines (SwiftShader, Vulkan on the CPU), and the page's report read back.

use crate::server::Server;
use crate::Result;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Headless, no sandbox (CI runs as root), WebGPU on (Linux still calls it unsafe), Vulkan for
/// Dawn, which finds SwiftShader where there is no GPU.
pub const WEBGPU_FLAGS: [&str; 4] =
    ["--headless=new", "--no-sandbox", "--enable-unsafe-webgpu", "--enable-features=Vulkan"];

/// The same browser with WebGPU turned off, as a browser without it behaves.
pub const NO_WEBGPU_FLAGS: [&str; 3] = ["--headless=new", "--no-sandbox", "--disable-features=WebGPU"];

/// `GASTEREO_CHROMIUM`, else Debian's `/usr/bin/chromium`.
pub fn chromium() -> PathBuf {
    std::env::var_os("GASTEREO_CHROMIUM").map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from)
}

/// A running browser, closed when dropped, with a profile folder of its own (its log there).
pub struct Browser {
    child: Child,
    profile: PathBuf,
}

impl Browser {
    /// Closes the browser and returns what the page wrote to its console (errors of the WebGPU
    /// device among them), a line each.
    pub fn close(mut self) -> Vec<String> {
        // SIGTERM, so that Chromium shuts down and writes out its log (SIGKILL loses its tail);
        // killed if it has not gone within 20 s.
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        for _ in 0..200 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        let log = std::fs::read_to_string(self.profile.join("chrome_debug.log")).unwrap_or_default();
        log.lines()
            .filter(|l| l.contains(":CONSOLE"))
            .map(|l| l.split_once("] ").map_or(l, |(_, m)| m).to_string())
            .collect()
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

/// Opens `url` in headless Chromium with `flags`.
pub fn open(url: &str, flags: &[&str]) -> Result<Browser> {
    let exe = chromium();
    let profile = std::env::temp_dir().join(format!("gastereo-chromium-{}-{}", std::process::id(), unique()));
    let child = Command::new(&exe)
        .args(flags)
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(["--no-first-run", "--no-default-browser-check", "--window-size=1280,900"])
        // The page's console, into chrome_debug.log of the profile folder.
        .args(["--enable-logging", "--v=0"])
        .arg(url)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start {} ({e}); Debian's chromium package installs it", exe.display()))?;
    Ok(Browser { child, profile })
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// What a page in report mode (`?report`) posted: its status line (JSON, or what went wrong), the
/// disparity's values if it got that far, and its confidence's with `&confidence`; and its
/// console's lines.
pub struct Report {
    pub status: String,
    pub disparity: Option<Vec<f32>>,
    pub confidence: Option<Vec<f32>>,
    pub console: Vec<String>,
}

fn floats(body: &[u8]) -> Vec<f32> {
    body.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
}

/// Opens `query` (such as `?report&left=…&right=…`) of `server`'s page with `flags` and waits up
/// to `timeout` for its status report.
pub fn drive(server: &Server, query: &str, flags: &[&str], timeout: Duration) -> Result<Report> {
    let browser = open(&format!("{}{query}", server.url()), flags)?;
    let (mut disparity, mut confidence) = (None, None);
    let status = loop {
        let (name, body) = server.report(timeout)?;
        match name.as_str() {
            "disparity" => disparity = Some(floats(&body)),
            "confidence" => confidence = Some(floats(&body)),
            "status" => break String::from_utf8_lossy(&body).into_owned(),
            other => return Err(format!("the page posted an unknown report {other:?}")),
        }
    };
    Ok(Report { status, disparity, confidence, console: browser.close() })
}
