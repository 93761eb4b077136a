//! Integration tests of agv-report: one binary, topic modules.

mod empty;
mod figures;
mod mcap_file;
mod plots;
mod safety;
mod sim_run;
mod synthetic;

use agv_testkit::python;
