//! The Vulkan validation layer's messages, caught. wgpu enables the Khronos layer where it is
//! installed and its instance asks for validation (debug builds; `WGPU_VALIDATION=1`), and logs each
//! message it reports through `log` from `wgpu_hal::vulkan`; [`watch`] keeps those of the
//! validation type, so that a test can fail on any ([`take`]).

use std::sync::Mutex;

static MESSAGES: Mutex<Vec<String>> = Mutex::new(Vec::new());

struct Catcher;

impl log::Log for Catcher {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.level() <= log::Level::Warn && metadata.target().starts_with("wgpu_hal::vulkan")
    }

    fn log(&self, record: &log::Record) {
        let text = record.args().to_string();
        if self.enabled(record.metadata()) && text.contains("VALIDATION") {
            MESSAGES.lock().unwrap().push(text);
        }
    }

    fn flush(&self) {}
}

/// Starts keeping the validation layer's warnings and errors (once per process; a no-op where the
/// program installed a logger of its own). Whether validation is on: the layer installed, and
/// asked for (this crate built with debug assertions, or `WGPU_VALIDATION=1`). With
/// `GASTEREO_REQUIRE_VALIDATION` set (CI), it must be.
pub fn watch() -> bool {
    static CATCHER: Catcher = Catcher;
    if log::set_logger(&CATCHER).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
    let asked = cfg!(debug_assertions) || std::env::var("WGPU_VALIDATION").is_ok_and(|v| v == "1");
    let on = asked && layer_installed();
    if std::env::var_os("GASTEREO_REQUIRE_VALIDATION").is_some() {
        assert!(
            on,
            "GASTEREO_REQUIRE_VALIDATION: no Khronos validation layer (vulkan-validationlayers) or not asked for"
        );
    }
    on
}

/// Whether the Khronos layer's manifest is where the Vulkan loader looks for it.
fn layer_installed() -> bool {
    let standard = [
        "/usr/share/vulkan/explicit_layer.d",
        "/usr/local/share/vulkan/explicit_layer.d",
        "/etc/vulkan/explicit_layer.d",
    ];
    let given = std::env::var("VK_LAYER_PATH").unwrap_or_default();
    let found = given
        .split(':')
        .filter(|d| !d.is_empty())
        .chain(standard)
        .any(|d| std::path::Path::new(d).join("VkLayer_khronos_validation.json").exists());
    found
}

/// The messages kept since the last call.
pub fn take() -> Vec<String> {
    std::mem::take(&mut MESSAGES.lock().unwrap())
}
