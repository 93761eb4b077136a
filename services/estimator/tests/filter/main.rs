//! Integration tests of the filter, one module per topic (one test binary).

mod association;
mod consistency;
mod jacobians;
mod landmarks;
mod robustness;
mod sim;
mod structure;
