//! gastereo
