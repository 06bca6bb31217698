//! File formats and output plumbing.
pub mod atomic;
