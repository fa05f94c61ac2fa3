//! `cargo xtask web [--port N] [--build-only]`: builds the browser page into target/web and serves
//! it on 127.0.0.1 (port 8000 unless told). `cargo xtask web-run LEFT.png RIGHT.png`: runs the
//! built page on that pair in headless Chromium and prints its report (the time, for example).

use std::time::Duration;
use xtask::{browser, page, server};

const USAGE: &str = "usage: cargo xtask web [--port N] [--build-only] | cargo xtask web-run LEFT RIGHT";

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = run(&args) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run(args: &[String]) -> xtask::Result<()> {
    let out = page::default_out();
    match args.first().map(String::as_str) {
        Some("web") => {
            let mut port = 8000;
            let mut serve = true;
            let mut rest = args[1..].iter();
            while let Some(a) = rest.next() {
                match a.as_str() {
                    "--build-only" => serve = false,
                    "--port" => {
                        let n = rest.next().ok_or("--port needs a number")?;
                        port = n.parse().map_err(|_| format!("--port {n}: not a port number"))?;
                    }
                    other => return Err(format!("unknown argument {other:?}; {USAGE}")),
                }
            }
            page::build(&out)?;
            eprintln!("page built in {}", out.display());
            if serve {
                let s = server::start(&out, port)?;
                eprintln!("serving it on {} (Ctrl-C stops)", s.url());
                loop {
                    // Reports come only from a page opened with ?report: nothing waits for them here.
                    let _ = s.report(Duration::from_secs(3600));
                }
            }
            Ok(())
        }
        Some("web-run") if args.len() == 3 => {
            let pair = out.join("pair");
            for (view, file) in ["left", "right"].iter().zip(&args[1..]) {
                std::fs::create_dir_all(&pair).map_err(|e| e.to_string())?;
                std::fs::copy(file, pair.join(format!("{view}.png"))).map_err(|e| format!("{file}: {e}"))?;
            }
            let s = server::start(&out, 0)?;
            let query = "?report&left=pair/left.png&right=pair/right.png";
            let report = browser::drive(&s, query, &browser::WEBGPU_FLAGS, Duration::from_secs(3600))?;
            println!("{}", report.status);
            Ok(())
        }
        _ => Err(USAGE.into()),
    }
}
