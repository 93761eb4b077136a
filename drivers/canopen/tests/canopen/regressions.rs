//! Regression tests, one per bug found (by fuzzing or otherwise), named after it.
