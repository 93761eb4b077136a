//! Integration tests of agv-controller, one binary with topic modules.

mod closed_loop;
mod lifecycle;
mod properties;
mod sim;
