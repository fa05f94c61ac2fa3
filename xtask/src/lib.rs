//! Project tasks that cargo alone does not do: the browser page of `crates/gastereo-web` built
//! ([`page`]), served on 127.0.0.1 ([`server`]) and run in headless Chromium ([`browser`]).

pub mod browser;
pub mod page;
pub mod server;

/// What the tasks fail with: one line for the user.
pub type Result<T> = std::result::Result<T, String>;
